"""Bad input to the model: a ValueError naming the argument and the value, never a silent NaN."""

from __future__ import annotations

import numpy as np
import pytest

from vslog.model import (
    PinholeCamera,
    StereoRig,
    depth_from_disparity,
    interaction_3d,
    point_interaction,
    screw_transform,
    stereo_interaction,
    triangulate,
)


@pytest.mark.parametrize("kwargs, match", [
    ({"fu": 0.0}, "fu must be > 0, got 0.0"),
    ({"fv": -450.0}, "fv must be > 0, got -450.0"),
    ({"baseline": 0.0}, "baseline must be > 0, got 0.0"),
    ({"fu": float("nan")}, "fu must be finite"),
])
def test_rig_rejects_non_positive_or_non_finite_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        StereoRig(**kwargs)


def test_zero_or_negative_disparity_is_rejected():
    rig = StereoRig()
    with pytest.raises(ValueError, match=r"disparity u_l - u_r must be > 0, got 0.0"):
        depth_from_disparity(rig, [10.0, 0.0, 10.0, 0.0])
    with pytest.raises(ValueError, match=r"got -5.0"):
        triangulate(rig, [10.0, 0.0, 15.0, 0.0])


def test_non_finite_features_are_rejected():
    rig = StereoRig()
    with pytest.raises(ValueError, match="s must be finite, got nan"):
        stereo_interaction(rig, [np.nan, 0, -40, 0], 0.44, 0.44)
    with pytest.raises(ValueError, match="u must be finite, got inf"):
        point_interaction(np.inf, 0.0, 1.0, 300.0, 450.0)


def test_wrong_shapes_are_rejected():
    rig = StereoRig()
    with pytest.raises(ValueError, match=r"s must have trailing shape \(4,\), got shape \(3,\)"):
        stereo_interaction(rig, [1.0, 2.0, 3.0], 0.4, 0.4)
    with pytest.raises(ValueError, match=r"p_e must have trailing shape \(3,\)"):
        interaction_3d([1.0, 2.0])
    with pytest.raises(ValueError, match=r"e_T_i must have trailing shape \(4, 4\)"):
        screw_transform(np.eye(3))


def test_non_positive_depth_and_points_behind_are_rejected():
    with pytest.raises(ValueError, match="z must be > 0, got -1.0"):
        point_interaction(0.0, 0.0, -1.0, 300.0, 450.0)
    with pytest.raises(ValueError, match="in front of the camera"):
        StereoRig().project([0.0, 0.0, -1.0])


def test_a_pose_without_a_rotation_is_rejected():
    T = np.eye(4)
    T[0, 0] = 2.0
    with pytest.raises(ValueError, match="e_T_c must hold a rotation matrix"):
        PinholeCamera(300.0, 450.0, T)


def test_the_baseline_is_the_camera_separation_and_a_disagreeing_one_is_rejected():
    rig = StereoRig(baseline=0.2)
    assert rig.baseline == pytest.approx(0.2)
    d = rig.to_dict()
    assert StereoRig.from_dict(d).baseline == pytest.approx(0.2)
    d["baseline"] = 0.3
    with pytest.raises(ValueError, match=r"baseline 0.3 disagrees with the camera poses \(0.2"):
        StereoRig.from_dict(d)
    shifted = StereoRig.perturbed(rig, right_offset_m=(0.01, 0.0, 0.0))
    assert shifted.baseline == pytest.approx(0.21)
    with pytest.raises(ValueError, match="give both cameras"):
        StereoRig(left=rig.left)
