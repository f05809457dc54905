"""The numbers of the report: per-phase statistics, fits, depth, joint limits, the report JSON.

Everything here is computed from :class:`vslog_analysis.batched.Recomputed` (the recomputed
model and command), never from the controller's logged ``L``/``W``/``v_cmd``; those only enter
the agreement check.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vslog import defaults
from vslog.json_numbers import finite_or_none as _f  # a JSON number: NaN and infinities as null
from vslog.step import Phase

from .agreement import Agreement, check_agreement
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


def _fl(a) -> list[float | None]:
    return [_f(x) for x in np.asarray(a, dtype=float).ravel()]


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


@dataclass(frozen=True)
class _Rows:
    """Per-step quantities both phases' statistics select from, computed once per run (a row's
    value does not depend on which rows are selected)."""

    err2: np.ndarray  # (n, 4) (s - s*)^2
    abs_wz: np.ndarray  # (n,) |recomputed roll rate|
    v_norm: np.ndarray  # (n,) |v|
    v_ker_norm: np.ndarray  # (n,) |v_ker_L_st|
    wz_meas: np.ndarray | None  # (n,) measured roll rate (None: no measured twist)
    dist: np.ndarray | None  # (n,) |p_e_true| (None: no ground truth column)

    @classmethod
    def of(cls, run: RunData, rec: Recomputed, error_px: np.ndarray) -> _Rows:
        v_meas = run.arrays.get("v_meas")
        p = run.arrays.get("p_e_true")
        return cls(err2=error_px**2, abs_wz=np.abs(rec.v[:, 5]), v_norm=np.linalg.norm(rec.v, axis=1),
                   v_ker_norm=np.linalg.norm(rec.v_ker_L_st, axis=1),
                   wz_meas=np.asarray(v_meas, dtype=float)[:, 5] if v_meas is not None and len(v_meas) else None,
                   dist=None if p is None else np.linalg.norm(np.asarray(p, dtype=float)[:, :3], axis=1))


def _phase_stats(run: RunData, rec: Recomputed, error_px: np.ndarray, phase: Phase,
                 fits: list[ExpFit] | None = None, rows: _Rows | None = None) -> PhaseStats:
    rows = rows or _Rows.of(run, rec, error_px)
    in_phase = rec.phase == int(phase)
    sel = rec.analysable & in_phase  # rec.phase_mask(phase)
    cfg = run.config
    expected = cfg.get(f"{phase.label}_steps")
    st = PhaseStats(phase.label, int(in_phase.sum()), int(sel.sum()), int(expected) if expected is not None else None)
    vals: dict[str, Any] = {"steps": st.steps, "analysable_steps": st.analysable_steps,
                            "complete": expected is None or st.steps >= int(expected)}
    if st.analysable_steps == 0:
        vals.update({"final_error_px": None, "final_error_norm_px": None, "error_px_rms": None,
                     "roll_rate_rad_s_last_100": None, "roll_rate_rad_s_mean_abs": None, "roll_rate_rad_s_rms": None,
                     "roll_rate_rad_s_max_abs": None, "roll_angle_rad": None, "final_twist": None,
                     "measured_roll_rate_rad_s_last_100": None, "measured_roll_rate_rad_s_rms": None})
    else:
        last = int(np.flatnonzero(sel)[-1])  # the phase's last analysable step
        wz = rec.v[sel, 5]
        abs_wz = rows.abs_wz[sel]
        err_last = error_px[last]
        vals.update({
            "final_error_px": _fl(err_last),
            "final_error_norm_px": _f(np.linalg.norm(err_last)),
            "error_px_rms": _f(np.sqrt(np.mean(rows.err2[sel]))),
            "roll_rate_rad_s_last_100": _f(np.mean(abs_wz[-LAST_N:])),
            "roll_rate_rad_s_mean_abs": _f(np.mean(abs_wz)),
            "roll_rate_rad_s_rms": _f(np.sqrt(np.mean(wz**2))),
            "roll_rate_rad_s_max_abs": _f(np.max(abs_wz)),
            # the integral of the commanded roll rate: the roll the rig accumulates (lost steps hold still)
            "roll_angle_rad": _f(np.sum(wz) * run.dt),
            "final_twist": _fl(rec.v[last]),
            "twist_kernel_fraction_L_st": _f(np.sum(rows.v_ker_norm[sel]) / max(np.sum(rows.v_norm[sel]), 1e-300)),
        })
        # the roll the rig really had (the backend's measured twist over each step): gates the arm's
        # tracking as well as the law; null where a log has no measured twist
        wz_meas = None if rows.wz_meas is None else rows.wz_meas[sel]
        vals["measured_roll_rate_rad_s_last_100"] = vals["measured_roll_rate_rad_s_rms"] = None
        if wz_meas is not None and np.isfinite(wz_meas).all():
            vals["measured_roll_rate_rad_s_last_100"] = _f(np.mean(np.abs(wz_meas[-LAST_N:])))
            vals["measured_roll_rate_rad_s_rms"] = _f(np.sqrt(np.mean(wz_meas**2)))
        if rows.dist is not None:
            dist = rows.dist[sel]
            vals["object_distance_m"] = {"min": _f(dist.min()), "max": _f(dist.max()), "mean": _f(dist.mean())}
    if phase is Phase.POSITIONING:
        st.error_fit, st.velocity_fit = fits or fit_exponential_many(positioning_fit_samples(run, rec))
        lam = run.lam
        ef, vf = st.error_fit, st.velocity_fit
        vals.update({
            "time_constant_s": _f(ef.tau_s),
            "time_constant_expected_s": _f(1.0 / lam),
            "time_constant_ratio": _f(ef.tau_s * lam),
            "error_fit_r2": _f(ef.r2),
            "error_fit_points": ef.n_points,
            "offset_px": _fl(ef.offset),
            "offset_norm_px": _f(np.linalg.norm(ef.offset)) if ef.ok else None,
            "velocity_time_constant_s": _f(vf.tau_s),
            "velocity_fit_r2": _f(vf.r2),
        })
        if not ef.ok:
            vals["time_constant_note"] = ef.reason
    st.values = vals
    return st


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
    if run.n_points > 1:  # point 0's one-point model, the law and the twist for all k points
        from .points import recompute_points

        rec0 = recompute(run.point_view(0)) if rtol is None else recompute(run.point_view(0), rtol)
        rec, points_series = recompute_points(run, rec0)
    else:
        rec = recompute(run) if rtol is None else recompute(run, rtol)
    return analyze_recomputed(run, rec, points_series)


def analyze_recomputed(run: RunData, rec: Recomputed, points_series: dict[str, np.ndarray] | None = None,
                       fits: list[ExpFit] | None = None) -> RunAnalysis:
    """Everything :func:`analyze` computes after the recomputation ``rec`` of ``run`` (``fits``:
    the positioning phase's two fits of :func:`positioning_fit_samples`, when already made)."""
    agreement = check_agreement(run, rec)
    error_px = np.asarray(run.arrays["s"], dtype=float) - run.s_star
    notes: list[str] = []
    ok = rec.analysable
    valid = np.asarray(run.arrays["valid"], dtype=bool)
    lost_it = np.asarray(run.arrays["iteration"])[~valid]
    degenerate_it = np.asarray(run.arrays["iteration"])[valid & ~ok]
    if run.truncated:
        notes.append(f"the log is TRUNCATED (no summary/end record): {run.n_steps} steps are reported, "
                     "the run went further")
    if run.stopped_reason:
        notes.append(f"the run stopped early: {run.stopped_reason}")
    if lost_it.size:
        notes.append(f"{lost_it.size} steps with lost features (iterations {_ranges(lost_it)}) are excluded "
                     "from the fits and statistics")
    if degenerate_it.size:
        notes.append(f"{degenerate_it.size} steps whose features give no point in front of the rig "
                     f"(iterations {_ranges(degenerate_it)}) are excluded")
    rows = _Rows.of(run, rec, error_px)
    phases = {p.label: _phase_stats(run, rec, error_px, p, fits, rows) for p in Phase}
    for p in phases.values():
        if not p.values["complete"]:
            notes.append(f"phase {p.name}: {p.steps} of {p.expected_steps} configured iterations in the log")
    if not agreement.ok:
        notes.insert(0, "AGREEMENT CHECK FAILED: " + agreement.summary_line())
    elif agreement.not_logged:
        unchecked = [k for k in agreement.not_logged if not (run.imported and k in ("v_cmd", "v_sec"))]
        if unchecked:
            notes.append(f"not in the log, so not checked: {', '.join(unchecked)}")
    if run.imported:
        notes.append("imported recording: the command is the recorded twist (not recomputed); "
                     "no ground truth, so true depth and true pose are not available")
    joint_margin, joint_json = _joint_margin(run)
    if joint_json["available"]:
        for phase in Phase:
            m = joint_margin[rec.phase == int(phase)]
            if np.isfinite(m).any():
                phases[phase.label].values["joint_margin_min_rad"] = _f(np.nanmin(m))

    def rank_stats(r: np.ndarray, expected: int | None) -> dict:
        r = r[ok]
        d: dict[str, Any] = {"min": int(r.min()) if r.size else None, "max": int(r.max()) if r.size else None}
        if expected is not None:
            d["expected"] = expected
            d["steps_not_expected"] = int(np.sum(r != expected))
        return d

    ang_sm = np.degrees(rec.angles_sm_st_rad[ok])
    z_true = np.full(run.n_steps, np.nan)
    if "p_e_true" in run.arrays:
        p_true = np.asarray(run.arrays["p_e_true"], dtype=float)[:, :3]
        known = np.isfinite(p_true).all(1)  # an imported recording has none
        if known.any():
            z_true[known] = run.nominal_rig.depths(p_true[known])[0]
    dz = (rec.z_hat - z_true)[ok]
    dz = dz[np.isfinite(dz)]
    p_true = np.asarray(run.arrays.get("p_e_true", np.full((run.n_steps, 3), np.nan)))[:, :3]
    dp = np.linalg.norm(rec.p_e_hat - p_true, axis=1)[ok]
    dp = dp[np.isfinite(dp)]
    cfg = run.config
    out: dict[str, Any] = {
        "schema": SCHEMA,
        "source": run.source,
        "law": run.law,
        "steps": run.n_steps,
        "analysable_steps": int(ok.sum()),
        "calibration": run.calibration,
        "backend": run.backend,
        "truncated": bool(run.truncated),
        "stopped_reason": run.stopped_reason,
        "completeness": run.completeness,
        "excluded_steps": {"count": int((~ok).sum()), "lost_features": int(lost_it.size),
                           "degenerate": int(degenerate_it.size),
                           "iterations": _ranges(np.asarray(run.arrays["iteration"])[~ok])},
        "config": {k: cfg.get(k) for k in ("lambda", "gamma", "interaction", "depth", "dt", "positioning_steps",
                                           "secondary_steps")},
        "rank": {"rtol": rec.rtol, "rule": "sigma_i > rtol * sigma_max",
                 "L_st": rank_stats(rec.rank_L_st, EXPECTED_RANK["L_st"]),
                 "L_sm": rank_stats(rec.rank_L_sm, EXPECTED_RANK["L_sm"]),
                 "W": rank_stats(rec.W_rank, None)},
        "kernel_vs_eq6_max_angle_deg": _f(np.degrees(np.nanmax(rec.angles_st_eq6_rad[ok]))) if ok.any() else None,
        "kernel_sm_vs_st_angles_deg": {"min": _fl(ang_sm.min(0)) if ang_sm.size else None,
                                       "max": _fl(ang_sm.max(0)) if ang_sm.size else None,
                                       "final": _fl(ang_sm[-1]) if ang_sm.size else None},
        "eq8_max_residual_rel": _f(np.nanmax(rec.eq8_residual_rel[ok])) if ok.any() else None,
        "feature_residual_px": {"rms": _f(np.sqrt(np.mean(rec.feature_residual_px[ok] ** 2))) if ok.any() else None,
                                "max": _f(np.max(rec.feature_residual_px[ok])) if ok.any() else None},
        "phases": {name: p.values for name, p in phases.items()},
        "roll_angle_rad": _f(np.sum(rec.v[ok, 5]) * run.dt),
        "depth": {"rmse_m": _f(np.sqrt(np.mean(dz**2))) if dz.size else None,
                  "max_abs_error_m": _f(np.max(np.abs(dz))) if dz.size else None,
                  "mean_error_m": _f(np.mean(dz)) if dz.size else None,
                  "point_rmse_m": _f(np.sqrt(np.mean(dp**2))) if dp.size else None},
        "joint_limits": joint_json,
        "agreement": agreement.to_json(),
        "notes": notes,
    }
    out["ground_truth"] = run.has_ground_truth
    if run.imported:
        out["imported"] = dict(run.metadata["imported"])
    out["not_available"] = not_available(run, out)
    if "depth.rmse_m" in out["not_available"]:
        out["depth"]["reason"] = out["not_available"]["depth.rmse_m"]
    if points_series is not None:
        from .points import points_json

        out["points"] = points_json(run, rec, points_series, error_px)
        notes.append(f"{run.n_points} points: the command, the twist splits and the statistics are the k-point law's; "
                     "rank, kernel_vs_eq6, kernel_sm_vs_st, eq8 and depth are point 0's one-point model; "
                     "the stacked model is under 'points'")
    return RunAnalysis(run=run, rec=rec, agreement=agreement, phases=phases, error_px=error_px,
                       joint_margin_rad=joint_margin, notes=notes, json=out, points_series=points_series)


def not_available(run: RunData, report: dict) -> dict[str, str]:
    """Dotted report key -> why its value is null: what the log cannot give (ground truth, an
    unknown gain, no measured twist). ``vslog check`` reports rules on these keys as "n/a"."""
    out: dict[str, str] = {}
    phases = report["phases"]
    if not run.has_ground_truth:
        why = ("no ground truth: an imported recording has no true depth or true pose" if run.imported
               else "no ground truth (p_e_true) in the log")
        for k in ("rmse_m", "max_abs_error_m", "mean_error_m", "point_rmse_m"):
            out[f"depth.{k}"] = why
        for name, vals in phases.items():
            if "object_distance_m" in vals:
                out[f"phases.{name}.object_distance_m"] = why
    if not np.isfinite(run.lam):
        for k in ("time_constant_expected_s", "time_constant_ratio"):
            out[f"phases.positioning.{k}"] = "the gain lambda is not known (import with [experiment] lambda)"
    v_meas = run.arrays.get("v_meas")
    if v_meas is None or not np.isfinite(np.asarray(v_meas, dtype=float)).any():
        for name in phases:
            for k in ("measured_roll_rate_rad_s_last_100", "measured_roll_rate_rad_s_rms"):
                out[f"phases.{name}.{k}"] = "no measured twist in the log"
    return {k: v for k, v in out.items() if _lookup_none(report, k)}


def _lookup_none(report: dict, key: str) -> bool:
    node: Any = report
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return False
        node = node[part]
    return node is None or (isinstance(node, dict) and all(v is None for v in node.values()))


def report_json(path_or_run: RunData | RunAnalysis | str | Path) -> dict:
    """The report JSON of one run (every key is described in docs/report.md)."""
    if isinstance(path_or_run, RunAnalysis):
        return path_or_run.json
    return analyze(path_or_run).json
