"""The k-point analysis: a run that servoed on k markers (the paper's future work, section 5).

With ``k`` points the interaction matrices stack per point, ``L_st = [L_st(p_1); ...; L_st(p_k)]``
(4k x 6, eq. 2 per point) and likewise ``L_sm`` (eq. 5 per point). Their kernels:

* ``L_st = L_3D^st L_3D`` (eq. 8) with ``L_3D^st`` of full column rank per point, so
  ``ker L_st = ker [L_3D(p_1); ...; L_3D(p_k)]``: the rigid motions that fix every point.
  One point: the three rotations about axes through it (eq. 6, rank 3). Two points: the
  rotation about the line through them, ``(p_1 x d, d)`` with ``d = (p_2 - p_1)/|p_2 - p_1|``
  (rank 5). Three or more points off one line: none (rank 6).
* ``L_sm`` drops the screw transforms: each camera's block then reads the twist as if it were
  that camera's own, so ``ker L_sm`` holds a twist only if it fixes the points seen from *both*
  camera centres at once. One point: rank 4 (a kernel of dimension 2, not the eq. 6 rotations).
  Two points: the rotation about their line is ``(p x d, d)`` in ``F_e`` but ``(p_i x d, d)``
  seen from camera ``i`` (``p_i = p - c_i``); both agree only if ``(c_r - c_l) x d = 0``, i.e.
  the marker line is parallel to the baseline: then rank 5 and ``ker L_sm = ker L_st``
  (angle 0), else rank 6 (no kernel). Three or more points: rank 6.

This module recomputes, from the log and the nominal rig, the stacked matrices at the desired
features (the "nominal case") and at every step, their ranks and kernels, the law's command for
k points (eq. 10-11 stacked; it replaces the one-point command of
:func:`vslog_analysis.batched.recompute`, which runs on point 0 alone), the unwanted rotations
(about the optical axis and about the marker line) and the per-marker errors. Like
:mod:`vslog_analysis.batched` it does not call ``vslog.control``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from vslog.defaults import PROJECTOR_SWITCH
from vslog.errors import BadInput
from vslog.json_numbers import finite_list
from vslog.json_numbers import finite_or_none as _f  # a JSON number: NaN and infinities as null
from vslog.model import (
    RTOL,
    StereoRig,
    interaction_3d,
    large_projection_operator,
    principal_angles,
    stacked_mono_interaction,
    stereo_interaction,
    stereo_point_jacobian,
    triangulate,
)
from vslog.step import Phase

from .batched import Recomputed, empty_law_outputs
from .kernels import split_twists
from .law_source import LawSource, law_source
from .rundata import RunData

#: Iterations at the end of a phase over which the persistent rates are averaged (as the one-point report).
LAST_N = 100


def expected_ranks(k: int) -> dict[str, int]:
    """Ranks of ``L_st`` and ``L_sm`` for ``k`` points, nominal rig: ``L_st`` 3, 5, 6 for 1, 2,
    3+ points off one line; ``L_sm`` 4 for one point, 6 for 3+; for two points 5 only when their
    line is parallel to the baseline (else 6: :func:`nominal_case` computes it)."""
    return {"L_st": {1: 3, 2: 5}.get(k, 6), "L_sm": {1: 4, 2: 5}.get(k, 6)}


def line_rotation(p1: np.ndarray, p2: np.ndarray) -> np.ndarray:
    """The unit twist ``(v, w)`` of ``F_e`` that rotates it about the line through ``p1`` and
    ``p2`` (in ``F_e``) and fixes both: ``w = d``, ``v = p1 x d``; (..., 3) -> (..., 6)."""
    d = np.asarray(p2, dtype=float) - np.asarray(p1, dtype=float)
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    t = np.concatenate([np.cross(p1, d), d], -1)
    return t / np.linalg.norm(t, axis=-1, keepdims=True)


def stacked(rig: StereoRig, s: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(L_st, L_sm, L3st)`` at features ``s`` (..., k, 4) with the depths of the points ``p``
    (..., k, 3): (..., 4k, 6), (..., 4k, 6) and the per-point ``L_3D^st`` (..., k, 4, 3)."""
    z_l, z_r = rig.depths(p)
    L_st = stereo_interaction(rig, s, z_l, z_r)
    L_sm = stacked_mono_interaction(rig, s, z_l, z_r)
    lead = L_st.shape[:-3]
    return (L_st.reshape(*lead, -1, 6), L_sm.reshape(*lead, -1, 6), stereo_point_jacobian(rig, s, z_l, z_r))


def _rank(sv: np.ndarray, rtol: float) -> np.ndarray:
    return np.sum(sv > rtol * sv[..., :1], axis=-1)


def _block_pinv(L3st: np.ndarray) -> np.ndarray:
    """``E`` (..., 3k, 4k): block diagonal of the per-point ``(L_3D^st)+`` (eq. 8-9)."""
    k = L3st.shape[-3]
    blocks = np.linalg.pinv(L3st)  # (..., k, 3, 4)
    E = np.zeros(L3st.shape[:-3] + (3 * k, 4 * k))
    for i in range(k):
        E[..., 3 * i:3 * i + 3, 4 * i:4 * i + 4] = blocks[..., i, :, :]
    return E


def _law(src: LawSource, L_st, L_sm, L3st, p, s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(L, W, E)`` of a law for k points at features ``s`` (..., k, 4): the table under eq. 11,
    stacked per point, or the law's own methods (:mod:`vslog_analysis.law_source`)."""
    if src.mode == "law":
        lead = s.shape[:-2]
        flat = src.blocks(s.reshape(-1, *s.shape[-2:]), p.reshape(-1, *p.shape[-2:]),
                          L3st.reshape(-1, *L3st.shape[-3:]))
        return tuple(x.reshape(*lead, *x.shape[1:]) for x in flat)  # type: ignore[return-value]
    if src.name == "real_stereo":
        W = interaction_3d(p)
        return L_st, W.reshape(*W.shape[:-3], -1, 6), _block_pinv(L3st)
    return L_sm, L_sm, np.broadcast_to(np.eye(L_sm.shape[-2]), L_sm.shape[:-2] + (L_sm.shape[-2],) * 2)


def nominal_case(rig: StereoRig, s_star: np.ndarray, rtol: float = RTOL) -> dict[str, Any]:
    """Ranks and kernels of the stacked ``L_st`` and ``L_sm`` at the desired features ``s*`` (4k,)."""
    s = np.asarray(s_star, dtype=float).reshape(-1, 4)
    k = s.shape[0]
    p = triangulate(rig, s)
    L_st, L_sm, _ = stacked(rig, rig.project(p), p)
    out: dict[str, Any] = {"k": k, "expected_rank": expected_ranks(k), "p_star_m": p.tolist()}
    kernels = {}
    for name, L in (("L_st", L_st), ("L_sm", L_sm)):
        _, sv, Vt = np.linalg.svd(L)
        r = int(_rank(sv, rtol))
        kernels[name] = Vt[r:].T  # (6, 6 - r)
        out[name] = {"rank": r, "singular_values": sv.tolist(), "kernel_dim": 6 - r,
                     "kernel": [list(map(float, c)) for c in kernels[name].T]}
    if k == 2:
        line = line_rotation(p[0], p[1])[:, None]
        out["line_rotation"] = line[:, 0].tolist()
        out["L_st"]["what"] = "the rotation about the line through the two points (rigid motions fixing both)"
        out["L_sm"]["what"] = ("the rotation about the marker line too (the line is parallel to the baseline)"
                               if kernels["L_sm"].shape[1] else
                               "empty: the marker line is not parallel to the baseline")
        if kernels["L_st"].shape[1] == 1:
            out["ker_L_st_vs_line_rotation_deg"] = float(np.degrees(principal_angles(kernels["L_st"], line)[0]))
        if kernels["L_st"].shape[1] and kernels["L_sm"].shape[1]:
            out["ker_L_sm_vs_ker_L_st_deg"] = [float(x) for x in
                                               np.degrees(principal_angles(kernels["L_sm"], kernels["L_st"]))]
        if kernels["L_sm"].shape[1] == 1:
            out["ker_L_sm_vs_line_rotation_deg"] = float(np.degrees(principal_angles(kernels["L_sm"], line)[0]))
    elif k == 1:
        out["L_st"]["what"] = "the three rotations about axes through the point (eq. 6)"
        out["L_sm"]["what"] = "two screws, not rotations about the point (section 2.3)"
    else:
        for name in ("L_st", "L_sm"):
            out[name]["what"] = "empty: every rigid motion moves some image point" if out[name]["kernel_dim"] == 0 \
                else "not empty: the points are (nearly) collinear"
    return out


def points_at(run: RunData, ok: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per step: the points the matrices use (n, k, 3) (triangulated from ``s``, or the true ones
    for depth='true'), their nominal projections ``s_hat`` (n, k, 4) and the analysable rows
    (all points finite, positive disparity, in front of both cameras)."""
    rig, k, n = run.stereo_rig, run.n_points, run.n_steps
    s = np.asarray(run.arrays["s"], dtype=float).reshape(n, k, 4)
    ok = ok & np.isfinite(s).all((1, 2))
    if rig.is_parallel():
        ok &= ((s[:, :, 0] - s[:, :, 2]) > 0).all(1)
    p = np.full((n, k, 3), np.nan)
    if str(run.config.get("depth", "estimated")) == "true":
        p = np.asarray(run.arrays["p_e_true"], dtype=float).reshape(n, k, 3).copy()
        ok &= np.isfinite(p).all((1, 2))
    elif ok.any():
        p[ok] = triangulate(rig, s[ok])
    with np.errstate(invalid="ignore"):
        z = np.stack(rig.depths(p), -1)
        ok &= (z > 0).all((1, 2))
    s_hat = np.full((n, k, 4), np.nan)
    if ok.any():
        s_hat[ok] = rig.project(p[ok])
    return p, s_hat, ok


def _stacked_series(series: dict[str, np.ndarray], rig: StereoRig, rows: np.ndarray,
                    rtol: float) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """Step 2, the analysable ``rows``: the stacked ``L_st``, ``L_sm`` at ``s_hat``, their singular
    values and ranks, written into ``series``. Returns ``(name, Vt, ranks)`` of both for the
    twist splits."""
    k = series["p"].shape[1]
    L_st, L_sm, _ = stacked(rig, series["s_hat"][rows], series["p"][rows])
    _, sv_st, Vt_st = np.linalg.svd(L_st)
    _, sv_sm, Vt_sm = np.linalg.svd(L_sm)
    r_st, r_sm = _rank(sv_st, rtol), _rank(sv_sm, rtol)
    series["L_st"][rows], series["L_sm"][rows] = L_st, L_sm
    sv_w = min(6, 4 * k)
    series["sv_L_st"][rows, :sv_w], series["sv_L_sm"][rows, :sv_w] = sv_st, sv_sm
    series["rank_L_st"][rows], series["rank_L_sm"][rows] = r_st, r_sm
    return [("L_st", Vt_st, r_st), ("L_sm", Vt_sm, r_sm)]


def _points_command(f: dict[str, np.ndarray], run: RunData, src: LawSource, desired: tuple[np.ndarray, ...],
                    s: np.ndarray, p: np.ndarray, rows: np.ndarray, v_sec: np.ndarray, rtol: float) -> np.ndarray:
    """Step 3, the analysable ``rows``: the law at its evaluation point (``desired``: its ``L``,
    ``W``, ``E`` and ``L3st`` at ``s*``), the command of eq. 10-11 stacked over the k points and
    its split along ``ker W``, written into ``f``; returns the command."""
    rig, cfg = run.stereo_rig, run.config
    interaction = str(cfg.get("interaction", "desired"))
    Ld, Wd, Ed, L3d = desired
    de = (s[rows] - run.s_star.reshape(-1, 4)).reshape(len(rows), -1)
    if interaction == "desired":
        L, W, E = (np.broadcast_to(x, (len(rows),) + x.shape) for x in (Ld, Wd, Ed))
    else:
        # the controller evaluates at the measured s (with the depths of p), not at s_hat
        Lc_st, Lc_sm, L3c = stacked(rig, s[rows], p[rows])
        L, W, E = _law(src, Lc_st, Lc_sm, L3c, p[rows], s[rows])
        if interaction == "mean":
            L, W = 0.5 * (L + Ld), 0.5 * (W + Wd)
            E = _law(src, Lc_st, Lc_sm, 0.5 * (L3c + L3d), p[rows], s[rows])[2]
    law_rtol = float(cfg.get("pinv_threshold", rtol))  # the law's W+ and W's rank
    Wp = np.linalg.pinv(W, rcond=law_rtol)
    P = np.eye(6) - Wp @ W
    e1 = np.einsum("nij,nj->ni", E, de)
    P_sec = P if cfg.get("projector", "classic") != "large" else large_projection_operator(
        W, e1, P, *(float(x) for x in cfg.get("projector_switch", PROJECTOR_SWITCH)))
    v = -run.lam * np.einsum("nij,nj->ni", Wp, e1) + run.gamma * np.einsum("nij,nj->ni", P_sec, v_sec)
    if "v_jla" in run.arrays:  # the joint-limit avoidance's twist: logged
        v = v + np.asarray(run.arrays["v_jla"], dtype=float)[rows]
    v_ker = np.einsum("nij,nj->ni", P, v)
    svW = np.linalg.svd(W, compute_uv=False)
    f["L_law"][rows], f["W"][rows], f["W_rank"][rows] = L, W, _rank(svW, law_rtol)
    f["e1"][rows], f["v"][rows], f["v_ker_W"][rows], f["v_range_W"][rows] = e1, v, v_ker, v - v_ker
    return v


def recompute_points(run: RunData, rec0: Recomputed) -> tuple[Recomputed, dict[str, np.ndarray]]:
    """The recomputation of a k-point run: ``rec0`` (point 0's one-point model, from
    ``recompute(run.point_view(0))``) with the law's fields (``L_law``, ``W``, ``W_rank``,
    ``e1``, ``v``, ``v_ker_W``, ``v_range_W``) and the twist splits rebuilt for k points, and the
    rows analysable for every point. Also returns the stacked per-step series: ``L_st``,
    ``L_sm`` (n, 4k, 6), their singular values and ranks, ``p`` (n, k, 3), ``s_hat``."""
    from dataclasses import replace

    rig, rtol = run.stereo_rig, rec0.rtol
    k, n = run.n_points, run.n_steps
    src = law_source(run)
    if src.mode == "logged":
        raise BadInput(f"{run.source}: a {k}-point run of law {run.law!r}, which cannot be evaluated here "
                       f"({src.detail.split(':')[0]}): the k-point analysis needs the law")
    p, s_hat, ok = points_at(run, rec0.analysable)  # step 1
    s = np.asarray(run.arrays["s"], dtype=float).reshape(n, k, 4)
    s_star = run.s_star.reshape(k, 4)
    p_star = triangulate(rig, s_star)
    L3d = stacked(rig, s_star, p_star)[2]
    Ld, Wd, Ed = _law(src, *stacked(rig, s_star, p_star), p_star, s_star)
    nan = np.nan
    series = {"L_st": np.full((n, 4 * k, 6), nan), "L_sm": np.full((n, 4 * k, 6), nan),
              "sv_L_st": np.full((n, 6), nan), "sv_L_sm": np.full((n, 6), nan),
              "rank_L_st": np.full(n, -1), "rank_L_sm": np.full(n, -1), "p": p, "s_hat": s_hat}
    f: dict[str, Any] = empty_law_outputs(n, 4 * k, Wd.shape[0])
    if ok.any():
        rows = np.flatnonzero(ok)
        stacks = _stacked_series(series, rig, rows, rtol)
        v = _points_command(f, run, src, (Ld, Wd, Ed, L3d), s, p, rows, rec0.v_sec[rows], rtol)
        # v_ker_L_st in point 0's eq. 6 basis: for two points ker L_st is the rotation about
        # their line, which passes through point 0, so it lies in that span
        split_twists(f, rows, v, stacks, p[rows, 0])
    return replace(rec0, analysable=ok, **f), series


def _stat(x: np.ndarray) -> dict[str, float | None]:
    x = x[np.isfinite(x)]
    if not x.size:
        return {"mean_abs": None, "rms": None, "last_100_mean_abs": None, "angle_rad": None}
    return {"mean_abs": _f(np.mean(np.abs(x))), "rms": _f(np.sqrt(np.mean(x**2))),
            "last_100_mean_abs": _f(np.mean(np.abs(x[-LAST_N:]))), "angle_rad": None}


def points_json(run: RunData, rec: Recomputed, series: dict[str, np.ndarray], error_px: np.ndarray) -> dict:
    """The ``points`` section of the report JSON of a k-point run (docs/report.md)."""
    k = run.n_points
    ok = rec.analysable
    nominal = nominal_case(run.stereo_rig, run.s_star, rec.rtol)
    exp = {name: nominal[name]["rank"] for name in ("L_st", "L_sm")}  # at s*: the geometry decides L_sm's

    def rank_stats(r: np.ndarray, expected: int) -> dict:
        r = r[ok]
        return {"min": int(r.min()) if r.size else None, "max": int(r.max()) if r.size else None,
                "expected": expected, "steps_not_expected": int(np.sum(r != expected))}

    out: dict[str, Any] = {
        "k": k,
        "markers": _marker_names(run),
        "nominal": nominal,
        "rank": {"L_st": rank_stats(series["rank_L_st"], exp["L_st"]),
                 "L_sm": rank_stats(series["rank_L_sm"], exp["L_sm"]),
                 "W": {"min": int(rec.W_rank[ok].min()) if ok.any() else None,
                       "max": int(rec.W_rank[ok].max()) if ok.any() else None}},
    }
    if k == 2 and ok.any():
        # per step: ker L_st (rank 5) against the rotation about the line through the current points
        rows = np.flatnonzero(ok & (series["rank_L_st"] == 5))
        if rows.size:
            _, _, Vt = np.linalg.svd(series["L_st"][rows])
            line = line_rotation(series["p"][rows, 0], series["p"][rows, 1])
            sin = np.linalg.norm(line - np.einsum("ni,ni->n", line, Vt[:, 5])[:, None] * Vt[:, 5], axis=1)
            out["ker_L_st_vs_line_rotation_max_deg"] = _f(np.degrees(np.arcsin(np.clip(sin.max(), 0, 1))))
    # the secondary task acts in ker W only
    W_dim = 6 - rec.W_rank[ok]
    sec = rec.phase_mask(Phase.SECONDARY)
    passed = np.linalg.norm(rec.v_ker_W[sec], axis=1) if sec.any() else np.zeros(0)
    dim = int(W_dim.max()) if W_dim.size else 0
    out["secondary_task"] = {
        "kernel_dim_W": dim if W_dim.size else None,
        "acts": bool(W_dim.size and W_dim.max() > 0),
        "v_ker_W_max_norm": _f(passed.max()) if passed.size else None,
        "note": ("ker W is empty: the secondary task has nothing to act on (the rig holds its pose)"
                 if W_dim.size and dim == 0 else f"ker W has dimension {dim}: the secondary task acts in it"),
    }
    # unwanted rotations: about the optical axis (w_z) and about the marker line (points 0 -> 1)
    phases: dict[str, Any] = {}
    for phase in Phase:
        sel = rec.phase_mask(phase)
        d: dict[str, Any] = {"roll_rate_rad_s": _stat(rec.v[sel, 5])}
        d["roll_rate_rad_s"]["angle_rad"] = _f(np.sum(rec.v[sel, 5]) * run.dt)
        if k >= 2 and sel.any():
            line = series["p"][sel, 1] - series["p"][sel, 0]
            line /= np.linalg.norm(line, axis=1, keepdims=True)
            w_line = np.einsum("ni,ni->n", rec.v[sel, 3:], line)
            d["line_rotation_rate_rad_s"] = _stat(w_line)
            d["line_rotation_rate_rad_s"]["angle_rad"] = _f(np.sum(w_line) * run.dt)
        err = error_px[sel].reshape(int(sel.sum()), k, 4)
        d["marker_final_error_norm_px"] = finite_list(np.linalg.norm(err[-1], axis=1)) if sel.any() else None
        d["marker_error_px_rms"] = finite_list(np.sqrt(np.mean(err**2, axis=(0, 2)))) if sel.any() else None
        phases[phase.label] = d
    out["phases"] = phases
    return out


def _marker_names(run: RunData) -> list[str]:
    t = run.metadata.get("target") or {}
    names = [m.get("name", f"m{i}") for i, m in enumerate(t.get("markers", []))]
    return names if len(names) == run.n_points else [f"m{i}" for i in range(run.n_points)]
