"""The numbers of the report: per-phase statistics, fits, depth, joint limits, the report JSON.

Everything here is computed from :class:`vslog_analysis.batched.Recomputed` (the recomputed
model and command), never from the controller's logged ``L``/``W``/``v_cmd``; those only enter
the agreement check.

Runs with the same steps (:func:`_group_key`) are analysed together, in two parts: the
statistics (:func:`_group_numbers`: per phase, the ranks, the model's checks, the depth; each one
reduction over the runs' stacked arrays), then each run's document (its notes, its phase
sections and its report dict, what is not available and why).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vslog import defaults
from vslog.json_numbers import finite_list as _fl  # JSON numbers of an array
from vslog.json_numbers import finite_or_none as _f  # a JSON number: NaN and infinities as null
from vslog.keys import get
from vslog.model import Rig
from vslog.step import Phase

from .agreement import Agreement, check_agreement_many
from .batched import KER_DIM_SM, KER_DIM_ST, Recomputed, recompute
from .fits import ExpFit, fit_exponential_many
from .rundata import RunData

#: Version of the report JSON layout (bumped when a key changes meaning or is removed).
SCHEMA = "vslog.report/1"
#: Iterations at the end of a phase over which the persistent roll rate is averaged (docs/report.md).
LAST_N = defaults.LAST_N_STEPS
EXPECTED_RANK = {"L_st": 6 - KER_DIM_ST, "L_sm": 6 - KER_DIM_SM}


@dataclass
class PhaseStats:
    """Statistics of one phase over its analysable steps (see docs/report.md for each key)."""

    name: str
    steps: int  # steps of this phase in the log
    analysable_steps: int
    expected_steps: int | None  # from the config
    values: dict[str, Any] = field(default_factory=dict)
    error_fit: ExpFit | None = None
    velocity_fit: ExpFit | None = None


@dataclass
class RunAnalysis:
    """One analysed run: its input, the recomputed series, the agreement check and the numbers.

    ``json`` is the report JSON (:func:`report_json`); ``error_px`` (n, 4) is ``s - s*``;
    ``joint_margin_rad`` (n,) the distance to the nearest joint limit (NaN when unknown).
    """

    run: RunData
    rec: Recomputed
    agreement: Agreement
    phases: dict[str, PhaseStats]
    error_px: np.ndarray
    joint_margin_rad: np.ndarray
    notes: list[str]
    json: dict
    points_series: dict[str, np.ndarray] | None = None  # k > 1: the stacked model per step (vslog_analysis.points)

    @property
    def law(self) -> str:
        return self.run.law


def _ranges(iterations: np.ndarray, limit: int = 8) -> str:
    """``3-7, 12, 40-41`` for a sorted integer array (at most ``limit`` ranges, then "...")."""
    if iterations.size == 0:
        return ""
    breaks = np.flatnonzero(np.diff(iterations) != 1)
    starts = np.r_[iterations[0], iterations[breaks + 1]]
    ends = np.r_[iterations[breaks], iterations[-1]]
    parts = [f"{a}" if a == b else f"{a}-{b}" for a, b in zip(starts[:limit], ends[:limit], strict=True)]
    return ", ".join(parts) + (", ..." if starts.size > limit else "")


def positioning_fit_samples(run: RunData, rec: Recomputed) -> list[tuple[np.ndarray, np.ndarray]]:
    """The two exponential fits of the positioning phase: ``(t, s - s*)`` and ``(t, v)`` over its
    analysable steps (docs/report.md: time_constant_s, velocity_time_constant_s)."""
    sel = rec.phase_mask(Phase.POSITIONING)
    t = rec.t[sel]
    return [(t, (np.asarray(run.arrays["s"], dtype=float) - run.s_star)[sel]), (t, rec.v[sel])]


def _joint_margin(run: RunData) -> tuple[np.ndarray, dict]:
    n = run.n_steps
    q = np.asarray(run.arrays.get("q", np.zeros((n, 0))), dtype=float)
    if q.ndim != 2 or q.shape[1] == 0:
        return np.full(n, np.nan), {"available": False, "reason": "no joint positions in the log (kinematic backend)"}
    lim = run.q_limits
    if lim is None or lim.shape[0] != q.shape[1]:
        why = "no joint limits in the run metadata (backend.q_limits)" if lim is None else \
            f"{lim.shape[0]} joint limits for {q.shape[1]} joints"
        return np.full(n, np.nan), {"available": False, "reason": why}
    margins = np.minimum(q - lim[:, 0], lim[:, 1] - q)  # (n, joints), radians; < 0: beyond a limit
    per_step = margins.min(1)
    if not np.isfinite(per_step).any():
        return per_step, {"available": False, "reason": "joint positions are not finite"}
    k = int(np.nanargmin(per_step))
    j = int(np.nanargmin(margins[k]))
    frac = margins / (lim[:, 1] - lim[:, 0])
    return per_step, {"available": True, "min_margin_rad": _f(per_step[k]), "min_margin_fraction": _f(np.nanmin(frac)),
                      "joint": j, "iteration": int(run.arrays["iteration"][k]),
                      "final_margin_rad": _f(per_step[-1])}


def analyze(run_or_path: RunData | str | Path, *, rtol: float | None = None) -> RunAnalysis:
    """Load (if a path), recompute, check agreement and compute every number of the report."""
    run = run_or_path if isinstance(run_or_path, RunData) else RunData.from_log(run_or_path)
    points_series = None
    from .rigs import needs_rig_path, recompute_rig

    if needs_rig_path(run):  # N cameras, ibvs, an adaptive gain: every point and camera at once
        rec = recompute_rig(run) if rtol is None else recompute_rig(run, rtol)
    elif run.n_points > 1:  # point 0's one-point model, the law and the twist for all k points
        from .points import recompute_points

        rec0 = recompute(run.point_view(0)) if rtol is None else recompute(run.point_view(0), rtol)
        rec, points_series = recompute_points(run, rec0)
    else:
        rec = recompute(run) if rtol is None else recompute(run, rtol)
    return analyze_recomputed(run, rec, points_series)


def _stack(arrays) -> np.ndarray:
    """(runs, steps, ...) of per-run arrays, C-contiguous: a reduction over a run's row of it is
    the reduction over that run's array alone (the same elements, in the same order)."""
    return np.stack([np.asarray(a, dtype=float) for a in arrays])


def _take(X: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """The steps ``rows`` (a mask) of every run of ``X`` (R, n, ...), C-contiguous (``X[:, rows]``
    is not): a sum over a run's row is then numpy's pairwise sum of that run's steps alone."""
    return np.compress(rows, X, axis=1)


#: The keys of a phase without analysable steps: null (docs/report.md).
_NULL_PHASE_KEYS = ("final_error_px", "final_error_norm_px", "error_px_rms", "roll_rate_rad_s_last_100",
                    "roll_rate_rad_s_mean_abs", "roll_rate_rad_s_rms", "roll_rate_rad_s_max_abs", "roll_angle_rad",
                    "final_twist", "measured_roll_rate_rad_s_last_100", "measured_roll_rate_rad_s_rms")
#: The statistics of :func:`_phase_numbers` that the report gives as they are.
_PHASE_NUMBERS = ("error_px_rms", "roll_rate_rad_s_last_100", "roll_rate_rad_s_mean_abs", "roll_rate_rad_s_rms",
                  "roll_rate_rad_s_max_abs", "roll_angle_rad")


def _phase_numbers(runs: list[RunData], recs: list[Recomputed], E: np.ndarray, V: np.ndarray, DT: np.ndarray,
                   sel: np.ndarray) -> dict[str, list]:
    """The statistics of a phase, statistic -> one value per run, over its analysable steps
    ``sel`` (a mask; at least one): the error, the roll rate and angle, the twist's fraction in
    ``ker L_st``; the measured roll rate and the object's distance where the log has them."""
    R = len(runs)
    wz = _take(V[..., 5], sel)
    abs_wz = np.abs(wz)
    V_ker = _stack([r.v_ker_L_st for r in recs])
    arrays = {
        "error_px_rms": np.sqrt((_take(E, sel) ** 2).reshape(R, -1).mean(axis=1)),
        "roll_rate_rad_s_last_100": np.ascontiguousarray(abs_wz[:, -LAST_N:]).mean(axis=1),
        "roll_rate_rad_s_mean_abs": abs_wz.mean(axis=1),
        "roll_rate_rad_s_rms": np.sqrt((wz**2).mean(axis=1)),
        "roll_rate_rad_s_max_abs": abs_wz.max(axis=1),
        # the integral of the commanded roll rate: the roll the rig accumulates (lost steps hold still)
        "roll_angle_rad": wz.sum(axis=1) * DT,
        "twist_kernel_fraction_L_st": (_take(np.linalg.norm(V_ker, axis=2), sel).sum(1)
                                       / np.maximum(_take(np.linalg.norm(V, axis=2), sel).sum(1), 1e-300)),
    }
    num = {k: v.tolist() for k, v in arrays.items()}
    # the roll the rig really had (the backend's measured twist over each step): gates the arm's
    # tracking as well as the law; null where a log has no measured twist
    v_meas = runs[0].arrays.get("v_meas")
    if v_meas is not None and len(v_meas):
        wm = _take(_stack([r.arrays["v_meas"] for r in runs])[..., 5], sel)
        with np.errstate(invalid="ignore"):
            num.update(measured_ok=np.isfinite(wm).all(1).tolist(),
                       measured_last=np.abs(np.ascontiguousarray(wm[:, -LAST_N:])).mean(axis=1).tolist(),
                       measured_rms=np.sqrt((wm**2).mean(axis=1)).tolist())
    if "p_e_true" in runs[0].arrays:
        dist = _take(np.linalg.norm(_stack([r.arrays["p_e_true"] for r in runs])[..., :3], axis=2), sel)
        num.update(dist_min=dist.min(1).tolist(), dist_max=dist.max(1).tolist(), dist_mean=dist.mean(1).tolist())
    return num


def _positioning_fits(runs: list[RunData], recs: list[Recomputed],
                      fits: list[list[ExpFit] | None]) -> list[list[ExpFit]]:
    """Each run's two positioning fits (:func:`positioning_fit_samples`): as given, else made
    together for the runs without."""
    made = iter(fit_exponential_many([s for f, run, rec in zip(fits, runs, recs, strict=True) if not f
                                      for s in positioning_fit_samples(run, rec)]))
    return [list(f) if f else [next(made), next(made)] for f in fits]


def _phase_values(steps: int, analysable: int, expected: int | None, num: dict[str, list], i: int,
                  final: tuple[np.ndarray, np.ndarray] | None) -> dict[str, Any]:
    """The report's section of one phase of run ``i`` (the fits apart: :func:`_fit_values`).

    Args:
        steps: the phase's steps in the log.
        analysable: how many of them can be analysed.
        expected: the configured steps of the phase (None: not configured).
        num: the statistics of :func:`_phase_numbers`, one value per run.
        i: the run's row in ``num``.
        final: the run's ``s - s*`` and twist at the phase's last analysable step (None: no such step).
    """
    vals: dict[str, Any] = {"steps": steps, "analysable_steps": analysable,
                            "complete": expected is None or steps >= expected}
    if final is None:
        vals.update(dict.fromkeys(_NULL_PHASE_KEYS))
        return vals
    e_last, v_last = final
    vals["final_error_px"] = _fl(e_last)
    vals["final_error_norm_px"] = _f(np.linalg.norm(e_last))
    vals.update({k: _f(num[k][i]) for k in _PHASE_NUMBERS})
    vals["final_twist"] = _fl(v_last)
    vals["twist_kernel_fraction_L_st"] = _f(num["twist_kernel_fraction_L_st"][i])
    vals["measured_roll_rate_rad_s_last_100"] = vals["measured_roll_rate_rad_s_rms"] = None
    if "measured_ok" in num and num["measured_ok"][i]:
        vals["measured_roll_rate_rad_s_last_100"] = _f(num["measured_last"][i])
        vals["measured_roll_rate_rad_s_rms"] = _f(num["measured_rms"][i])
    if "dist_min" in num:
        vals["object_distance_m"] = {"min": _f(num["dist_min"][i]), "max": _f(num["dist_max"][i]),
                                     "mean": _f(num["dist_mean"][i])}
    return vals


def _fit_values(ef: ExpFit, vf: ExpFit, lam: float) -> dict[str, Any]:
    """The positioning phase's fits of the error (``ef``) and of the twist (``vf``), against the
    time constant ``1 / lambda`` of the gain ``lam``."""
    vals: dict[str, Any] = {
        "time_constant_s": _f(ef.tau_s),
        "time_constant_expected_s": _f(1.0 / lam),
        "time_constant_ratio": _f(ef.tau_s * lam),
        "error_fit_r2": _f(ef.r2),
        "error_fit_points": ef.n_points,
        "offset_px": _fl(ef.offset),
        "offset_norm_px": _f(np.linalg.norm(ef.offset)) if ef.ok else None,
        "velocity_time_constant_s": _f(vf.tau_s),
        "velocity_fit_r2": _f(vf.r2),
    }
    if not ef.ok:
        vals["time_constant_note"] = ef.reason
    return vals


def _phase_group(runs: list[RunData], recs: list[Recomputed], E: np.ndarray, V: np.ndarray, DT: np.ndarray,
                 phase: Phase, fits: list[list[ExpFit] | None]) -> list[PhaseStats]:
    """The statistics of one phase of runs with the same steps (:func:`_group_key`): ``E`` (R, n,
    4k) their ``s - s*``, ``V`` (R, n, 6) their recomputed twists, ``DT`` (R,) their periods."""
    rec0 = recs[0]
    in_phase = rec0.phase == int(phase)
    sel = rec0.analysable & in_phase  # rec.phase_mask(phase): the same for every run of the group
    steps, analysable = int(in_phase.sum()), int(sel.sum())
    num = _phase_numbers(runs, recs, E, V, DT, sel) if analysable else {}
    last = int(np.flatnonzero(sel)[-1]) if analysable else None  # the phase's last analysable step
    pos_fits = _positioning_fits(runs, recs, fits) if phase is Phase.POSITIONING else []
    out: list[PhaseStats] = []
    for i, run in enumerate(runs):
        expected = run.config.get(f"{phase.label}_steps")
        st = PhaseStats(phase.label, steps, analysable, int(expected) if expected is not None else None)
        st.values = _phase_values(steps, analysable, st.expected_steps, num, i,
                                  None if last is None else (E[i, last], V[i, last]))
        if phase is Phase.POSITIONING:
            st.error_fit, st.velocity_fit = pos_fits[i]
            st.values.update(_fit_values(st.error_fit, st.velocity_fit, run.lam))
        out.append(st)
    return out


def _group_key(run: RunData, rec: Recomputed, rig: Rig | None) -> tuple:
    """Runs with equal keys have the same steps (count, iterations, which are lost, analysable,
    of which phase, with a known true point), the same columns and the same nominal rig ``rig``
    (None when the run has no true point, the only use of the rig here): their statistics are
    made together, one reduction per statistic over their stacked arrays. The rig is keyed by
    identity (equal rigs are one object: :func:`vslog_analysis.rundata.rig_from_dict`); the caller
    keeps every ``rig`` alive while the keys are in use, so no two rigs share an ``id``."""
    a = run.arrays
    p = a.get("p_e_true")
    shapes = tuple(None if a.get(k) is None else np.shape(a[k]) for k in ("s", "p_e_true", "v_meas"))
    known = b"" if p is None else np.isfinite(np.asarray(p, dtype=float)[:, :3]).all(1).tobytes()
    masks = (np.asarray(a["valid"], dtype=bool), rec.analysable, np.asarray(rec.phase), np.asarray(a["iteration"]))
    return (shapes, known, tuple((m.dtype.str, m.tobytes()) for m in masks), None if rig is None else id(rig))


def analyze_recomputed_many(runs: list[RunData], recs: list[Recomputed],
                            fits: list[list[ExpFit] | None] | None = None) -> list[RunAnalysis]:
    """:func:`analyze_recomputed` of each run (``fits``: each run's two positioning fits, or None
    where not made yet); the statistics of runs with the same steps (:func:`_group_key`) are
    made together: each is one reduction over a (runs, steps) array, each run's row of it the
    same arithmetic as the run alone."""
    groups: dict[tuple, list[int]] = {}
    # held for the whole grouping: a rig freed (dropped from the rig cache) could leave its id to another
    rigs = [run.nominal_rig if "p_e_true" in run.arrays else None for run in runs]
    for i, (run, rec) in enumerate(zip(runs, recs, strict=True)):
        groups.setdefault(_group_key(run, rec, rigs[i]), []).append(i)
    fits = fits or [None] * len(runs)
    out: dict[int, RunAnalysis] = {}
    for idx in groups.values():
        out.update(zip(idx, _analyze_group([runs[i] for i in idx], [recs[i] for i in idx], [fits[i] for i in idx]),
                       strict=True))
    return [out[i] for i in range(len(runs))]


def _depth_numbers(dz: np.ndarray, dp: np.ndarray) -> list[dict]:
    """The depth errors of runs from their rows ``dz`` (R, k) (estimated minus true depth) and
    ``dp`` (R, k') (point errors), every value finite."""
    R = len(dz)
    nz, npn = dz.shape[1], dp.shape[1]
    rmse = np.sqrt((dz**2).mean(1)).tolist() if nz else [None] * R
    max_abs = np.abs(dz).max(1).tolist() if nz else [None] * R
    mean = dz.mean(1).tolist() if nz else [None] * R
    prmse = np.sqrt((dp**2).mean(1)).tolist() if npn else [None] * R
    return [{"rmse_m": _f(rmse[i]) if nz else None, "max_abs_error_m": _f(max_abs[i]) if nz else None,
             "mean_error_m": _f(mean[i]) if nz else None, "point_rmse_m": _f(prmse[i]) if npn else None}
            for i in range(R)]


@dataclass
class _GroupNumbers:
    """The statistics of a group of runs with one :func:`_group_key`, one row (or list entry) per
    run; the excluded steps are the group's (every run has the same)."""

    E: np.ndarray  # (R, n, 4k) s - s*
    analysable: int  # the analysable steps of each run
    phases: dict[str, list[PhaseStats]]  # phase label -> one PhaseStats per run
    ranks: dict[str, np.ndarray]  # rank_L_st, rank_L_sm, W_rank -> (R, analysable steps)
    rank_range: dict[str, tuple[list, list] | None]  # their (min, max) per run; None: no analysable step
    expected_rank: dict[str, int]  # the ranks of L_st and L_sm the rig and the points imply
    model: dict[str, Any] | None  # the model's checks per run (_model_numbers); None: no analysable step
    depth: list[dict]  # the report's depth section per run
    roll: list[float]  # the roll angle over the run, rad
    excluded: dict[str, Any]  # the report's excluded_steps
    lost: np.ndarray  # iterations with lost features
    degenerate: np.ndarray  # iterations whose features give no point in front of the rig
    general: bool  # the rig path (vslog_analysis.rigs): N cameras, ibvs, ...


def _model_numbers(recs: list[Recomputed], ok: np.ndarray) -> dict[str, Any]:
    """Per run, over the analysable steps ``ok`` (at least one): the largest angle between ``ker
    L_st`` and span(eq. 6) (deg), the angles between ``ker L_sm`` and ``ker L_st`` (min, max, final;
    deg), the largest eq. 8 residual, the RMS and largest ``|s - s_hat|``."""
    R = len(recs)
    ang_sm = np.degrees(_take(_stack([r.angles_sm_st_rad for r in recs]), ok))
    eq6 = _take(_stack([r.angles_st_eq6_rad for r in recs]), ok)
    # no eq. 6 angles (k points, or a kernel of another dimension on N cameras): null
    kernel_max = np.degrees(np.nanmax(eq6.reshape(R, -1), axis=1)) if eq6.shape[-1] else np.full(R, np.nan)
    fr = _take(_stack([r.feature_residual_px for r in recs]), ok)
    return {"kernel_max": kernel_max, "ang_min": ang_sm.min(1), "ang_max": ang_sm.max(1), "ang_final": ang_sm[:, -1],
            "eq8_max": np.nanmax(_take(_stack([r.eq8_residual_rel for r in recs]), ok), axis=1).tolist(),
            "fr_rms": np.sqrt((fr**2).mean(1)).tolist(), "fr_max": fr.max(1).tolist()}


def _depth_errors(runs: list[RunData], recs: list[Recomputed], ok: np.ndarray, general: bool) -> list[dict]:
    """The report's depth section per run: ``z_hat`` against the true depth and the estimated
    point against the true one, over the analysable steps ``ok`` where the truth is known."""
    R, run0, n = len(runs), runs[0], runs[0].n_steps
    z_true = np.full((R, n), np.nan)
    if "p_e_true" in run0.arrays:
        p_true = _stack([r.arrays["p_e_true"] for r in runs])[..., :3]
        known = np.isfinite(p_true[0]).all(1)  # an imported recording has none
        if known.any():
            # the depth z_hat estimates: along the left camera (eq. 14), else the point's z in F_e
            z_true[:, known] = _take(p_true, known)[..., 2] if general else \
                run0.nominal_rig.depths(_take(p_true, known))[0]
    dz = _take(_stack([r.z_hat for r in recs]) - z_true, ok)
    p_true = _stack([r.arrays.get("p_e_true", np.full((n, 3), np.nan)) for r in runs])[..., :3]
    dp = _take(np.linalg.norm(_stack([r.p_e_hat for r in recs]) - p_true, axis=2), ok)
    if np.isfinite(dz).all() and np.isfinite(dp).all():
        return _depth_numbers(dz, dp)
    # the finite rows of each run
    return [_depth_numbers(z[np.isfinite(z)][None], p[np.isfinite(p)][None])[0] for z, p in zip(dz, dp, strict=True)]


def _expected_rank(run0: RunData, rec0: Recomputed, general: bool) -> dict[str, int]:
    """The ranks of ``L_st`` and ``L_sm`` to expect: one point on the stereo rig's (section 2.3),
    else those of the two stacks at ``s*``."""
    if not general:
        return EXPECTED_RANK
    from vslog.model import stacking_at

    from .rigs import desired_points

    rig0 = run0.nominal_rig
    nominal = stacking_at(rig0, desired_points(run0, rig0), rec0.rtol)
    return {"L_st": nominal.proper_rank, "L_sm": nominal.naive_rank}


def _group_numbers(runs: list[RunData], recs: list[Recomputed], fits: list[list[ExpFit] | None]) -> _GroupNumbers:
    """Step 1 of :func:`_analyze_group`: every statistic of the runs, each one reduction over their
    stacked arrays."""
    from .rigs import needs_rig_path

    run0, rec0 = runs[0], recs[0]
    ok = rec0.analysable
    k_ok = int(ok.sum())
    iteration = np.asarray(run0.arrays["iteration"])
    valid = np.asarray(run0.arrays["valid"], dtype=bool)
    E = _stack([r.arrays["s"] for r in runs]) - np.stack([r.s_star for r in runs])[:, None]  # (R, n, 4k) s - s*
    V = _stack([r.v for r in recs])
    DT = np.array([r.dt for r in runs])
    phases = {p.label: _phase_group(runs, recs, E, V, DT, p, fits) for p in Phase}
    general = needs_rig_path(run0)  # the group shares its rig and law: N cameras, ibvs, ...
    ranks = {name: _take(_stack([getattr(r, name) for r in recs]), ok) for name in ("rank_L_st", "rank_L_sm", "W_rank")}
    lost, degenerate = iteration[~valid], iteration[valid & ~ok]
    return _GroupNumbers(
        E=E, analysable=k_ok, phases=phases, ranks=ranks,
        rank_range={name: (r.min(1).tolist(), r.max(1).tolist()) if k_ok else None for name, r in ranks.items()},
        expected_rank=_expected_rank(run0, rec0, general),
        model=_model_numbers(recs, ok) if k_ok else None,
        depth=_depth_errors(runs, recs, ok, general), roll=(_take(V[..., 5], ok).sum(1) * DT).tolist(),
        excluded={"count": int((~ok).sum()), "lost_features": int(lost.size), "degenerate": int(degenerate.size),
                  "iterations": _ranges(iteration[~ok])},
        lost=lost, degenerate=degenerate, general=general)


def _group_notes(g: _GroupNumbers) -> list[str]:
    """The notes every run of the group shares: the steps excluded, and why."""
    notes: list[str] = []
    if g.lost.size:
        notes.append(f"{g.lost.size} steps with lost features (iterations {_ranges(g.lost)}) are excluded "
                     "from the fits and statistics")
    if g.degenerate.size:
        notes.append(f"{g.degenerate.size} steps whose features give no point in front of the rig "
                     f"(iterations {_ranges(g.degenerate)}) are excluded")
    return notes


def _run_notes(run: RunData, rec: Recomputed, agreement: Agreement, phases: dict[str, PhaseStats],
               group_notes: list[str]) -> list[str]:
    """The notes of one run's report before its sections are complete: how complete the log is,
    the group's, each phase's, the agreement check's, an import's and a law's source."""
    notes: list[str] = []
    if run.truncated:
        notes.append(f"the log is TRUNCATED (no summary/end record): {run.n_steps} steps are reported, "
                     "the run went further")
    if run.stopped_reason:
        notes.append(f"the run stopped early: {run.stopped_reason}")
    notes += group_notes
    for p in phases.values():
        if not p.values["complete"]:
            notes.append(f"phase {p.name}: {p.steps} of {p.expected_steps} configured iterations in the log")
    if agreement.failed:
        notes.insert(0, "AGREEMENT CHECK FAILED: " + agreement.summary_line())
    elif not agreement.ok:
        notes.insert(0, agreement.summary_line())
    elif agreement.not_logged:
        unchecked = [k for k in agreement.not_logged if not (run.imported and k in ("v_cmd", "v_sec"))
                     and not (rec.law_source.mode == "logged" and k in ("L", "W", "e1"))]
        if unchecked:
            notes.append(f"not in the log, so not checked: {', '.join(unchecked)}")
    if run.imported:
        notes.append("imported recording: the command is the recorded twist (not recomputed); "
                     "no ground truth, so true depth and true pose are not available")
    if rec.law_source.mode != "rebuilt":
        notes.append(f"law {run.law}: {rec.law_source.detail}")
    return notes


def _joint_margins(run: RunData, rec: Recomputed, phases: dict[str, PhaseStats]) -> tuple[np.ndarray, dict]:
    """:func:`_joint_margin` of the run, and each phase's smallest margin into its section."""
    joint_margin, joint_json = _joint_margin(run)
    if joint_json["available"]:
        for phase in Phase:
            m = joint_margin[rec.phase == int(phase)]
            if np.isfinite(m).any():
                phases[phase.label].values["joint_margin_min_rad"] = _f(np.nanmin(m))
    return joint_margin, joint_json


def _rank_json(g: _GroupNumbers, i: int, name: str, expected: int | None) -> dict[str, Any]:
    """The rank statistics of run ``i``'s ``name`` (rank_L_st, rank_L_sm, W_rank), against ``expected``."""
    mm = g.rank_range[name]
    d: dict[str, Any] = {"min": int(mm[0][i]) if mm else None, "max": int(mm[1][i]) if mm else None}
    if expected is not None:
        d["expected"] = expected
        d["steps_not_expected"] = int(np.sum(g.ranks[name][i] != expected))
    return d


def _model_json(g: _GroupNumbers, i: int) -> dict[str, Any]:
    """The model's checks of run ``i`` (:func:`_model_numbers`): null without analysable steps."""
    m = g.model
    return {
        "kernel_vs_eq6_max_angle_deg": _f(m["kernel_max"][i]) if m else None,
        "kernel_sm_vs_st_angles_deg": {"min": _fl(m["ang_min"][i]) if m else None,
                                       "max": _fl(m["ang_max"][i]) if m else None,
                                       "final": _fl(m["ang_final"][i]) if m else None},
        "eq8_max_residual_rel": _f(m["eq8_max"][i]) if m else None,
        "feature_residual_px": {"rms": _f(m["fr_rms"][i]) if m else None, "max": _f(m["fr_max"][i]) if m else None},
    }


def _report(run: RunData, rec: Recomputed, g: _GroupNumbers, i: int, phases: dict[str, PhaseStats],
            agreement: Agreement, joint_json: dict, notes: list[str]) -> dict[str, Any]:
    """The report JSON of run ``i`` of the group, every key of docs/report.md but the sections
    :func:`_complete_report` adds."""
    cfg = run.config
    return {
        "schema": SCHEMA,
        "source": run.source,
        "law": run.law,
        "steps": run.n_steps,
        "analysable_steps": g.analysable,
        "calibration": run.calibration,
        "backend": run.backend,
        "truncated": bool(run.truncated),
        "stopped_reason": run.stopped_reason,
        "completeness": run.completeness,
        "excluded_steps": dict(g.excluded),
        "config": {k: cfg.get(k) for k in ("lambda", "gamma", "interaction", "depth", "dt", "positioning_steps",
                                           "secondary_steps")},
        "rank": {"rtol": rec.rtol, "rule": "sigma_i > rtol * sigma_max",
                 "L_st": _rank_json(g, i, "rank_L_st", g.expected_rank["L_st"]),
                 "L_sm": _rank_json(g, i, "rank_L_sm", g.expected_rank["L_sm"]),
                 "W": _rank_json(g, i, "W_rank", None)},
        **_model_json(g, i),
        "phases": {name: p.values for name, p in phases.items()},
        "roll_angle_rad": _f(g.roll[i]),
        "depth": g.depth[i],
        "joint_limits": joint_json,
        "agreement": agreement.to_json(),
        "notes": notes,
    }


def _complete_report(report: dict[str, Any], run: RunData, rec: Recomputed, notes: list[str], general: bool) -> None:
    """The sections a run has or not (ViSP's task options, the law's source, the stop rule, the
    experiment, the rig, an import, a replay), then what is not available and why."""
    cfg = run.config
    for key in ("projector", "projector_switch", "pinv_threshold", "joint_limit_avoidance"):
        if key in cfg:  # ViSP's task options, when a run sets them
            report["config"][key] = cfg[key]
    if rec.law_source.mode != "rebuilt":  # a built-in law's report stays as it was
        report["law_source"] = rec.law_source.to_json()
    report["convergence"] = convergence_json(run)
    if report["convergence"]["iterations"] is not None:
        report["phases"]["positioning"]["complete"] = True  # positioning ended where its stop rule held
        notes[:] = [x for x in notes if not x.startswith("phase positioning:")]
    if isinstance(run.metadata.get("experiment"), dict):
        report["experiment"] = run.metadata["experiment"].get("name")
    if general:
        from .rigs import rig_json

        report["rig"] = rig_json(run, rec)
    report["ground_truth"] = run.has_ground_truth
    if run.imported:
        report["imported"] = dict(run.metadata["imported"])
    if run.replay:
        report["replay"] = dict(run.metadata["replay"])
        _open_loop(report)
        notes.append(f"a replay (open loop) of {run.metadata['replay'].get('source')}: the commands are this "
                     "law's at the source run's features; the closed-loop quantities (trajectory, final error, "
                     "fits, depth error, joint margins) are not applicable")
    report["not_available"] = not_available(run, report)
    if "depth.rmse_m" in report["not_available"]:
        report["depth"]["reason"] = report["not_available"]["depth.rmse_m"]


def _analyze_group(runs: list[RunData], recs: list[Recomputed], fits: list[list[ExpFit] | None]) -> list[RunAnalysis]:
    """:func:`analyze_recomputed` of runs with one :func:`_group_key`: the statistics of them all,
    then each run's notes and report."""
    g = _group_numbers(runs, recs, fits)
    group_notes = _group_notes(g)
    agreements = check_agreement_many(runs, recs)
    out: list[RunAnalysis] = []
    for i, (run, rec) in enumerate(zip(runs, recs, strict=True)):
        phases = {name: p[i] for name, p in g.phases.items()}
        notes = _run_notes(run, rec, agreements[i], phases, group_notes)
        joint_margin, joint_json = _joint_margins(run, rec, phases)
        report = _report(run, rec, g, i, phases, agreements[i], joint_json, notes)
        _complete_report(report, run, rec, notes, g.general)
        out.append(RunAnalysis(run=run, rec=rec, agreement=agreements[i], phases=phases, error_px=g.E[i],
                               joint_margin_rad=joint_margin, notes=notes, json=report))
    return out


def analyze_recomputed(run: RunData, rec: Recomputed, points_series: dict[str, np.ndarray] | None = None,
                       fits: list[ExpFit] | None = None) -> RunAnalysis:
    """Everything :func:`analyze` computes after the recomputation ``rec`` of ``run`` (``fits``:
    the positioning phase's two fits of :func:`positioning_fit_samples`, when already made):
    :func:`analyze_recomputed_many` of this run alone."""
    a = analyze_recomputed_many([run], [rec], [fits])[0]
    if points_series is not None:
        from .points import points_json

        a.points_series = points_series
        a.json["points"] = points_json(run, rec, points_series, a.error_px)
        a.notes.append(f"{run.n_points} points: the command, the twist splits and the statistics are the k-point "
                       "law's; rank, kernel_vs_eq6, kernel_sm_vs_st, eq8 and depth are point 0's one-point model; "
                       "the stacked model is under 'points'")
    return a


#: What a replay cannot say (its features are the source run's: the loop was not closed with this
#: law): per phase, and of the run.
OPEN_LOOP_PHASE_KEYS = ("final_error_px", "final_error_norm_px", "error_px_rms", "object_distance_m",
                        "measured_roll_rate_rad_s_last_100", "measured_roll_rate_rad_s_rms", "joint_margin_min_rad",
                        "roll_angle_rad", "time_constant_s", "time_constant_ratio", "error_fit_r2", "offset_px",
                        "offset_norm_px", "velocity_time_constant_s", "velocity_fit_r2")
OPEN_LOOP_KEYS = ("roll_angle_rad", "depth.rmse_m", "depth.max_abs_error_m", "depth.mean_error_m",
                  "depth.point_rmse_m")
OPEN_LOOP_REASON = ("a replay (open loop): the features are the source run's, not the result of this law's "
                    "commands")


def _open_loop(report: dict) -> None:
    """A replay's closed-loop numbers set to null (:func:`not_available` says why)."""
    for vals in report["phases"].values():
        for k in OPEN_LOOP_PHASE_KEYS:
            if k in vals:
                vals[k] = None
        vals.pop("time_constant_note", None)
    for key in OPEN_LOOP_KEYS:
        node = report
        *parents, last = key.split(".")
        for part in parents:
            node = node[part]
        node[last] = None
    report["joint_limits"] = {"available": False, "reason": OPEN_LOOP_REASON}


def _no_ground_truth(run: RunData, phases: dict[str, dict]) -> dict[str, str]:
    """The depth errors and the object's distance, without the true point (a replay says why itself)."""
    if run.has_ground_truth or run.replay:
        return {}
    why = ("no ground truth: an imported recording has no true depth or true pose" if run.imported
           else "no ground truth (p_e_true) in the log")
    out = {f"depth.{k}": why for k in ("rmse_m", "max_abs_error_m", "mean_error_m", "point_rmse_m")}
    out.update({f"phases.{name}.object_distance_m": why for name, vals in phases.items()
                if "object_distance_m" in vals})
    return out


def _unknown_gain(run: RunData, phases: dict[str, dict]) -> dict[str, str]:
    """The time constant's expectation, without the gain (an import that does not give it)."""
    if np.isfinite(run.lam):
        return {}
    return {f"phases.positioning.{k}": "the gain lambda is not known (import with [experiment] lambda)"
            for k in ("time_constant_expected_s", "time_constant_ratio")}


def _no_measured_twist(run: RunData, phases: dict[str, dict]) -> dict[str, str]:
    """The measured roll rates, without the backend's measured twist."""
    v_meas = run.arrays.get("v_meas")
    if v_meas is not None and np.isfinite(np.asarray(v_meas, dtype=float)).any():
        return {}
    return {f"phases.{name}.{k}": "no measured twist in the log" for name in phases
            for k in ("measured_roll_rate_rad_s_last_100", "measured_roll_rate_rad_s_rms")}


def _open_loop_reasons(run: RunData, phases: dict[str, dict]) -> dict[str, str]:
    """A replay's closed-loop numbers (:func:`_open_loop`)."""
    if not run.replay:
        return {}
    out = {f"phases.{name}.{k}": OPEN_LOOP_REASON for name, vals in phases.items()
           for k in OPEN_LOOP_PHASE_KEYS if k in vals}
    out.update(dict.fromkeys(OPEN_LOOP_KEYS, OPEN_LOOP_REASON))
    return out


def not_available(run: RunData, report: dict) -> dict[str, str]:
    """Dotted report key -> why its value is null: what the log cannot give (ground truth, an
    unknown gain, no measured twist; a replay's closed-loop numbers). ``vslog check`` reports
    rules on these keys as "n/a"."""
    out: dict[str, str] = {}
    for reasons in (_no_ground_truth, _unknown_gain, _no_measured_twist, _open_loop_reasons):
        out.update(reasons(run, report["phases"]))  # a later reason replaces an earlier one's words
    return {k: v for k, v in out.items() if _lookup_none(report, k)}


def _lookup_none(report: dict, key: str) -> bool:
    """Whether the report holds ``key`` and it is null (a table: all its values null)."""
    node = get(report, key, _MISSING)
    return node is None or (isinstance(node, dict) and all(v is None for v in node.values()))


_MISSING = object()


def report_json(path_or_run: RunData | RunAnalysis | str | Path) -> dict:
    """The report JSON of one run (every key is described in docs/report.md)."""
    if isinstance(path_or_run, RunAnalysis):
        return path_or_run.json
    return analyze(path_or_run).json


def convergence_json(run: RunData) -> dict:
    """The report's ``convergence`` section, recomputed from the log: the run's stop rule (its
    config's ``stop_sumsq`` or ``stop_px``), the first positioning step where it holds
    (``iterations``: its index from 0, the commands applied before it; null if never), the error
    there, and ``final_object_in_camera``: the true pose of the object in the first camera at that
    step (translation in m, theta-u in deg; from ``/tf``), null without the frames."""
    cfg = run.config
    kind = "sumsq" if cfg.get("stop_sumsq") is not None else "px" if cfg.get("stop_px") is not None else None
    out: dict[str, Any] = {"rule": None, "threshold": None, "iterations": None, "error": None,
                           "final_object_in_camera": None}
    if kind is None:
        out["note"] = "no stop rule: positioning ran its configured iterations"
        return out
    threshold = float(cfg[f"stop_{kind}"])
    out["rule"], out["threshold"] = kind, threshold
    a = run.arrays
    e = np.asarray(a["s"], dtype=float) - run.s_star
    if kind == "sumsq":
        rig = run.nominal_rig
        scale = np.array([1.0 / f for cam in rig.cameras for f in (cam.fu, cam.fv)])
        en = e.reshape(len(e), -1, scale.size) * scale
        err = np.sum(en.reshape(len(e), -1) ** 2, axis=1)
    else:
        err = np.linalg.norm(e, axis=1)
    pos = (np.asarray(a["phase"]) == int(Phase.POSITIONING)) & np.asarray(a["valid"], dtype=bool)
    with np.errstate(invalid="ignore"):
        hit = np.flatnonzero(pos & (err < threshold))
    if not hit.size:
        smallest = _f(np.nanmin(err[pos])) if pos.any() else None
        out["note"] = f"the rule never held in positioning (smallest {kind} {smallest})"
        return out
    i = int(hit[0])
    out["iterations"], out["error"] = int(a["iteration"][i]), _f(err[i])
    cam = run.nominal_rig.frame_ids[0]
    try:
        frames = run.frames
        if cam in frames and "object" in frames:
            from vslog.model import invert, so3_log

            c_T_o = invert(frames[cam][i]) @ frames["object"][i]
            if np.isfinite(c_T_o).all():
                out["final_object_in_camera"] = [*(_f(x) for x in c_T_o[:3, 3]),
                                                 *(_f(x) for x in np.degrees(so3_log(c_T_o[:3, :3])))]
    except (KeyError, ValueError):
        pass
    return out
