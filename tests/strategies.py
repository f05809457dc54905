"""Hypothesis strategies for rigs and points, shared by the model tests."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from vslog.model import StereoRig

finite = dict(allow_nan=False, allow_infinity=False)


@st.composite
def rigs(draw, parallel: bool = False) -> StereoRig:
    """Random rigs: focal lengths 100-1500 px, baseline 2-50 cm; perturbed unless ``parallel``."""
    fu = draw(st.floats(100, 1500, **finite))
    fv = draw(st.floats(100, 1500, **finite))
    b = draw(st.floats(0.02, 0.5, **finite))
    nominal = StereoRig(fu, fv, b)
    if parallel:
        return nominal
    off = st.lists(st.floats(-0.01, 0.01, **finite), min_size=3, max_size=3)
    rot = st.lists(st.floats(-3.0, 3.0, **finite), min_size=3, max_size=3)
    f = st.tuples(st.floats(100, 1500, **finite), st.floats(100, 1500, **finite))
    return StereoRig.perturbed(nominal, left_offset_m=draw(off), left_rotation_deg=draw(rot), left_f=draw(f),
                               right_offset_m=draw(off), right_rotation_deg=draw(rot), right_f=draw(f))


@st.composite
def points_in_front(draw, rig: StereoRig | None = None) -> np.ndarray:
    """A point in F_e, 0.2-3 m ahead, inside a +-30 deg cone (in front of both cameras)."""
    z = draw(st.floats(0.2, 3.0, **finite))
    x = draw(st.floats(-0.5, 0.5, **finite)) * z
    y = draw(st.floats(-0.5, 0.5, **finite)) * z
    return np.array([x, y, z])


twists = st.lists(st.floats(-1.0, 1.0, **finite), min_size=6, max_size=6).map(np.array)
