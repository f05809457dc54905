"""Batched recomputation of the paper's model over a whole run (section 2 and 3 of the paper).

From the logged features ``s`` (and ``p_e_true`` when the law used true depth) and the
*nominal* rig of the run metadata, for every step at once:

* ``L_l``, ``L_r`` (the 2x6 matrix under eq. 2), ``L_st`` (eq. 2), ``L_sm`` (eq. 5),
  ``L_3D`` (eq. 7), at the **current point**: ``p_e`` (triangulated from ``s``, or the true
  point) and its features ``s_hat = project_nominal(p_e)``. That is the paper's setting (a point
  and its two images, section 2.3). The measured ``s`` of a miscalibrated rig are *not* the
  nominal projection of any point (``feature_residual_px = |s - s_hat|``, ~8 px of vertical
  disparity on ``rough``), and ``L_st`` evaluated at raw ``s`` then has a small fourth singular
  value: the rank analysis is about the model, so it uses ``s_hat``;
* singular values, numerical ranks (``sigma_i > rtol * sigma_max``), kernel bases;
* principal angles between ``ker L_st`` and the span of the eq. 6 vectors, and between
  ``ker L_sm`` and ``ker L_st``; the eq. 8 residual ``|L_st - L_3D^st L_3D|``;
* the law's ``L``, ``W`` and ``e1`` at *its* evaluation point (desired / current / mean
  features, estimated / true depth), the command ``v = -lambda W+ e1 + gamma (I - W+ W) v_sec``
  (eq. 10-11), and that twist split into kernel and range parts of ``W``, ``L_st`` and ``L_sm``.

This deliberately does **not** call ``vslog.control`` for the paper's two laws: it rebuilds them
from the paper's equations with the ``vslog.model`` primitives, so that comparing it with what
the controller logged (:mod:`vslog_analysis.agreement`) is a real check of the controller's
model. Any other law is evaluated with its own methods, or taken from the log
(:mod:`vslog_analysis.law_source`).

Speed: the SVDs of ``L_st`` and ``L_sm`` (and the 3x3 of the principal angles) are one-sided
Jacobi SVDs over the whole chunk at once (:mod:`vslog.model.jacobi`, the stack in the last axis:
numpy's batched LAPACK SVD costs more in call overhead per 4x6 matrix than its arithmetic;
benchmarks/bench_sweep.py prints both per matrix), preconditioned by the
left singular vectors at s*; the batch is cut into chunks (their working set fits the L2 cache)
spread over a small thread pool, everything else is elementwise or tiny matmuls.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, fields

import numpy as np

from vslog.defaults import ORBIT_AMPLITUDE_M, ORBIT_OMEGA_RAD_S, PROJECTOR_SWITCH
from vslog.errors import BadInput
from vslog.model import (
    RTOL,
    StereoRig,
    complement_rows_soa,
    depth_from_disparity,
    interaction_3d,
    large_projection_operator,
    point_interaction,
    rows_of,
    screw_transform,
    stereo_point_jacobian,
    svd_rows_soa,
    triangulate,
)
from vslog.step import Phase

from .kernels import eq6_coordinates, eq6_sines, split_kernel_range
from .law_source import LawSource, law_source
from .rundata import RunData

#: Expected kernel dimensions for one point (paper section 2.3).
KER_DIM_ST = 3
KER_DIM_SM = 2
#: Rows per chunk of the batched computation (fits the working set of a chunk in L2 cache).
CHUNK = 8192


@dataclass(frozen=True)
class Recomputed:
    """Per-step recomputed series of one run; arrays of length ``n`` (the run's steps).

    Rows of steps that cannot be analysed (lost features, non-finite ``s``, point at or behind
    infinity) hold NaN (ranks: -1); ``analysable`` says which rows are real. Twists are in
    ``F_e``. ``v`` is the recomputed command (zero on lost steps: the loop holds the rig still).
    """

    rtol: float  # rank tolerance: sigma_i counts when > rtol * sigma_max
    law: str
    law_source: LawSource  # how the law was evaluated: rebuilt, its own methods, or as logged
    interaction: str  # where the law's matrices are evaluated: desired / current / mean (logged: as logged)
    depth: str  # which depth the matrices use at the current features: estimated / true
    analysable: np.ndarray  # (n,) bool
    iteration: np.ndarray  # (n,) int
    t: np.ndarray  # (n,) sim_time, s
    phase: np.ndarray  # (n,) int, vslog.step.Phase values
    p_e_hat: np.ndarray  # (n, 3) the point triangulated from s with the nominal rig, F_e, m
    p_e: np.ndarray  # (n, 3) the point the matrices are evaluated with (p_e_hat, or p_e_true for depth='true')
    s_hat: np.ndarray  # (n, 4) nominal projection of p_e: the features L_st, L_sm are evaluated at, px
    feature_residual_px: np.ndarray  # (n,) |s - s_hat|: how far the measured s are from the nominal model
    z_hat: np.ndarray  # (n,) eq. 14 depth b Fu / (u_l - u_r), m
    L_st: np.ndarray  # (n, 4, 6) eq. 2 at the current point (s_hat, depths of p_e)
    L_sm: np.ndarray  # (n, 4, 6) eq. 5 at the current point
    L_3D: np.ndarray  # (n, 3, 6) eq. 7 at p_e
    sv_L_st: np.ndarray  # (n, 4) singular values, descending
    sv_L_sm: np.ndarray  # (n, 4)
    rank_L_st: np.ndarray  # (n,) int
    rank_L_sm: np.ndarray  # (n,) int
    # (n, 6, 3) orthonormal basis of the complement of the 3 leading right singular vectors (some
    # basis of the kernel: any use must not depend on which)
    ker_L_st: np.ndarray
    ker_L_sm: np.ndarray  # (n, 6, 2) the same, of the 4 leading ones
    angles_st_eq6_rad: np.ndarray  # (n, 3) principal angles ker L_st vs span(eq. 6), ascending
    angles_sm_st_rad: np.ndarray  # (n, 2) principal angles ker L_sm vs ker L_st, ascending
    eq8_residual_rel: np.ndarray  # (n,) max |L_st - L_3D^st L_3D| / max |L_st|
    L_law: np.ndarray  # (n, 4, 6) the law's L (L_st or L_sm) at its evaluation point
    W: np.ndarray  # (n, m, 6) the law's W at its evaluation point
    W_rank: np.ndarray  # (n,) int
    e1: np.ndarray  # (n, m) primary task error (m for real_stereo, px for stacked_mono)
    v_sec: np.ndarray  # (n, 6) secondary-task feed-forward v_sec(t)
    v: np.ndarray  # (n, 6) the recomputed command, eq. 10-11
    v_ker_W: np.ndarray  # (n, 6) part of v in ker W
    v_range_W: np.ndarray  # (n, 6) part of v in ker(W)^perp
    v_ker_L_st: np.ndarray  # (n, 6) part of v in ker L_st (moves the rig, not the images)
    v_range_L_st: np.ndarray  # (n, 6)
    v_ker_L_sm: np.ndarray  # (n, 6)
    v_range_L_sm: np.ndarray  # (n, 6)
    # (n, 3) coordinates of v_ker_L_st in the eq. 6 basis (v1, v2, v3): rotation rates about axes through p
    v_eq6: np.ndarray

    @property
    def n(self) -> int:
        return int(self.iteration.shape[0])

    @property
    def L_l(self) -> np.ndarray:
        """(n, 2, 6) the left camera's point interaction matrix (in F_l), the top of ``L_sm``."""
        return self.L_sm[:, :2]

    @property
    def L_r(self) -> np.ndarray:
        return self.L_sm[:, 2:]

    def phase_mask(self, phase: Phase | int) -> np.ndarray:
        """Analysable steps of one phase."""
        return self.analysable & (self.phase == int(phase))

    def field_names(self) -> list[str]:
        return [f.name for f in fields(self)]


# -- the secondary task (section 4.1) ------------------------------------------------------------
def secondary_velocity(run: RunData) -> np.ndarray:
    """``v_sec(t) = (A_x w_x cos(w_x t), -A_y w_y sin(w_y t), 0, 0, 0, 0)`` with ``t`` from the
    start of the secondary phase (iteration - positioning_steps) * dt, zero during positioning."""
    cfg = run.config
    if run.imported:  # the recording's secondary task is not known
        return np.full((run.n_steps, 6), np.nan)
    sec = cfg.get("secondary", {})
    ax, ay = (float(a) for a in sec.get("amplitude_m", cfg.get("amplitude_m", ORBIT_AMPLITUDE_M)))
    wx, wy = (float(w) for w in sec.get("omega_rad_s", cfg.get("omega_rad_s", ORBIT_OMEGA_RAD_S)))
    it = run.arrays["iteration"].astype(float)
    on = run.arrays["phase"] == int(Phase.SECONDARY)
    # from the first secondary iteration: the configured positioning steps, or earlier where a stop
    # rule ended positioning
    stopping = cfg.get("stop_sumsq") is not None or cfg.get("stop_px") is not None
    first = float(it[on][0]) if on.any() and stopping else run.positioning_steps
    t = (it - first) * run.dt
    v = np.zeros((len(it), 6))
    v[on, 0] = ax * wx * np.cos(wx * t[on])
    v[on, 1] = -ay * wy * np.sin(wy * t[on])
    return v


# -- small closed forms ------------------------------------------------------------------------
def _sym2_eigvals(a: np.ndarray, b: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (min, max) of symmetric 2x2 ``[[a, b], [b, d]]``; the small one as det / max
    (no cancellation)."""
    m = 0.5 * (a + d)
    r = np.hypot(0.5 * (a - d), b)
    lmax = m + r
    with np.errstate(divide="ignore", invalid="ignore"):
        lmin = np.where(lmax > 0, (a * d - b * b) / lmax, 0.0)
    return np.clip(lmin, 0.0, None), np.clip(lmax, 0.0, None)


# -- the law at its evaluation point -----------------------------------------------------------
@dataclass(frozen=True)
class _LawAt:
    """The law's matrices at the desired features (constant over the run; None for a law taken
    from the log, whose matrices are the logged ones)."""

    L: np.ndarray | None  # (4, 6)
    W: np.ndarray | None  # (m, 6)
    E: np.ndarray | None  # (m, 4): e1 = E (s - s*)
    L3st: np.ndarray  # (4, 3)
    p: np.ndarray  # (3,)
    # left singular vectors of L_st, L_sm at s* (None if not finite): the preconditioners of the
    # per-step Jacobi SVDs (near s* the rotated rows U0^T L are nearly orthogonal already)
    U0_st: np.ndarray | None
    U0_sm: np.ndarray | None


def _law_blocks(law: str, L_st, L_sm, L3st, p) -> tuple[np.ndarray, np.ndarray]:
    """``(L, W)`` of a law from the batched blocks: real stereo ``(L_st, L_3D(p))``, stacked mono
    ``(L_sm, L_sm)`` (paper section 3, the table under eq. 11)."""
    if law == "real_stereo":
        return L_st, interaction_3d(p)
    return L_sm, L_sm


def _error_map(law: str, L3st: np.ndarray) -> np.ndarray:
    """``E`` with ``e1 = E (s - s*)``: ``(L_3D^st)+`` (a 3D point error, eq. 8-9) or the identity."""
    if law == "real_stereo":
        return np.linalg.pinv(L3st)
    return np.broadcast_to(np.eye(4), L3st.shape[:-2] + (4, 4))


def _law_at(src: LawSource, s: np.ndarray, L_st, L_sm, L3st, p) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(L, W, E)`` of the law at features ``s`` (N, 4) with points ``p`` (N, 3): the rebuild of
    the paper's laws, or the law's own methods (``src.mode == "law"``)."""
    if src.mode == "law":
        return src.blocks(s[:, None], p[:, None], L3st[:, None])
    L, W = _law_blocks(src.name, L_st, L_sm, L3st, p)
    return L, W, _error_map(src.name, L3st)


def _desired(rig: StereoRig, src: LawSource | str, s_star: np.ndarray) -> _LawAt:
    """The law's matrices at ``s*`` (``src``: a law source, or the name of a law rebuilt here)."""
    if isinstance(src, str):
        src = LawSource(src, "rebuilt", "")
    p = triangulate(rig, s_star)
    z_l, z_r = rig.depths(p)
    L_l = point_interaction(s_star[0], s_star[1], z_l, rig.left.fu, rig.left.fv)
    L_r = point_interaction(s_star[2], s_star[3], z_r, rig.right.fu, rig.right.fv)
    L_st = np.concatenate([L_l @ screw_transform(rig.e_T_l), L_r @ screw_transform(rig.e_T_r)], -2)
    L_sm = np.concatenate([L_l, L_r], -2)
    L3st = stereo_point_jacobian(rig, s_star, z_l, z_r)
    L = W = E = None
    if src.mode != "logged":
        L, W, E = (x[0] for x in _law_at(src, s_star[None], L_st[None], L_sm[None], L3st[None], p[None]))
    U0_st, U0_sm = (np.linalg.svd(M)[0] if np.isfinite(M).all() else None for M in (L_st, L_sm))
    return _LawAt(L=L, W=W, E=E, L3st=L3st, p=p, U0_st=U0_st, U0_sm=U0_sm)


# -- the recomputation -------------------------------------------------------------------------
@dataclass(frozen=True)
class _Points:
    """Which rows can be analysed, and the point and features the matrices are evaluated at."""

    ok: np.ndarray  # (n,) bool: logged valid, finite, a point in front of both cameras
    p_hat: np.ndarray  # (n, 3) triangulated from s (nominal rig), NaN where not ok
    p: np.ndarray  # (n, 3) p_hat, or the true point for depth='true'
    z_l: np.ndarray  # (n,) depths of p in the nominal cameras
    z_r: np.ndarray
    s_hat: np.ndarray  # (n, 4) nominal projection of p


def _points(run: RunData, rig: StereoRig, depth: str, s: np.ndarray) -> _Points:
    """Step 1: the analysable rows and their points (the paper's setting, section 2.3)."""
    a = run.arrays
    n = run.n_steps
    p_true = np.asarray(a["p_e_true"], dtype=float)[:, :3] if "p_e_true" in a else np.full((n, 3), np.nan)
    if depth == "true" and "p_e_true" not in a:
        raise BadInput(f"{run.source}: the law used true depth but the log has no p_e_true")
    ok = np.asarray(a["valid"], dtype=bool) & np.isfinite(s).all(1)
    if depth == "true":
        ok &= np.isfinite(p_true).all(1)
    if rig.is_parallel():
        with np.errstate(invalid="ignore"):
            ok &= (s[:, 0] - s[:, 2]) > 0  # eq. 14: positive disparity (s may hold NaN here)
    p_hat = np.full((n, 3), np.nan)
    if ok.any():
        p_hat[ok] = triangulate(rig, s[ok])
    p = p_true if depth == "true" else p_hat
    z_l, z_r = np.full(n, np.nan), np.full(n, np.nan)
    if ok.any():
        z_l[ok], z_r[ok] = rig.depths(p[ok])
    with np.errstate(invalid="ignore"):
        ok &= (z_l > 0) & (z_r > 0)
    s_hat = np.full((n, 4), np.nan)
    if ok.any():
        s_hat[ok] = rig.project(p[ok])
    return _Points(ok=ok, p_hat=p_hat, p=p, z_l=z_l, z_r=z_r, s_hat=s_hat)


def empty_law_outputs(n: int, mk: int, m: int) -> dict[str, np.ndarray]:
    """The law's per-step fields of :class:`Recomputed` before any row is filled: ``L_law``
    (n, mk, 6), ``W`` (n, m, 6), ``W_rank``, ``e1`` (n, m), the command ``v`` and its splits,
    ``v_eq6``; NaN (ranks -1), ``v`` zero (the loop holds the rig still on steps it cannot use).

    Args:
        n: the run's steps.
        mk: the rows of the stacked features (4 for one point on the stereo rig, 2Nk in general).
        m: the rows of the law's task (``W``, ``e1``).
    """
    nan = np.nan
    return {
        "L_law": np.full((n, mk, 6), nan), "W": np.full((n, m, 6), nan), "W_rank": np.full(n, -1, dtype=np.int64),
        "e1": np.full((n, m), nan), "v": np.zeros((n, 6)), "v_ker_W": np.full((n, 6), nan),
        "v_range_W": np.full((n, 6), nan), "v_ker_L_st": np.full((n, 6), nan), "v_range_L_st": np.full((n, 6), nan),
        "v_ker_L_sm": np.full((n, 6), nan), "v_range_L_sm": np.full((n, 6), nan), "v_eq6": np.full((n, 3), nan),
    }


def _empty_outputs(n: int, m: int) -> dict[str, np.ndarray]:
    """Step 2: every per-step output, NaN (ranks -1) until a chunk fills its rows; ``v`` is zero
    (the loop holds the rig still on steps it cannot use)."""
    nan = np.nan
    return {
        "L_st": np.full((n, 4, 6), nan), "L_sm": np.full((n, 4, 6), nan), "L_3D": np.full((n, 3, 6), nan),
        "sv_L_st": np.full((n, 4), nan), "sv_L_sm": np.full((n, 4), nan),
        "rank_L_st": np.full(n, -1, dtype=np.int64), "rank_L_sm": np.full(n, -1, dtype=np.int64),
        "ker_L_st": np.full((n, 6, KER_DIM_ST), nan), "ker_L_sm": np.full((n, 6, KER_DIM_SM), nan),
        "angles_st_eq6_rad": np.full((n, 3), nan), "angles_sm_st_rad": np.full((n, 2), nan),
        "eq8_residual_rel": np.full(n, nan), **empty_law_outputs(n, 4, m),
    }


@dataclass(frozen=True)
class _Batch:
    """What every chunk of one run's recomputation shares (read-only, but ``out``: each chunk
    writes its own rows)."""

    rig: StereoRig
    law: LawSource
    interaction: str  # desired / current / mean; "logged" for a law taken from the log
    rtol: float
    lam: float
    gamma: float
    s: np.ndarray  # (n, 4) logged features
    de: np.ndarray  # (n, 4) s - s*
    v_sec: np.ndarray  # (n, 6)
    pts: _Points
    des: _LawAt
    M_l: np.ndarray  # l_M_e, r_M_e: the screw transforms of eq. 2
    M_r: np.ndarray
    law_rtol: float  # the law's pseudo-inverse threshold (its W+ and W's rank): the run's pinv_threshold
    switch: tuple[float, float] | None  # the large projector's (e0, e1) for the secondary task; None: classic
    v_jla: np.ndarray | None  # (n, 6) the logged joint-limit avoidance twist (in v_cmd), else None
    v_cmd: np.ndarray | None  # (n, 6) an imported recording's command (data, not eq. 10-11), else None
    logged: dict[str, np.ndarray] | None  # the logged L, W, e1 of a law taken from the log, else None
    W_pinv: np.ndarray | None  # W+ and I - W+ W at s* (interaction='desired' only)
    P: np.ndarray | None
    out: dict[str, np.ndarray]

    def blocks(self, sx: np.ndarray, zl: np.ndarray, zr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(L_st, L_sm)`` at features ``sx``: eq. 2 (``L_i i_M_e`` stacked) and eq. 5 (``L_i`` stacked)."""
        rig = self.rig
        L_l = point_interaction(sx[:, 0], sx[:, 1], zl, rig.left.fu, rig.left.fv)
        L_r = point_interaction(sx[:, 2], sx[:, 3], zr, rig.right.fu, rig.right.fv)
        return np.concatenate([L_l @ self.M_l, L_r @ self.M_r], 1), np.concatenate([L_l, L_r], 1)


def _desired_law(batch_out: dict[str, np.ndarray], des: _LawAt, rtol: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Step 3 (interaction='desired'): the law's matrices are constant over the run: one
    pseudo-inverse, broadcast views (no per-step copies). Returns ``(W+, I - W+ W)``."""
    assert des.W is not None and des.L is not None
    m = des.W.shape[0]
    W_pinv = np.linalg.pinv(des.W, rcond=rtol)
    P = np.eye(6) - W_pinv @ des.W
    sv_W = np.linalg.svd(des.W, compute_uv=False)
    batch_out["L_law"] = np.broadcast_to(des.L, (n, 4, 6))
    batch_out["W"] = np.broadcast_to(des.W, (n, m, 6))
    batch_out["W_rank"] = np.full(n, int(np.sum(sv_W > rtol * sv_W[0])), dtype=np.int64)
    return W_pinv, P


def _model_chunk(b: _Batch, rows) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Step 4a, one chunk: ``L_st``, ``L_sm``, ``L_3D`` at the current point, their SVDs, ranks,
    kernels, the principal angles and the eq. 8 residual, written into ``b.out``. Returns the
    row-space bases of ``L_st`` and ``L_sm`` and the points (3, c) for step 4b."""
    out, rtol, des = b.out, b.rtol, b.des
    sc, pc, zl, zr = b.pts.s_hat[rows], b.pts.p[rows], b.pts.z_l[rows], b.pts.z_r[rows]
    L_st, L_sm = b.blocks(sc, zl, zr)
    L_3D = interaction_3d(pc)  # eq. 7
    # SVDs by one-sided Jacobi on the rows, the stack in the last axis (vslog.model.jacobi):
    # sv (4, c) descending, V (4, 6, c) right singular vectors as rows
    sv_st, V_st = svd_rows_soa(rows_of(L_st), U0=des.U0_st)
    sv_sm, V_sm = svd_rows_soa(rows_of(L_sm), U0=des.U0_sm)
    Vr_st = V_st[:6 - KER_DIM_ST]  # row space of L_st (3 rows)
    K_st = complement_rows_soa(Vr_st)  # (3, 6, c) its complement: ker L_st as rows
    K_sm = complement_rows_soa(V_sm[:6 - KER_DIM_SM])  # (2, 6, c)
    pT = np.ascontiguousarray(pc.T)
    sin = eq6_sines(Vr_st, pT)
    B = np.einsum("kic,lic->klc", Vr_st, K_sm)  # (3, 2, c): Vr_st ker_sm
    g = np.einsum("kic,kjc->ijc", B, B)
    lo, hi = _sym2_eigvals(g[0, 0], g[0, 1], g[1, 1])
    # Eq. 8: L_st = L_3D^st L_3D.
    L3st = stereo_point_jacobian(b.rig, sc, zl, zr)
    out["L_st"][rows], out["L_sm"][rows], out["L_3D"][rows] = L_st, L_sm, L_3D
    out["sv_L_st"][rows], out["sv_L_sm"][rows] = sv_st.T, sv_sm.T
    out["rank_L_st"][rows] = np.sum(sv_st > rtol * sv_st[:1], axis=0)
    out["rank_L_sm"][rows] = np.sum(sv_sm > rtol * sv_sm[:1], axis=0)
    out["ker_L_st"][rows] = K_st.T
    out["ker_L_sm"][rows] = K_sm.T
    out["angles_st_eq6_rad"][rows] = np.arcsin(np.clip(sin.T, 0.0, 1.0))
    out["angles_sm_st_rad"][rows] = np.arcsin(np.sqrt(np.clip(np.stack([lo, hi], 1), 0.0, 1.0)))
    out["eq8_residual_rel"][rows] = np.abs(L_st - L3st @ L_3D).max(axis=(1, 2)) / np.abs(L_st).max(axis=(1, 2))
    return np.moveaxis(Vr_st, -1, 0), np.moveaxis(V_sm[:6 - KER_DIM_SM], -1, 0), pT


def _law_chunk(b: _Batch, rows, Vr_st: np.ndarray, Vr_sm: np.ndarray, pT: np.ndarray) -> None:
    """Step 4b, one chunk: the law at its evaluation point, the command of eq. 10-11 and its
    split into kernel and range parts of ``W``, ``L_st`` and ``L_sm``, written into ``b.out``."""
    out, rtol, des = b.out, b.law_rtol, b.des
    if b.interaction == "desired":
        assert b.W_pinv is not None and b.P is not None and des.E is not None and des.W is not None
        e1 = b.de[rows] @ des.E.T
        v_prim = e1 @ b.W_pinv.T
        if b.switch is None:
            v_sec_p = b.v_sec[rows] @ b.P.T
        else:  # the large projection operator, per step (it depends on e1)
            P_sec = large_projection_operator(des.W, e1, b.P, *b.switch)
            v_sec_p = np.einsum("nij,nj->ni", P_sec, b.v_sec[rows])
        Pc = b.P
    else:
        if b.logged is not None:  # the law's matrices and error as logged (law_source mode "logged")
            Lc, Wc, e1 = b.logged["L"][rows], b.logged["W"][rows], b.logged["e1"][rows]
        else:
            # The controller evaluates at the measured s (with the depths of p), not at s_hat.
            s_raw, pc, zl, zr = b.s[rows], b.pts.p[rows], b.pts.z_l[rows], b.pts.z_r[rows]
            L3c = stereo_point_jacobian(b.rig, s_raw, zl, zr)
            Lc, Wc, E = _law_at(b.law, s_raw, *b.blocks(s_raw, zl, zr), L3c, pc)
            if b.interaction == "mean":
                assert des.L is not None and des.W is not None
                Lc, Wc, L3c = 0.5 * (Lc + des.L), 0.5 * (Wc + des.W), 0.5 * (L3c + des.L3st)
                E = _law_at(b.law, s_raw, *b.blocks(s_raw, zl, zr), L3c, pc)[2]
            e1 = np.einsum("nij,nj->ni", E, b.de[rows])
        Wp = np.linalg.pinv(Wc, rcond=rtol)
        Pc = np.eye(6) - Wp @ Wc
        v_prim = np.einsum("nij,nj->ni", Wp, e1)
        P_sec = Pc if b.switch is None else large_projection_operator(Wc, e1, Pc, *b.switch)
        v_sec_p = np.einsum("nij,nj->ni", P_sec, b.v_sec[rows])
        svW = np.linalg.svd(Wc, compute_uv=False)
        out["L_law"][rows], out["W"][rows] = Lc, Wc
        out["W_rank"][rows] = np.sum(svW > rtol * svW[:, :1], axis=1)
    # an imported recording's command is data (the lab's controller), not eq. 10-11 of ours
    v = b.v_cmd[rows] if b.v_cmd is not None else -b.lam * v_prim + b.gamma * v_sec_p
    if b.v_jla is not None:  # the joint-limit avoidance's twist: logged (it needs the arm's Jacobian)
        v = v + b.v_jla[rows]
    v_ker_W = v @ Pc.T if Pc.ndim == 2 else np.einsum("nij,nj->ni", Pc, v)
    v_ker_st, v_range_st = split_kernel_range(Vr_st, v)
    v_ker_sm, v_range_sm = split_kernel_range(Vr_sm, v)
    out["v_eq6"][rows] = eq6_coordinates(v_ker_st, pT)
    out["e1"][rows], out["v"][rows] = e1, v
    out["v_ker_W"][rows], out["v_range_W"][rows] = v_ker_W, v - v_ker_W
    out["v_ker_L_st"][rows], out["v_range_L_st"][rows] = v_ker_st, v_range_st
    out["v_ker_L_sm"][rows], out["v_range_L_sm"][rows] = v_ker_sm, v_range_sm


def _chunk(b: _Batch, rows) -> None:
    _law_chunk(b, rows, *_model_chunk(b, rows))


def _run_chunks(b: _Batch, threads: int | None) -> None:
    """Step 4: the analysable rows in chunks of :data:`CHUNK`, over a small thread pool (numpy's
    array operations release the GIL)."""
    idx = np.flatnonzero(b.pts.ok)
    pieces = [idx[i:i + CHUNK] for i in range(0, idx.size, CHUNK)]
    # contiguous runs of rows as slices: cheaper than fancy indexing on the hot path
    jobs = [slice(int(r[0]), int(r[-1]) + 1) if r[-1] - r[0] + 1 == r.size else r for r in pieces]
    workers = threads if threads is not None else min(2, os.cpu_count() or 1)
    if workers > 1 and len(jobs) > 1:
        with ThreadPoolExecutor(workers) as pool:
            list(pool.map(lambda rows: _chunk(b, rows), jobs))
    else:
        for j in jobs:
            _chunk(b, j)


def _logged_law(run: RunData) -> dict[str, np.ndarray]:
    """The logged ``L``, ``W`` and ``e1`` of a law the analysis cannot evaluate (BadInput when the
    log lacks them)."""
    missing = [k for k in ("L", "W", "e1") if k not in run.arrays or np.size(run.arrays[k]) == 0]
    if missing:
        raise BadInput(f"{run.source}: law {run.law!r} cannot be evaluated here and the log has no "
                       f"{', '.join(missing)} to report from")
    return {k: np.asarray(run.arrays[k], dtype=float) for k in ("L", "W", "e1")}


def recompute(run: RunData, rtol: float = RTOL, *, threads: int | None = None) -> Recomputed:
    """Recompute the model over every step of ``run`` (see the module docstring).

    ``rtol``: the relative rank tolerance (default ``vslog.model.RTOL``). ``threads``: worker
    threads for the chunked SVDs (default: up to 2, the CPU count).
    """
    rig = run.stereo_rig
    cfg = run.config
    src = law_source(run)
    interaction = str(cfg.get("interaction", "desired")) if src.mode != "logged" else "logged"
    depth = str(cfg.get("depth", "estimated"))
    a = run.arrays
    n = run.n_steps
    s = np.asarray(a["s"], dtype=float)
    pts = _points(run, rig, depth, s)
    des = _desired(rig, src, run.s_star)
    logged = _logged_law(run) if src.mode == "logged" else None
    W0 = logged["W"] if logged is not None else des.W
    assert W0 is not None
    out = _empty_outputs(n, W0.shape[-2])
    law_rtol = float(cfg.get("pinv_threshold", rtol))
    W_pinv, P = _desired_law(out, des, law_rtol, n) if interaction == "desired" else (None, None)
    switch = tuple(float(x) for x in cfg.get("projector_switch", PROJECTOR_SWITCH)) \
        if cfg.get("projector", "classic") == "large" else None
    v_jla = np.asarray(a["v_jla"], dtype=float) if "v_jla" in a else None
    batch = _Batch(rig=rig, law=src, interaction=interaction, rtol=rtol, lam=run.lam, gamma=run.gamma, s=s,
                   de=s - run.s_star, v_sec=secondary_velocity(run), pts=pts, des=des, logged=logged,
                   law_rtol=law_rtol, switch=switch, v_jla=v_jla,  # type: ignore[arg-type]
                   v_cmd=np.asarray(a["v_cmd"], dtype=float) if run.imported else None,
                   M_l=screw_transform(rig.e_T_l), M_r=screw_transform(rig.e_T_r), W_pinv=W_pinv, P=P, out=out)
    _run_chunks(batch, threads)
    ok = pts.ok
    z_hat = np.full(n, np.nan)
    with np.errstate(invalid="ignore"):
        positive = ok & ((s[:, 0] - s[:, 2]) > 0)
    if positive.any():
        z_hat[positive] = depth_from_disparity(rig, s[positive])  # eq. 14
    return Recomputed(rtol=float(rtol), law=run.law, law_source=src, interaction=interaction, depth=depth,
                      analysable=ok,
                      iteration=np.asarray(a["iteration"]), t=np.asarray(a["sim_time"], dtype=float),
                      phase=np.asarray(a["phase"]), p_e_hat=pts.p_hat, p_e=np.where(ok[:, None], pts.p, np.nan),
                      s_hat=pts.s_hat, feature_residual_px=np.linalg.norm(s - pts.s_hat, axis=1),
                      z_hat=z_hat, v_sec=batch.v_sec, **out)
