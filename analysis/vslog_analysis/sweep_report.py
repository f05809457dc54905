"""The sweep report: what ``vslog report DIR`` writes for a sweep directory (``vslog sweep``).

From ``DIR/results.parquet`` (one row per run, the report JSON flattened) and the sweep's
configuration (``DIR/sweep.json``; ``DIR/sweep.toml`` for a directory of an earlier vslog):

* for each grid axis, the main metrics against it for both laws (median and 10-90 % band over the
  other axes and the Monte Carlo draws);
* for two-axis grids, heat maps of stacked mono's roll rate;
* the Monte Carlo distributions of the metrics, per law;
* which swept parameter moves which metric most (the change of the metric over one standard
  deviation of the parameter, from a least-squares slope, and its correlation);
* the first-order prediction of stacked mono's steady roll rate, linear in the vertical disparity
  the miscalibration causes at the desired pose (docs/theory.md, "Stacked mono's steady roll"),
  against the sweep;
* for a ``[sobol]`` or ``[morris]`` sweep, the global sensitivity of every metric (and of the
  predicted roll) to every parameter (:mod:`vslog_analysis.global_sensitivity`), a ranked figure
  per metric.
"""

from __future__ import annotations

import base64
import html
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vslog.errors import BadInput
from vslog.model import StereoRig, stacked_mono_interaction, stereo_interaction, triangulate

from .plotting import png_bytes, pyplot

#: metric column -> label
METRICS: dict[str, str] = {
    "phases.positioning.roll_rate_rad_s_last_100": "roll rate, end of positioning (rad/s)",
    "phases.secondary.roll_rate_rad_s_rms": "roll rate rms, secondary task (rad/s)",
    "phases.positioning.final_error_norm_px": "final feature error (px)",
    "phases.secondary.error_px_rms": "secondary-task feature error rms (px)",
    "depth.rmse_m": "depth error rms (m)",
}
LAW_STYLE = {"stacked_mono": ("tab:red", "stacked mono"), "real_stereo": ("tab:blue", "real stereo")}
#: Colours of the other laws in a sweep (plug-ins), in the order of their names.
_OTHER_COLORS = ("tab:green", "tab:purple", "tab:orange", "tab:cyan", "tab:pink", "tab:olive", "tab:brown")
#: the sweep report's figures (wide rows of small panels)
SWEEP_DPI = 110
REPORT_FILES = ("sweep_report.md", "sweep_report.html", "sweep_summary.json")


def is_sweep_dir(path: str | Path) -> bool:
    p = Path(path)
    return p.is_dir() and (p / "sweep.toml").is_file() and ((p / "results.parquet").is_file() or (p / "parts").is_dir())


# -- the first-order prediction ------------------------------------------------------------------
def roll_per_disparity(rig: StereoRig, s_star, lam: float) -> float:
    """Stacked mono's steady roll rate per pixel of vertical disparity (rad/s per px), at ``s*``.

    On the nominal (parallel) rig ``v_l - v_r`` is zero for every point, so the loop
    ``e_dot = -lambda L_st L_sm+ e`` cannot change ``n^T e`` with ``n = (0, 1, 0, -1)/sqrt(2)``, the
    left null vector of ``L_st`` (eq. 2, rank 3): ``n^T e = delta / sqrt(2)`` for a vertical
    disparity ``delta``. The error settles at ``e_ss = (delta / sqrt(2)) k`` with ``k`` the null
    vector of ``M = L_st L_sm+`` scaled to ``n^T k = 1``, and the law keeps commanding
    ``v_ss = -lambda L_sm+ e_ss``; the roll rate is its last component. For ``v* = 0`` this is
    ``lambda Fu / (Fv (u_l* - u_r*))`` (docs/theory.md, "Stacked mono's steady roll").
    """
    if not rig.is_parallel():
        raise ValueError("the first-order roll prediction assumes a parallel nominal rig")
    s_star = np.asarray(s_star, dtype=float)
    p = triangulate(rig, s_star)
    z_l, z_r = rig.depths(p)
    L_st = stereo_interaction(rig, s_star, z_l, z_r)
    L_sm_pinv = np.linalg.pinv(stacked_mono_interaction(rig, s_star, z_l, z_r))
    k = np.linalg.svd(L_st @ L_sm_pinv)[2][-1]  # null vector of M (rank 3)
    n = np.array([0.0, 1.0, 0.0, -1.0]) / np.sqrt(2.0)
    k = k / (n @ k)
    return float(-lam * (L_sm_pinv @ k)[5] / np.sqrt(2.0))


def vertical_disparity_at_goal(true_rig: StereoRig, nominal: StereoRig, s_star, p_star=None) -> float:
    """``v_l - v_r`` (px) of the point ``p*`` (where the nominal model sees ``s*``; ``p_star``: it,
    already triangulated) through the true rig."""
    p = triangulate(nominal, np.asarray(s_star, dtype=float)) if p_star is None else p_star
    s = true_rig.project(p)
    return float(s[1] - s[3])


# -- reading --------------------------------------------------------------------------------------
@dataclass
class SweepResults:
    columns: dict[str, np.ndarray]
    grid_keys: list[str]
    random_keys: list[str]
    spec: object  # vslog.sweep.SweepSpec
    design_keys: list[str] = field(default_factory=list)  # a [sobol] / [morris] design's

    @property
    def n(self) -> int:
        return len(self.columns["run_id"])

    def col(self, name: str) -> np.ndarray:
        a = self.columns.get(name)
        if a is None:
            return np.full(self.n, np.nan)
        try:
            return np.asarray(a, dtype=float)
        except (TypeError, ValueError):
            return np.asarray(a, dtype=object)

    def law(self, law: str) -> np.ndarray:
        return (self.columns["law"] == law) & (self.columns["status"] != "failed")

    def styles(self) -> dict[str, tuple[str, str]]:
        """law -> (colour, label): the paper's two (:data:`LAW_STYLE`), then every other law in the
        results (plug-ins) by name."""
        others = sorted({str(x) for x in self.columns["law"]} - set(LAW_STYLE))
        return {**LAW_STYLE, **{law: (_OTHER_COLORS[i % len(_OTHER_COLORS)], law) for i, law in enumerate(others)}}


def _sweep_of(d: Path):
    """The sweep of directory ``d``: its expanded configuration (``sweep.json``: the runs as
    they ran, whatever has become of the calibration file since), else the copy of its file."""
    import json

    from vslog.sweep import parse_sweep
    from vslog.sweep.spec import spec_from_config

    source = (d / "sweep.toml").read_text(encoding="utf-8")
    try:
        config = json.loads((d / "sweep.json").read_text(encoding="utf-8"))["config"]
    except FileNotFoundError:  # a directory of an earlier vslog
        return parse_sweep(source, str(d / "sweep.toml"))
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise BadInput(f"{d / 'sweep.json'}: not a sweep's identity ({type(exc).__name__}: {exc})") from None
    return spec_from_config(config, source, str(d / "sweep.json"))


def load_results(sweep_dir: str | Path) -> SweepResults:
    """``DIR/results.parquet`` as numpy columns (None -> NaN), with the sweep's axes."""
    import pyarrow.parquet as pq

    d = Path(sweep_dir)
    if not (d / "results.parquet").is_file():
        raise BadInput(f"{d}: no results.parquet (the sweep has not finished, or this is not its directory)")
    try:
        table = pq.read_table(d / "results.parquet")
    except Exception as exc:  # noqa: BLE001 - pyarrow raises several types for a bad file
        raise BadInput(f"{d / 'results.parquet'}: not a readable Parquet file ({exc})") from None
    spec = _sweep_of(d)
    import pyarrow as pa

    cols: dict[str, np.ndarray] = {}
    for name in table.column_names:
        column = table.column(name)
        if pa.types.is_integer(column.type) or pa.types.is_floating(column.type) or pa.types.is_null(column.type):
            # numbers (None -> NaN) through pyarrow's own conversion: a Python list per column costs seconds
            cols[name] = np.asarray(column.to_numpy(zero_copy_only=False), dtype=float)
            continue
        values = column.to_pylist()
        if all(v is None or (isinstance(v, (int, float)) and not isinstance(v, bool)) for v in values):
            cols[name] = np.array([np.nan if v is None else v for v in values], dtype=float)
        else:
            cols[name] = np.array(values, dtype=object)
    return SweepResults(cols, [a.key for a in spec.grid], [p.key for p in spec.params], spec,
                        spec.design.keys if spec.design is not None else [])


# -- numbers --------------------------------------------------------------------------------------
def sensitivity(res: SweepResults) -> list[dict]:
    """For every (law, metric, swept key): how much of the metric the key alone explains. A
    quadratic least-squares fit of the metric against the key (a magnitude such as ``|W_z|``
    grows with an error of either sign: a straight line would miss it); ``effect`` is the standard
    deviation of the fitted values (the metric's typical change due to the key, in the metric's
    unit), ``r2`` the share of the metric's variance it explains, ``slope`` the linear trend per
    unit of the key. Rows sorted by effect."""
    rows = []
    for law in res.styles():
        sel = res.law(law)
        for metric in METRICS:
            y = res.col(metric)
            for key in res.grid_keys + res.random_keys + res.design_keys:
                x = res.col(key)
                if x.dtype == object:
                    continue
                ok = sel & np.isfinite(x) & np.isfinite(y)
                if ok.sum() < 4 or np.std(x[ok]) == 0:
                    continue
                xs, ys = x[ok], y[ok]
                u = (xs - xs.mean()) / xs.std()
                deg = 2 if np.unique(u).size > 2 else 1
                fit = np.polyval(np.polyfit(u, ys, deg), u)
                var = float(np.var(ys))
                rows.append({"law": law, "metric": metric, "key": key, "effect": float(np.std(fit)),
                             "r2": float(np.var(fit) / var) if var > 0 else 0.0,
                             "slope": float(np.polyfit(xs, ys, 1)[0]), "runs": int(ok.sum())})
    return sorted(rows, key=lambda d: -d["effect"])


#: the first-order prediction of stacked mono's roll as a metric of the global sensitivity
PREDICTED_ROLL = "predicted.roll_rate_rad_s"


def global_sensitivity(res: SweepResults, pred: dict[str, np.ndarray] | None,
                       order: dict[str, list[str]]) -> tuple[list[dict], list[dict]]:
    """The rows of a [sobol] / [morris] sweep (:func:`vslog_analysis.global_sensitivity.design_rows`)
    for every law and metric, and for stacked mono's predicted roll (:func:`predictions`) beside
    its measured one; and the (law, metric) pairs left without indices, with why. ``order``: each
    law's run ids in the design's order (:func:`predictions` makes it)."""
    from .global_sensitivity import design_rows, values_in_design_order

    design = res.spec.design  # type: ignore[attr-defined]
    ok = res.columns["status"] != "failed"
    run_ids = res.columns["run_id"]
    values: dict[tuple[str, str], np.ndarray] = {}
    for law in res.styles():
        if law not in order:
            continue
        for metric in METRICS:
            values[(law, metric)] = values_in_design_order(order[law], run_ids[ok], res.col(metric)[ok])
        if law == "stacked_mono" and pred is not None:
            values[(law, PREDICTED_ROLL)] = values_in_design_order(order[law], run_ids, pred["predicted_roll_rad_s"])
    return design_rows(design, values)


def predictions(res: SweepResults, order: dict[str, list[str]] | None = None) -> dict[str, np.ndarray] | None:
    """Per run: the vertical disparity its true rig causes at the goal, and the predicted roll.
    ``order``: filled with each law's run ids in the sweep's order, in the same pass over its runs
    (a design's analysis needs them)."""
    import json

    from vslog.sweep.spec import make_scenario

    o = res.spec.base_options  # type: ignore[attr-defined]
    want = o["interaction"] == "desired"
    if not want and order is None:
        return None
    delta: dict[str, float] = {}
    c: float | None = None
    goals: dict[tuple, np.ndarray] = {}  # p* per nominal rig and s*: the runs share it
    table, d = None, float("nan")
    for run in res.spec.runs():  # type: ignore[attr-defined]
        if order is not None:
            order.setdefault(run.law, []).append(run.run_id)
        if not want:
            continue
        s_star = run.options["s_star"]
        if run.scenario is not table:  # both laws of a point share its table, and its prediction
            table, d = run.scenario, float("nan")
            try:
                sc = make_scenario(run.scenario)
            except ValueError:
                continue
            goal = (tuple(s_star), json.dumps(run.scenario["nominal"], sort_keys=True))
            if goal not in goals:
                goals[goal] = triangulate(sc.nominal, np.asarray(s_star, dtype=float))
            if c is None:
                c = roll_per_disparity(sc.nominal, s_star, float(run.options["lambda"]))
            d = vertical_disparity_at_goal(sc.true, sc.nominal, s_star, goals[goal])
        if np.isfinite(d):
            delta[run.run_id] = d
    if c is None:
        return None
    per_row = np.array([delta.get(r, np.nan) for r in res.columns["run_id"]])
    return {"delta_px": per_row, "predicted_roll_rad_s": np.abs(c * per_row), "rad_s_per_px": np.array(c)}


# -- figures --------------------------------------------------------------------------------------
def _short(key: str) -> str:
    return key.removeprefix("scenario.").removeprefix("run.")


#: Monte Carlo draws are binned by the parameter's quantiles into this many bins (fewer when there
#: are too few runs for MIN_PER_BIN in each): a median of one draw per value would join random
#: draws into a zigzag.
MC_BINS = 12
MIN_PER_BIN = 5


def _quantile_bins(x: np.ndarray) -> np.ndarray:
    """Bin edges of equal counts over the finite ``x`` (at least MIN_PER_BIN runs a bin)."""
    n = int(min(MC_BINS, x.size // MIN_PER_BIN))
    return np.unique(np.quantile(x, np.linspace(0.0, 1.0, n + 1))) if n >= 1 else np.zeros(0)


def _band(x: np.ndarray, y: np.ndarray, continuous: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Where to draw the median and 10-90 % band of ``y`` against ``x``: at each grid value, or
    (``continuous``: random draws) at the median ``x`` of each quantile bin."""
    if not continuous:
        groups = [(v, y[x == v]) for v in np.unique(x)]
    else:
        edges = _quantile_bins(x)
        idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, max(edges.size - 2, 0))
        groups = [(float(np.median(x[idx == b])), y[idx == b]) for b in range(edges.size - 1) if (idx == b).any()]
    xs = np.array([g[0] for g in groups], dtype=float)
    stats = np.array([[np.median(g), np.percentile(g, 10), np.percentile(g, 90)] if g.size else [np.nan] * 3
                      for _, g in groups]).reshape(-1, 3)
    return xs, stats[:, 0], stats[:, 1], stats[:, 2]


def fig_axis(res: SweepResults, key: str) -> bytes:
    """The main metrics against one swept key, per law: over a grid axis the median and 10-90 %
    band at each value; over a Monte Carlo parameter every run as a dot, with the median and band
    over quantile bins of the parameter."""
    plt = pyplot()
    continuous = key in res.random_keys
    fig, axes = plt.subplots(1, len(METRICS), figsize=(3.3 * len(METRICS), 3.1), layout="constrained")
    x = res.col(key)
    for ax, (metric, label) in zip(axes, METRICS.items(), strict=True):
        y = res.col(metric)
        for law, (color, name) in res.styles().items():
            sel = res.law(law) & np.isfinite(x) & np.isfinite(y) if x.dtype != object else np.zeros(len(y), bool)
            if not sel.any():
                continue
            if continuous:
                ax.scatter(x[sel], y[sel], s=4, color=color, alpha=0.25, linewidths=0)
            xs, med, lo, hi = _band(x[sel], y[sel], continuous)
            ax.plot(xs, med, "o-", color=color, label=name, ms=3)
            ax.fill_between(xs, lo, hi, color=color, alpha=0.2)
        ax.set_xlabel(_short(key), fontsize=7)
        ax.set_title(label, fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    how = (f"each run, and the median and 10-90 % over {MC_BINS} bins of equal count" if continuous
           else "median, 10-90 %")
    fig.suptitle(f"metrics against {key} ({how})", fontsize=9)
    return png_bytes(fig, dpi=SWEEP_DPI, tight=True)


def fig_heatmap(res: SweepResults, kx: str, ky: str, metric: str, law: str) -> bytes:
    plt = pyplot()
    x, y, z = res.col(kx), res.col(ky), res.col(metric)
    sel = res.law(law)
    xs, ys = np.unique(x[sel]), np.unique(y[sel])
    Z = np.full((ys.size, xs.size), np.nan)
    for i, vy in enumerate(ys):
        for j, vx in enumerate(xs):
            zz = z[sel & (x == vx) & (y == vy) & np.isfinite(z)]
            Z[i, j] = np.mean(zz) if zz.size else np.nan
    fig, ax = plt.subplots(figsize=(5, 3.6))
    im = ax.imshow(Z, origin="lower", aspect="auto", cmap="viridis")
    ax.set_xticks(range(xs.size), [f"{v:g}" for v in xs], fontsize=7)
    ax.set_yticks(range(ys.size), [f"{v:g}" for v in ys], fontsize=7)
    ax.set_xlabel(_short(kx), fontsize=8)
    ax.set_ylabel(_short(ky), fontsize=8)
    fig.colorbar(im, ax=ax).set_label(METRICS[metric], fontsize=7)
    ax.set_title(f"{res.styles()[law][1]}: {METRICS[metric]}", fontsize=8)
    return png_bytes(fig, dpi=SWEEP_DPI, tight=True)


def _hist_bins(values: np.ndarray) -> tuple[np.ndarray, bool]:
    """Shared bin edges for the laws' values of one metric, and whether the axis is logarithmic:
    positive values spanning more than two decades (real stereo's roll rate is rounding noise
    where stacked mono's is 1e-2 rad/s) get log-spaced bins, else 40 linear ones over the data
    (never numpy's +-0.5 around a constant)."""
    lo, hi = float(values.min()), float(values.max())
    if lo > 0 and hi / lo > 100:
        return np.geomspace(lo, hi, 41), True
    if hi <= lo:
        pad = max(abs(lo) * 1e-3, 1e-12)
        lo, hi = lo - pad, hi + pad
    return np.linspace(lo, hi, 41), False


def fig_distributions(res: SweepResults) -> bytes:
    plt = pyplot()
    fig, axes = plt.subplots(1, len(METRICS), figsize=(3.3 * len(METRICS), 2.9), layout="constrained")
    for ax, (metric, label) in zip(axes, METRICS.items(), strict=True):
        y = res.col(metric)
        finite = y[np.isfinite(y)]
        if not finite.size:
            continue
        bins, log = _hist_bins(finite)
        for law, (color, name) in res.styles().items():
            yy = y[res.law(law) & np.isfinite(y)]
            if yy.size:
                ax.hist(yy, bins=bins, color=color, alpha=0.5, label=f"{name} (n={yy.size})")
        if log:
            ax.set_xscale("log")
        ax.set_title(label + (" (log)" if log else ""), fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0].legend(fontsize=7)
    fig.suptitle("Monte Carlo distributions", fontsize=9)
    return png_bytes(fig, dpi=SWEEP_DPI, tight=True)


def fig_prediction(res: SweepResults, pred: dict[str, np.ndarray]) -> bytes:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    d = pred["delta_px"]
    for law, (color, name) in res.styles().items():
        sel = res.law(law) & np.isfinite(d)
        ax.scatter(d[sel], res.col("phases.positioning.roll_rate_rad_s_last_100")[sel], s=8, color=color,
                   alpha=0.6, label=f"{name}: measured")
    grid = np.linspace(np.nanmin(d), np.nanmax(d), 100) if np.isfinite(d).any() else np.zeros(2)
    c = float(pred["rad_s_per_px"])
    ax.plot(grid, np.abs(c * grid), "k--", label=f"first order: |{c:.5f} delta|")
    ax.set_xlabel("vertical disparity at the goal, v_l - v_r (px)", fontsize=8)
    ax.set_ylabel("roll rate, end of positioning (rad/s)", fontsize=8)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    ax.set_title("stacked mono's steady roll against its first-order prediction", fontsize=9)
    return png_bytes(fig, dpi=SWEEP_DPI, tight=True)


# -- the documents --------------------------------------------------------------------------------
def _fmt(x) -> str:
    if isinstance(x, float):
        return "-" if not np.isfinite(x) else f"{x:.4g}"
    return str(x)


def build(res: SweepResults, figures: bool = True) -> tuple[list, dict]:
    """Blocks (("h", text) | ("p", text) | ("table", header, rows) | ("fig", name, title, png)) and a JSON summary.

    Args:
        res: the sweep's results.
        figures: draw the figures (False: the tables and text alone).
    """
    blocks: list = [("h", "vslog sweep report")]
    status = res.columns["status"]
    counts = {s: int(np.sum(status == s)) for s in ("ok", "stopped_early", "failed")}
    blocks.append(("p", f"{res.n} runs: {counts['ok']} ok, {counts['stopped_early']} stopped early, "
                        f"{counts['failed']} failed. Grid axes: {', '.join(res.grid_keys) or 'none'}; "
                        f"Monte Carlo parameters: {', '.join(res.random_keys) or 'none'}."))
    summary: dict = {"runs": res.n, **counts, "grid": res.grid_keys, "random": res.random_keys, "metrics": {}}
    _metric_blocks(res, blocks, summary)
    _sensitivity_blocks(res, blocks, summary)
    order: dict[str, list[str]] | None = {} if res.design_keys else None
    pred = predictions(res, order)
    if pred is not None:
        _prediction_blocks(res, pred, blocks, summary, figures)
    if order is not None:
        _design_blocks(res, pred, order, blocks, summary, figures)
    if figures and res.grid_keys:
        _axis_figures(res, blocks)
    return blocks, summary


def _metric_blocks(res: SweepResults, blocks: list, summary: dict) -> None:
    """Each metric's median, 10th and 90th percentiles and maximum per law over the whole sweep
    (summary key ``metrics``)."""
    rows = []
    styles = res.styles()
    for law in styles:
        sel = res.law(law)
        for metric in METRICS:
            y = res.col(metric)[sel]
            y = y[np.isfinite(y)]
            if y.size:
                stats = {"median": float(np.median(y)), "p10": float(np.percentile(y, 10)),
                         "p90": float(np.percentile(y, 90)), "max": float(y.max())}
                summary["metrics"].setdefault(law, {})[metric] = stats
                rows.append([styles[law][1], metric, *(_fmt(v) for v in stats.values())])
    blocks.append(("h2", "Metrics over the whole sweep"))
    blocks.append(("table", ["law", "metric", "median", "p10", "p90", "max"], rows))


def _sensitivity_blocks(res: SweepResults, blocks: list, summary: dict) -> None:
    """The one-parameter fits (:func:`sensitivity`, summary key ``sensitivity``): the parameter
    moving each metric most, then per law every parameter's effect on every metric."""
    styles = res.styles()
    sens = sensitivity(res)
    summary["sensitivity"] = sens
    blocks.append(("h2", "Which parameter moves which metric most"))
    blocks.append(("p", "Effect: the standard deviation of a quadratic least-squares fit of the metric against "
                        "the parameter alone (the metric's typical change due to that parameter, in the metric's "
                        "unit); R2: the share of the metric's variance it explains; slope: the linear trend per "
                        "unit of the parameter."))
    best: dict = {}
    for row in sens:
        best.setdefault((row["law"], row["metric"]), row)
    blocks.append(("table", ["law", "metric", "parameter moving it most", "effect", "R2", "slope", "runs"],
                   [[styles[d["law"]][1], d["metric"], d["key"], _fmt(d["effect"]), _fmt(d["r2"]),
                     _fmt(d["slope"]), str(d["runs"])] for d in best.values()]))
    keys = res.grid_keys + res.random_keys
    for law in styles:
        effect = {(d["key"], d["metric"]): d["effect"] for d in sens if d["law"] == law}
        if effect:
            blocks.append(("p", f"{styles[law][1]}: the effect of every parameter on every metric "
                                "(the largest per metric in bold)."))
            top = {m: max((k for k in keys if (k, m) in effect), key=lambda k: abs(effect[(k, m)]), default=None)
                   for m in METRICS}
            blocks.append(("table", ["parameter", *METRICS],
                           [[_short(k), *((f"**{_fmt(effect[(k, m)])}**" if top[m] == k else _fmt(effect[(k, m)]))
                                          if (k, m) in effect else "-" for m in METRICS)] for k in keys]))


def _prediction_blocks(res: SweepResults, pred: dict[str, np.ndarray], blocks: list, summary: dict,
                       figures: bool) -> None:
    """Stacked mono's steady roll against its first-order prediction (summary key ``prediction``)."""
    d, c = pred["delta_px"], float(pred["rad_s_per_px"])
    roll = res.col("phases.positioning.roll_rate_rad_s_last_100")
    sel = res.law("stacked_mono") & np.isfinite(d) & np.isfinite(roll)
    predicted = pred["predicted_roll_rad_s"][sel]
    rel = np.abs(roll[sel] - predicted) / np.maximum(predicted, 1e-3)
    summary["prediction"] = {"rad_s_per_px": c, "runs": int(sel.sum()),
                             "median_rel_error": float(np.median(rel)) if rel.size else None}
    blocks.append(("h2", "Stacked mono's steady roll: first-order prediction"))
    blocks.append(("p", f"Predicted roll rate |{c:.6f} rad/s/px x delta| with delta = v_l - v_r of the goal point "
                        "through the true rig (docs/theory.md). Over "
                        f"{int(sel.sum())} stacked-mono runs the median relative difference to the measured rate "
                        f"is {summary['prediction']['median_rel_error']:.3g}."))
    if figures:
        blocks.append(("fig", "prediction", "roll against the vertical disparity", fig_prediction(res, pred)))


def _axis_figures(res: SweepResults, blocks: list) -> None:
    """The metrics against each grid axis, the heat maps of a two-axis grid, the Monte Carlo
    distributions and the metrics against each drawn parameter."""
    blocks.append(("h2", "Metrics against each grid axis"))
    for i, key in enumerate(res.grid_keys):
        if res.col(key).dtype != object:
            blocks.append(("fig", f"axis_{i}", f"against {key}", fig_axis(res, key)))
    if len(res.grid_keys) == 2:
        blocks.append(("h2", "Heat maps"))
        for law in res.styles():
            blocks.append(("fig", f"heatmap_{law}", f"{law} heat map",
                           fig_heatmap(res, res.grid_keys[0], res.grid_keys[1],
                                       "phases.positioning.roll_rate_rad_s_last_100", law)))
    if res.random_keys:
        blocks.append(("h2", "Monte Carlo distributions"))
        blocks.append(("fig", "distributions", "distributions", fig_distributions(res)))
        for i, key in enumerate(res.random_keys):
            blocks.append(("fig", f"random_{i}", f"against {key}", fig_axis(res, key)))


def _design_blocks(res: SweepResults, pred, order: dict[str, list[str]], blocks: list, summary: dict,
                   figures: bool) -> None:
    """The global sensitivity section of a [sobol] / [morris] sweep (summary keys ``sobol`` or
    ``morris``, and ``global_sensitivity``: the design and the pairs without indices)."""
    from .global_sensitivity import fig_ranked

    design = res.spec.design  # type: ignore[attr-defined]
    styles = res.styles()
    rows, skipped = global_sensitivity(res, pred, order)
    summary[design.method] = rows
    summary["global_sensitivity"] = {"method": design.method, "samples": design.samples, "block": design.block,
                                     "parameters": design.keys, "second_order": design.second_order,
                                     "levels": design.levels if design.method == "morris" else None,
                                     "without_indices": skipped}
    labels = {**METRICS, PREDICTED_ROLL: "first-order prediction of the roll rate (rad/s)"}
    if design.method == "sobol":
        blocks.append(("h2", "Global sensitivity (Sobol' indices)"))
        blocks.append(("p", f"{design.samples} Sobol' samples of {len(design.keys)} parameters ({design.block} runs "
                            "each, per law). S1: the share of the metric's variance the parameter explains alone; ST: "
                            "its share with all its interactions; +-: half-width of the bootstrap 95 % confidence "
                            "interval. 'samples': the samples whose runs all succeeded."))
        head = ["law", "metric", "parameter", "S1", "+-", "ST", "+-", "samples"]
        table = [[styles[r["law"]][1], r["metric"], _short(r["key"]), _fmt(r["S1"]), _fmt(r["S1_conf"]),
                  _fmt(r["ST"]), _fmt(r["ST_conf"]), str(r["samples"])] for r in rows]
    else:
        blocks.append(("h2", "Global sensitivity (Morris screening)"))
        blocks.append(("p", f"{design.samples} Morris trajectories of {len(design.keys)} parameters on {design.levels} "
                            "levels. mu*: the mean magnitude of the elementary effects (the metric's change over the "
                            "parameter's whole range), +-: its bootstrap 95 % confidence half-width; sigma: their "
                            "spread (non-linearity or interactions)."))
        head = ["law", "metric", "parameter", "mu*", "+-", "sigma", "trajectories"]
        table = [[styles[r["law"]][1], r["metric"], _short(r["key"]), _fmt(r["mu_star"]),
                  _fmt(r["mu_star_conf"]), _fmt(r["sigma"]), str(r["trajectories"])] for r in rows]
    blocks.append(("table", head, table))
    if design.method == "sobol" and design.second_order:
        pairs = [[styles[r["law"]][1], r["metric"], f"{_short(r['key'])} x {_short(k)}", _fmt(v),
                  _fmt(r["S2_conf"][k])] for r in rows for k, v in r["S2"].items() if r["key"] < k]
        blocks.append(("p", "Second-order indices S2: the share of the variance a pair explains beyond its two "
                            "first-order shares."))
        blocks.append(("table", ["law", "metric", "pair", "S2", "+-"], pairs))
    if skipped:
        blocks.append(("p", "Without indices: " + "; ".join(
            f"{styles[s['law']][1]} {s['metric']} ({s['reason']})" for s in skipped) + "."))
    if figures:
        plt = pyplot()
        for i, metric in enumerate(dict.fromkeys(r["metric"] for r in rows)):
            fig = fig_ranked(plt, [r for r in rows if r["metric"] == metric], design.method,
                             f"{labels[metric]}: {'Sobol indices' if design.method == 'sobol' else 'Morris'} "
                             "(95 % confidence)", {k: v[1] for k, v in styles.items()}, _short)
            blocks.append(("fig", f"{design.method}_{i}", f"{design.method}: {metric}",
                           png_bytes(fig, dpi=SWEEP_DPI, tight=True)))


def to_markdown(blocks: Sequence) -> str:
    out = []
    for b in blocks:
        if b[0] == "h":
            out.append(f"# {b[1]}\n")
        elif b[0] == "h2":
            out.append(f"## {b[1]}\n")
        elif b[0] == "p":
            out.append(b[1] + "\n")
        elif b[0] == "table":
            out.append("| " + " | ".join(b[1]) + " |")
            out.append("|" + "---|" * len(b[1]))
            out.extend("| " + " | ".join(r) + " |" for r in b[2])
            out.append("")
        elif b[0] == "fig":
            out.append(f"![{b[2]}](figures/{b[1]}.png)\n")
    return "\n".join(out)


def to_html(blocks: Sequence) -> str:
    out = ["<!doctype html><html><head><meta charset='utf-8'><title>vslog sweep report</title>"
           "<style>body{font-family:sans-serif;max-width:1400px;margin:auto}table{border-collapse:collapse}"
           "td,th{border:1px solid #ccc;padding:2px 6px;font-size:13px}img{max-width:100%}</style></head><body>"]
    for b in blocks:
        if b[0] in ("h", "h2"):
            tag = "h1" if b[0] == "h" else "h2"
            out.append(f"<{tag}>{html.escape(b[1])}</{tag}>")
        elif b[0] == "p":
            out.append(f"<p>{html.escape(b[1])}</p>")
        elif b[0] == "table":
            out.append("<table><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in b[1]) + "</tr>")
            out.extend("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in b[2])
            out.append("</table>")
        elif b[0] == "fig":
            data = base64.b64encode(b[3]).decode("ascii")
            out.append(f"<figure><img alt='{html.escape(b[2])}' src='data:image/png;base64,{data}'></figure>")
    out.append("</body></html>")
    return "\n".join(out)


def write_sweep_report(sweep_dir: str | Path, out_dir: str | Path, *, figures: bool = True) -> dict[str, Path]:
    """Write ``sweep_report.md`` (figures in ``figures/``), ``sweep_report.html`` and
    ``sweep_summary.json`` into ``out_dir``."""
    import json

    res = load_results(sweep_dir)
    blocks, summary = build(res, figures)
    out = Path(out_dir)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    for b in blocks:
        if b[0] == "fig":
            (out / "figures" / f"{b[1]}.png").write_bytes(b[3])
    paths = {"markdown": out / REPORT_FILES[0], "html": out / REPORT_FILES[1], "json": out / REPORT_FILES[2]}
    paths["markdown"].write_text(to_markdown(blocks))
    paths["html"].write_text(to_html(blocks))
    paths["json"].write_text(json.dumps(summary, indent=2, default=float))
    return paths
