"""Bad input to the model: a ValueError naming the argument and the value, never a silent NaN."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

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


_finite3 = st.lists(st.floats(-1e3, 1e3, allow_nan=False), min_size=3, max_size=3)
_small3 = st.lists(st.floats(-0.05, 0.05, allow_nan=False), min_size=3, max_size=3)  # the right camera stays right
_focal = st.one_of(st.none(), st.tuples(st.one_of(st.floats(-10.0, 1e4), st.just(-0.0)), st.floats(-10.0, 1e4)))


@settings(max_examples=200, deadline=None)
@given(off=st.one_of(_small3, st.just([0.0, math.nan, 0.0]), st.just([math.inf, 0.0, 0.0])),
       rot=st.one_of(_finite3, st.just([0.0, 0.0, math.nan]), st.just([0.0, 0.0, 0.0])), f=_focal)
def test_a_perturbed_camera_is_the_fully_checked_camera_of_its_pose(off, rot, f):
    """``StereoRig.perturbed`` checks only what a pose made from a valid one can get wrong: its
    cameras are those the full check makes of the same numbers, and a bad value fails with the
    full check's message."""
    from vslog.model.se3 import make_transform, so3_exp

    nominal = StereoRig(300.0, 450.0, 0.118)
    cam = nominal.right
    try:
        o = np.asarray(off, dtype=float)
        R = so3_exp(np.deg2rad(np.asarray(rot, dtype=float))) @ cam.e_T_c[:3, :3]
        fu, fv = (cam.fu, cam.fv) if f is None else f
        if not (np.isfinite(o).all() and np.isfinite(rot).all()):
            raise ValueError("non-finite offset")
        expected = PinholeCamera(fu, fv, make_transform(R, cam.e_T_c[:3, 3] + o), cam.width, cam.height)
    except ValueError as exc:
        with pytest.raises(ValueError) as got:
            StereoRig.perturbed(nominal, right_offset_m=off, right_rotation_deg=rot, right_f=f)
        if str(exc) != "non-finite offset":
            assert str(got.value) == str(exc)
        return
    got = StereoRig.perturbed(nominal, right_offset_m=off, right_rotation_deg=rot, right_f=f).right
    assert (got.fu, got.fv, got.width, got.height) == (expected.fu, expected.fv, expected.width, expected.height)
    assert got.e_T_c.tobytes() == expected.e_T_c.tobytes() and got.c_T_e.tobytes() == expected.c_T_e.tobytes()
    assert not got.e_T_c.flags.writeable and not got.c_T_e.flags.writeable


def test_an_unmoved_camera_is_the_nominal_camera_itself():
    nominal = StereoRig(300.0, 450.0, 0.118)
    rig = StereoRig.perturbed(nominal, left_offset_m=[0.0, -0.0, 0.0], right_f=(300.0, 450.0),
                              right_rotation_deg=[0.0, 0.0, 0.1])
    assert rig.left is nominal.left and rig.right is not nominal.right


def test_a_python_number_and_an_array_fail_the_positive_check_alike():
    from vslog.model import _validate

    for bad in (0.0, -0.0, -3, math.nan, math.inf, -math.inf):
        with pytest.raises(ValueError) as scalar:
            _validate.positive("fu", bad)
        with pytest.raises(ValueError) as array:
            _validate.positive("fu", np.array(bad, dtype=float))
        assert str(scalar.value) == str(array.value)
    assert _validate.positive("fu", 3).dtype == float and _validate.positive("fu", 2.5).shape == ()


def test_a_moved_camera_is_made_once_per_numbers_and_minus_zero_is_not_zero():
    nominal = StereoRig(300.0, 450.0, 0.118)
    a = StereoRig.perturbed(nominal, left_f=(306.0, 441.0), right_rotation_deg=[0.1, 0.0, 0.0])
    b = StereoRig.perturbed(nominal, left_f=(306.0, 441.0), right_rotation_deg=[0.2, 0.0, 0.0])
    assert a.left is b.left and a.right is not b.right  # a sweep moving the right camera shares the left
    c = StereoRig.perturbed(nominal, right_rotation_deg=[0.1, 0.0, 0.0], right_offset_m=[-0.0, 0.0, 0.001])
    d = StereoRig.perturbed(nominal, right_rotation_deg=[0.1, 0.0, 0.0], right_offset_m=[0.0, 0.0, 0.001])
    assert c.right is not d.right


_entries = st.one_of(st.floats(-1e3, 1e3), st.sampled_from([0.0, -0.0, np.nan, np.inf, -np.inf, 5e-324]))


@settings(max_examples=200, deadline=None)
@given(st.lists(_entries, min_size=0, max_size=40), st.booleans())
def test_small_and_large_arrays_are_judged_alike(values, matrix):
    """Up to ``SMALL`` elements are checked on Python floats, more by numpy: either way an array
    is refused exactly when it holds a non-finite (or, for ``positive``, a non-positive) number,
    and the message names the first such element."""
    from vslog.model import _validate

    a = np.array(values, dtype=float)
    if matrix and a.size % 2 == 0:
        a = a.reshape(2, -1)
    finite = np.isfinite(a)
    if finite.all():
        assert _validate.as_float_array("x", a) is a
    else:
        with pytest.raises(ValueError, match=f"x must be finite, got {float(a[~finite].ravel()[0])!r}"):
            _validate.as_float_array("x", a)
    if finite.all() and (a > 0).all():
        assert _validate.positive("z", a) is a
    else:
        bad = a[~finite] if not finite.all() else a[a <= 0]
        with pytest.raises(ValueError, match=f"z must be {'finite' if not finite.all() else '> 0'}, got "
                                             f"{float(bad.ravel()[0])!r}"):
            _validate.positive("z", a)
