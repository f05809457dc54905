"""Hypothesis strategies for rigs and points, shared by the model tests."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from vslog.model import Rig, StereoRig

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
    """A point in F_e, 0.2-3 m ahead, inside a +-27 deg cone.

    In front of both cameras of every rig ``rigs()`` draws: a camera sits at most 0.26 m aside and
    turns by a rotation vector of at most 3 sqrt(3) = 5.2 deg, so its depth of the point is at least
    0.19 cos 5.2 - 0.38 sin 5.2 > 0.15 m (``rig.project`` never refuses it).
    """
    z = draw(st.floats(0.2, 3.0, **finite))
    x = draw(st.floats(-0.5, 0.5, **finite)) * z
    y = draw(st.floats(-0.5, 0.5, **finite)) * z
    return np.array([x, y, z])


twists = st.lists(st.floats(-1.0, 1.0, **finite), min_size=6, max_size=6).map(np.array)


@st.composite
def rigs_with_goal(draw, parallel: bool = False) -> tuple[StereoRig, np.ndarray]:
    """A rig and a desired feature vector s* = (u_l, v_l, u_r, v_r) it sees in front of both cameras.

    s* is the projection of a point from ``points_in_front``: a fixed s* such as (40, 0, -40, 0)
    triangulates behind a camera of some perturbed rigs (wide baseline, long focal lengths, a
    camera turned outwards), which is not a configuration a law can be asked to reach.
    """
    rig = draw(rigs(parallel=parallel))
    return rig, rig.project(draw(points_in_front()))


@st.composite
def n_rigs(draw, n: int | None = None) -> Rig:
    """Rigs of ``n`` (default: 1 to 4) cameras: centres on a circle of radius 3-15 cm about the
    ``F_e`` origin (in its x-y plane) at angles at least 40 deg apart, each turned by a rotation
    vector of at most 3 deg per axis, focal lengths 100-1500 px. Every point of
    ``points_in_front`` is then at least 0.15 m in front of every camera (as for ``rigs``)."""
    from vslog.model import PinholeCamera, Rig, make_transform, so3_exp

    count = draw(st.integers(1, 4)) if n is None else n
    radius = draw(st.floats(0.03, 0.15, **finite))
    start = draw(st.floats(0.0, 360.0, **finite))
    gaps = [draw(st.floats(40.0, 360.0 / count if count > 1 else 360.0, **finite)) for _ in range(count)]
    cams = []
    angle = start
    for i in range(count):
        a = np.radians(angle)
        rot = np.radians(draw(st.lists(st.floats(-3.0, 3.0, **finite), min_size=3, max_size=3)))
        fu, fv = draw(st.floats(100, 1500, **finite)), draw(st.floats(100, 1500, **finite))
        cams.append(PinholeCamera(fu, fv, make_transform(so3_exp(np.array(rot)), radius * np.array(
            [np.cos(a), np.sin(a), 0.0]))))
        angle += gaps[i]
    return Rig(cams)
