"""Scenarios with a list of 1 to 4 cameras (``[[camera]]``), and the stereo files unchanged."""

from __future__ import annotations

from importlib import resources

import numpy as np
import pytest

from vslog.model import Rig, StereoRig, so3_exp
from vslog.scenario import ScenarioError, load_scenario, parse_scenario

THREE = """
name = "three"
[[camera]]
name = "left"
fu = 300.0
fv = 450.0
position_m = [-0.06, 0.0, 0.0]

[[camera]]
name = "right"
fu = 300.0
fv = 450.0
position_m = [0.06, 0.0, 0.0]
[camera.true]
position_offset_m = [0.0, 0.004, 0.0]
rotation_offset_deg = [-0.5, 0.0, 0.0]
focal_px = [297.0, 456.0]

[[camera]]
name = "top"
fu = 500.0
fv = 500.0
width = 1000
height = 800
principal_point_px = [510.0, 390.0]
position_m = [0.0, -0.06, 0.0]
rotation_deg = [5.0, 0.0, 0.0]
"""


def test_a_camera_list_gives_a_rig_with_its_nominal_and_true_cameras():
    sc = parse_scenario(THREE)
    assert type(sc.nominal) is Rig and sc.nominal.names == ("left", "right", "top")
    top = sc.nominal.cameras[2]
    assert (top.fu, top.width, top.height, top.cx, top.cy) == (500.0, 1000, 800, 510.0, 390.0)
    np.testing.assert_allclose(top.e_T_c[:3, :3], so3_exp(np.deg2rad([5.0, 0.0, 0.0])))
    right_true = sc.true.cameras[1]
    assert (right_true.fu, right_true.fv) == (297.0, 456.0)
    np.testing.assert_allclose(right_true.e_T_c[:3, 3], [0.06, 0.004, 0.0])
    assert sc.true.cameras[0] is sc.nominal.cameras[0]  # no offsets: the nominal camera itself
    assert Rig.from_dict(sc.to_dict()["true"]).names == sc.true.names


def test_one_camera_is_a_rig_too():
    sc = parse_scenario('[[camera]]\nfu = 800.0\n[start]\nobject_in_e_m = [0.0, 0.0, 1.0]\n')
    assert sc.nominal.n_cameras == 1 and sc.nominal.names == ("cam0",) and sc.nominal.cameras[0].fv == 800.0


def test_the_shipped_stereo_scenarios_load_as_before():
    for name in ("ideal", "rough"):
        sc = load_scenario(name)
        assert type(sc.nominal) is StereoRig and type(sc.true) is StereoRig
        assert sc.nominal.to_dict() == StereoRig().to_dict()
        text = resources.files("vslog.data.scenarios").joinpath(f"{name}.toml").read_text(encoding="utf-8")
        assert sc.source == text
    rough = load_scenario("rough")
    assert rough.true.to_dict() == StereoRig.perturbed(
        StereoRig(), left_f=(306.0, 441.0), right_offset_m=(0.0, 0.004, 0.0), right_rotation_deg=(-0.5, 0.0, 0.0),
        right_f=(297.0, 456.0)).to_dict()


@pytest.mark.parametrize(("edit", "message"), [
    (lambda t: t + '[[camera]]\nposition_m = [0.3, 0, 0]\n[[camera]]\nposition_m = [0.4, 0, 0]\n',
     "[[camera]] must be 1 to 4 cameras, got 5"),
    (lambda t: "camera = []\n", "[[camera]] must be 1 to 4 cameras, got 0"),
    (lambda t: t.replace("position_m = [0.0, -0.06, 0.0]\nrotation_deg = [5.0, 0.0, 0.0]",
                         "position_m = [-0.06, 0.0, 0.0]").replace("fu = 500.0\nfv = 500.0", "fu = 300.0\nfv = 450.0")
     .replace("width = 1000\nheight = 800\nprincipal_point_px = [510.0, 390.0]\n", ""),
     "cameras 'left' and 'top' are at the same pose"),
    (lambda t: t.replace('name = "top"', 'name = "top"\nfocus = 1'), "unknown key(s) ['focus'] in [camera[2]]"),
    (lambda t: t.replace("focal_px = [297.0, 456.0]", "focal = [297.0, 456.0]"),
     "unknown key(s) ['focal'] in [camera[1].true]"),
    (lambda t: t + "[nominal]\nfu = 300.0\n", "[nominal] belongs to the stereo format"),
    (lambda t: t.replace('name = "right"', 'name = "left"'), "camera names must be distinct"),
    (lambda t: t.replace("fu = 500.0", "fu = -500.0"), "camera[2].fu must be > 0"),
    (lambda t: t + "[start]\nobject_in_e_m = [0.0, 0.0, 0.03]\n[[camera]]\nposition_m = [0, 0, 0.05]\n",
     "is behind the true camera 'cam3'"),
])
def test_bad_camera_lists_name_the_key(edit, message):
    with pytest.raises(ScenarioError) as err:
        parse_scenario(edit(THREE), "three.toml")
    assert message in str(err.value) and str(err.value).startswith("three.toml: ")
