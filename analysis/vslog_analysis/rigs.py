"""The recomputation of a run on a rig of N cameras (1 to 4), or of any law the stereo fast path
(:mod:`vslog_analysis.batched`) does not rebuild: ``ibvs``, an adaptive gain, a depth other than
triangulated or true.

From the logged features and the nominal rig, for every step and all k points at once:

* the points the law's matrices use (triangulated from the N >= 2 cameras, the ground truth, or
  with one camera back-projected at the goal's or a constant depth) and their nominal
  projections ``s_hat``;
* each camera's block ``L_i i_M_e``, the **proper** stack ``[L_i i_M_e]`` (``L_st`` in the
  report's names) and the **naive** one ``[L_i]`` (``L_sm``) at ``s_hat``, their singular
  values, ranks and kernels, the eq. 8 residual of the proper stack;
* the law's ``L``, ``W``, ``e1`` at its evaluation point and the command of eq. 10-11 with the
  gain (a constant, or ViSP's adaptive gain at ``|W+ e1|_inf``), split along ``ker W`` and the
  two stacks' row spaces.

Like :mod:`vslog_analysis.batched` it does not call ``vslog.control``: the laws are rebuilt
from the model, so that the agreement check holds the controller to them. It fills the same
:class:`~vslog_analysis.batched.Recomputed` (``L_st``/``L_sm`` are the proper and naive stacks,
2Nk x 6) and, in :func:`rig_json`, the report's ``rig`` section.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vslog.errors import BadInput
from vslog.json_numbers import finite_or_none as _f  # a JSON number: NaN and infinities as null
from vslog.model import (
    RTOL,
    Rig,
    StereoRig,
    interaction_3d,
    kernel_basis_eq6,
    principal_angles,
    rig_point_jacobian,
    stacked_interactions,
    stacking_at,
    triangulate,
)

from .batched import Recomputed, empty_law_outputs, secondary_velocity
from .kernels import split_twists
from .law_source import LawSource
from .rundata import RunData

LAWS = ("real_stereo", "stacked_mono", "ibvs")
#: The law source of a run this path rebuilds (vslog_analysis.law_source).
REBUILT = "the analysis rebuilds the law from the paper's equations, independently of the controller"


def needs_rig_path(run: RunData) -> bool:
    """Whether the run is recomputed here rather than by the stereo fast path: a rig that is not
    the stereo pair, the ``ibvs`` law, an adaptive gain, or a depth other than estimated/true."""
    cfg = run.config
    return (not isinstance(run.nominal_rig, StereoRig) or run.law == "ibvs" or isinstance(cfg.get("gain"), dict)
            or cfg.get("depth", "estimated") not in ("estimated", "true"))


def gain_of(run: RunData):
    """The run's gain as a function of ``x = |W+ e1|_inf`` (rebuilt from the config, ViSP's formula)."""
    g = run.config.get("gain")
    if isinstance(g, dict) and g.get("kind") == "adaptive":
        l0, linf, slope = float(g["at_zero"]), float(g["at_infinity"]), float(g["slope_at_zero"])
        a = l0 - linf
        return lambda x: a * np.exp(-(slope / a) * x) + linf
    lam = run.lam
    return lambda x: np.full(np.shape(x), lam)


def desired_points(run: RunData, rig: Rig) -> np.ndarray:
    """``p*`` (k, 3): triangulated from ``s*`` with two or more cameras, the config's with one."""
    per = 2 * rig.n_cameras
    s_star = run.s_star.reshape(-1, per)
    if rig.n_cameras >= 2:
        return triangulate(rig, s_star)
    p = run.config.get("p_star")
    if p is None:
        raise BadInput(f"{run.source}: a one-camera run needs p_star (the goal's points) in its config")
    return np.asarray(p, dtype=float).reshape(-1, 3)


def current_points(run: RunData, rig: Rig, s: np.ndarray, rows: np.ndarray, p_star: np.ndarray) -> np.ndarray:
    """The points (len(rows), k, 3) the law uses at the features ``s`` (n, k, 2N) of ``rows``."""
    depth = run.config.get("depth", "estimated")
    k = s.shape[1]
    if depth == "true":
        return np.asarray(run.arrays["p_e_true"], dtype=float)[rows].reshape(len(rows), k, 3)
    if depth == "estimated":
        return triangulate(rig, s[rows])
    cam = rig.cameras[0]
    z = cam.to_camera(p_star)[:, 2] if depth == "desired" else float(depth)
    return cam.back_project(s[rows][..., 0:2], np.broadcast_to(z, (len(rows), k)))


def _law(law: str, rig: Rig, s: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(L, W, L3st)`` of a law at features ``s`` (..., k, 2N) and points ``p`` (..., k, 3): the
    table of the laws (docs/theory.md): real_stereo ``(proper, L_3D(p))``, stacked_mono
    ``(naive, naive)``, ibvs ``(proper, proper)``; ``L3st`` (..., k, 2N, 3)."""
    z = np.stack(rig.depths(p), -1)
    proper, naive, _ = stacked_interactions(rig, s, z)
    L3st = rig_point_jacobian(rig, s, z)
    if law == "real_stereo":
        W = interaction_3d(p)
        return proper, W.reshape(*W.shape[:-3], -1, 6), L3st
    if law == "stacked_mono":
        return naive, naive, L3st
    return proper, proper, L3st


def _error_map(law: str, L3st: np.ndarray) -> np.ndarray:
    """``E`` (..., m, 2Nk) with ``e1 = E (s - s*)``: the block diagonal of the per-point
    ``(L_3D^st)+`` for real stereo (eq. 8-9), the identity for the pixel laws."""
    lead, k, per = L3st.shape[:-3], L3st.shape[-3], L3st.shape[-2]
    if law != "real_stereo":
        return np.broadcast_to(np.eye(k * per), (*lead, k * per, k * per))
    blocks = np.linalg.pinv(L3st)
    E = np.zeros((*lead, 3 * k, per * k))
    for i in range(k):
        E[..., 3 * i:3 * i + 3, per * i:per * i + per] = blocks[..., i, :, :]
    return E


def _rank(sv: np.ndarray, rtol: float) -> np.ndarray:
    return np.asarray(np.sum(sv > rtol * sv[..., :1], axis=-1))


def z_hat_of(rig: Rig, s: np.ndarray, p0: np.ndarray) -> np.ndarray:
    """What the controller logs as ``z_hat``: eq. 14 on a stereo rig (its first point), else the
    z in ``F_e`` of the first point it uses."""
    if isinstance(rig, StereoRig):
        d = s[:, 0, 0] - s[:, 0, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(d > 0, rig.baseline * rig.fu / d, np.nan)
    return p0[:, 2].copy()


@dataclass(frozen=True)
class _RigPoints:
    """Which rows can be analysed, and the points and features the matrices are evaluated at."""

    s: np.ndarray  # (n, k, 2N) logged features
    p: np.ndarray  # (n, k, 3) the points the law uses (current_points), NaN where not ok
    z: np.ndarray  # (n, k, N) their depths in the nominal cameras
    s_hat: np.ndarray  # (n, k, 2N) their nominal projections
    ok: np.ndarray  # (n,) bool: logged valid, finite, every point in front of every camera


def _rig_points(run: RunData, rig: Rig, p_star: np.ndarray) -> _RigPoints:
    """Step 1: the analysable rows and their points."""
    a = run.arrays
    n, k = run.n_steps, run.n_points
    s = np.asarray(a["s"], dtype=float).reshape(n, k, rig.features_per_point)
    ok = np.asarray(a["valid"], dtype=bool) & np.isfinite(s).all((1, 2))
    if run.config.get("depth", "estimated") == "true":
        if "p_e_true" not in a:
            raise BadInput(f"{run.source}: the law used true depth but the log has no p_e_true")
        ok &= np.isfinite(np.asarray(a["p_e_true"], dtype=float)).all(1)
    p = np.full((n, k, 3), np.nan)
    rows = np.flatnonzero(ok)
    if rows.size:
        try:
            p[rows] = current_points(run, rig, s, rows, p_star)
        except ValueError:  # a degenerate step among them: one by one
            for r in rows:
                try:
                    p[r] = current_points(run, rig, s, np.array([r]), p_star)[0]
                except ValueError:
                    ok[r] = False
    with np.errstate(invalid="ignore"):
        z = np.stack(rig.depths(p), -1)  # (n, k, N)
        ok &= np.isfinite(z).all((1, 2)) & (z > 0).all((1, 2))
    s_hat = np.full(s.shape, np.nan)
    if ok.any():
        s_hat[ok] = rig.project(p[ok])
    return _RigPoints(s=s, p=p, z=z, s_hat=s_hat, ok=ok)


def _empty_rig_outputs(n: int, k: int, mk: int, m: int, d_st: int, d_sm: int) -> dict[str, np.ndarray]:
    """Step 2: every per-step output for ``mk`` feature rows, a law's ``m`` task rows and the
    kernel dimensions ``d_st``, ``d_sm`` at ``s*``; NaN (ranks -1) until step 3 fills the
    analysable rows, ``v`` zero (the loop holds the rig still on steps it cannot use)."""
    nan = np.nan
    return {
        "L_st": np.full((n, mk, 6), nan), "L_sm": np.full((n, mk, 6), nan), "L_3D": np.full((n, 3, 6), nan),
        "sv_L_st": np.full((n, min(mk, 6)), nan), "sv_L_sm": np.full((n, min(mk, 6)), nan),
        "rank_L_st": np.full(n, -1, dtype=np.int64), "rank_L_sm": np.full(n, -1, dtype=np.int64),
        "ker_L_st": np.full((n, 6, d_st), nan), "ker_L_sm": np.full((n, 6, d_sm), nan),
        "angles_st_eq6_rad": np.full((n, min(d_st, 3) if k == 1 else 0), nan),
        "angles_sm_st_rad": np.full((n, min(d_st, d_sm)), nan), "eq8_residual_rel": np.full(n, nan),
        **empty_law_outputs(n, mk, m),
    }


def _rig_model(out: dict[str, np.ndarray], rig: Rig, pts: _RigPoints, rows: np.ndarray, d_st: int, d_sm: int,
               rtol: float) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """Step 3a, the analysable ``rows``: the proper and naive stacks at ``s_hat``, their SVDs,
    ranks and kernels, the principal angles, the eq. 8 residual, written into ``out``. Returns
    ``(name, Vt, ranks)`` of both stacks for the twist splits."""
    k = pts.p.shape[1]
    ps, ss, zs = pts.p[rows], pts.s_hat[rows], pts.z[rows]
    proper, naive, _ = stacked_interactions(rig, ss, zs)
    _, sv_st, Vt_st = np.linalg.svd(proper)
    _, sv_sm, Vt_sm = np.linalg.svd(naive)
    r_st, r_sm = _rank(sv_st, rtol), _rank(sv_sm, rtol)
    out["L_st"][rows], out["L_sm"][rows] = proper, naive
    out["L_3D"][rows] = interaction_3d(ps[:, 0])
    out["sv_L_st"][rows], out["sv_L_sm"][rows] = sv_st, sv_sm
    out["rank_L_st"][rows], out["rank_L_sm"][rows] = r_st, r_sm
    K_st, K_sm = np.swapaxes(Vt_st[:, 6 - d_st:], 1, 2), np.swapaxes(Vt_sm[:, 6 - d_sm:], 1, 2)
    out["ker_L_st"][rows], out["ker_L_sm"][rows] = K_st, K_sm
    if k == 1 and d_st:
        out["angles_st_eq6_rad"][rows] = principal_angles(K_st, kernel_basis_eq6(ps[:, 0]))
    if d_st and d_sm:
        out["angles_sm_st_rad"][rows] = principal_angles(K_sm, K_st)
    L3 = rig_point_jacobian(rig, ss, zs)  # (c, k, 2N, 3)
    factored = np.einsum("ckij,ckjl->ckil", L3, interaction_3d(ps)).reshape(len(rows), -1, 6)
    out["eq8_residual_rel"][rows] = np.abs(proper - factored).max((1, 2)) / np.abs(proper).max((1, 2))
    return [("L_st", Vt_st, r_st), ("L_sm", Vt_sm, r_sm)]


def _rig_command(out: dict[str, np.ndarray], run: RunData, rig: Rig, pts: _RigPoints, rows: np.ndarray,
                 p_star: np.ndarray, v_sec: np.ndarray, rtol: float) -> np.ndarray:
    """Step 3b, the analysable ``rows``: the law at its evaluation point (at ``s*``, or at the
    measured ``s`` with the points' depths, or their mean), the command of eq. 10-11 with the
    run's gain and its split along ``ker W``, written into ``out``; returns the command."""
    law, k, per = run.law, run.n_points, rig.features_per_point
    interaction = str(run.config.get("interaction", "desired"))
    s_star = run.s_star.reshape(k, per)
    Ld, Wd, L3d = _law(law, rig, s_star, p_star)
    if interaction == "desired":
        L, W, L3c = (np.broadcast_to(x, (rows.size, *x.shape)) for x in (Ld, Wd, L3d))
    else:
        L, W, L3c = _law(law, rig, pts.s[rows], pts.p[rows])
        if interaction == "mean":
            L, W, L3c = 0.5 * (L + Ld), 0.5 * (W + Wd), 0.5 * (L3c + L3d)
    E = _error_map(law, L3c)
    Wp = np.linalg.pinv(W, rcond=rtol)
    P = np.eye(6) - Wp @ W
    de = (pts.s[rows] - s_star).reshape(rows.size, -1)
    e1 = np.einsum("cij,cj->ci", E, de)
    task = np.einsum("cij,cj->ci", Wp, e1)
    lam = gain_of(run)(np.abs(task).max(1))
    v = -lam[:, None] * task + run.gamma * np.einsum("cij,cj->ci", P, v_sec[rows])
    if run.imported:  # an imported recording's command is data, not eq. 10-11
        v = np.asarray(run.arrays["v_cmd"], dtype=float)[rows]
    svW = np.linalg.svd(W, compute_uv=False)
    v_ker = np.einsum("cij,cj->ci", P, v)
    out["L_law"][rows], out["W"][rows], out["W_rank"][rows] = L, W, _rank(svW, rtol)
    out["e1"][rows], out["v"][rows], out["v_ker_W"][rows], out["v_range_W"][rows] = e1, v, v_ker, v - v_ker
    return v


def recompute_rig(run: RunData, rtol: float = RTOL) -> Recomputed:
    """The recomputation of a run on any rig (module docstring), every step: the analysable rows
    and their points, the two stacks and their kernels, the law's command and its splits."""
    rig = run.nominal_rig
    n, k, law = run.n_steps, run.n_points, run.law
    if law not in LAWS:
        raise BadInput(f"{run.source}: law {law!r} is not one the analysis rebuilds on a rig ({', '.join(LAWS)})")
    p_star = desired_points(run, rig)
    pts = _rig_points(run, rig, p_star)
    nominal = stacking_at(rig, p_star, rtol)
    d_st, d_sm = 6 - nominal.proper_rank, 6 - nominal.naive_rank
    per = rig.features_per_point
    out = _empty_rig_outputs(n, k, per * k, (3 if law == "real_stereo" else per) * k, d_st, d_sm)
    v_sec = secondary_velocity(run)
    rows = np.flatnonzero(pts.ok)
    if rows.size:
        stacks = _rig_model(out, rig, pts, rows, d_st, d_sm, rtol)
        v = _rig_command(out, run, rig, pts, rows, p_star, v_sec, rtol)
        split_twists(out, rows, v, stacks, pts.p[rows, 0] if k == 1 else None)
    ok, p0, s = pts.ok, pts.p[:, 0], pts.s
    return Recomputed(rtol=float(rtol), law=law, law_source=LawSource(law, "rebuilt", REBUILT),
                      interaction=str(run.config.get("interaction", "desired")),
                      depth=str(run.config.get("depth", "estimated")), analysable=ok,
                      iteration=np.asarray(run.arrays["iteration"]), t=np.asarray(run.arrays["sim_time"], dtype=float),
                      phase=np.asarray(run.arrays["phase"]), p_e_hat=np.where(ok[:, None], p0, np.nan),
                      p_e=np.where(ok[:, None], p0, np.nan), s_hat=pts.s_hat[:, 0],
                      feature_residual_px=np.linalg.norm(s[:, 0] - pts.s_hat[:, 0], axis=1),
                      z_hat=np.where(ok, z_hat_of(rig, s, p0), np.nan), v_sec=v_sec, **out)


def rig_json(run: RunData, rec: Recomputed) -> dict:
    """The report's ``rig`` section: the cameras, the two stacks at ``s*`` (ranks, kernels) and
    over the run (rank statistics), each camera's rank (docs/report.md)."""
    rig = run.nominal_rig
    k, ok = run.n_points, rec.analysable
    nominal = stacking_at(rig, desired_points(run, rig), rec.rtol)

    def stats(r: np.ndarray, expected: int) -> dict:
        r = r[ok]
        return {"min": int(r.min()) if r.size else None, "max": int(r.max()) if r.size else None,
                "expected": expected, "steps_not_expected": int(np.sum(r != expected))}

    def stack(name: str, rank: int, sv: np.ndarray, K: np.ndarray, per_step: np.ndarray) -> dict:
        return {"rank": rank, "kernel_dim": 6 - rank, "singular_values": [_f(x) for x in sv],
                "kernel": [[float(x) for x in col] for col in K.T], "per_step": stats(per_step, rank),
                "what": name}

    per_camera = []
    mk = 2 * k
    for i, (name, cam) in enumerate(zip(rig.names, rig.cameras, strict=True)):
        rows = np.concatenate([np.arange(j * 2 * rig.n_cameras + 2 * i, j * 2 * rig.n_cameras + 2 * i + 2)
                               for j in range(k)])
        B = rec.L_st[ok][:, rows]  # camera i's block of the proper stack, (c, 2k, 6)
        r = _rank(np.linalg.svd(B, compute_uv=False), rec.rtol) if B.size else np.zeros(0, dtype=int)
        per_camera.append({"name": name, "frame": rig.frame_ids[i], "fu": cam.fu, "fv": cam.fv,
                           "position_m": [float(x) for x in cam.e_T_c[:3, 3]],
                           "rank_at_s_star": nominal.per_camera_rank[i],
                           "rank": {"min": int(r.min()) if r.size else None, "max": int(r.max()) if r.size else None,
                                    "expected": min(mk, 6)}})
    proper_what = ("the rigid motions that fix every point" if rig.n_cameras >= 2
                   else "what one camera cannot see: the motions that keep every image point still")
    naive_what = ("as if every camera sat at F_e: the intersection of the cameras' kernels about their own centres"
                  if rig.n_cameras >= 2 else "one camera: its own block, without the screw transform")
    sec = rec.phase_mask(2)
    kernel_dim_W = 6 - rec.W_rank[ok]
    return {
        "cameras": rig.n_cameras, "points": k, "names": list(rig.names),
        "per_camera": per_camera,
        "proper": stack(proper_what, nominal.proper_rank, nominal.proper_singular_values, nominal.proper_kernel,
                        rec.rank_L_st),
        "naive": stack(naive_what, nominal.naive_rank, nominal.naive_singular_values, nominal.naive_kernel,
                       rec.rank_L_sm),
        "proper_vs_naive_kernel_angles_deg": ([float(x) for x in np.degrees(principal_angles(
            nominal.naive_kernel, nominal.proper_kernel))] if nominal.naive_kernel.shape[1]
            and nominal.proper_kernel.shape[1] else []),
        "secondary_task": {"kernel_dim_W": int(kernel_dim_W.max()) if kernel_dim_W.size else None,
                           "v_ker_W_max_norm": _f(np.linalg.norm(rec.v_ker_W[sec], axis=1).max()) if sec.any()
                           else None},
        "eq8_max_residual_rel": _f(np.nanmax(rec.eq8_residual_rel[ok])) if ok.any() else None,
        "feature_residual_px_max": _f(np.nanmax(rec.feature_residual_px[ok])) if ok.any() else None,
        "note": f"rank.L_st and rank.L_sm are the proper and the naive stack of the {rig.n_cameras} camera(s), "
                f"{2 * rig.n_cameras * k} x 6",
    }


def recompute_any(run: RunData, rtol: float = RTOL, *, threads: int | None = None) -> Recomputed:
    """The recomputation a run needs: :func:`recompute_rig` for the runs :func:`needs_rig_path`
    names, else the stereo fast path (one point; point 0's model for k points, as
    :func:`vslog_analysis.summary.analyze` completes with the k-point law)."""
    from .batched import recompute

    if needs_rig_path(run):
        return recompute_rig(run, rtol)
    return recompute(run, rtol, threads=threads)
