"""Global sensitivity of a sweep's metrics: Sobol' indices and Morris screening (SALib).

A ``[sobol]`` sweep's runs are the points of Saltelli's design, block after block (A, AB_1 ...
AB_D, (BA_1 ... BA_D,) B: :mod:`vslog.sweep.sensitivity`), per law. For a metric ``Y``:

* ``S1_i = V(E[Y | x_i]) / V(Y)``: the share of the metric's variance that parameter ``i`` alone
  explains (Saltelli et al. 2010's estimator), ``ST_i = E(V[Y | x_~i]) / V(Y)``: its share with
  every interaction it takes part in (Jansen's estimator), ``S2_ij`` the pair's own share; each
  with the half-width of its bootstrap 95 % confidence interval (``SALib.analyze.sobol``).
  ``ST_i - S1_i`` is what ``i`` does only together with others: a one-at-a-time study cannot
  see it.
* a ``[morris]`` sweep's runs are trajectories of ``D + 1`` points, one parameter moved per step
  by ``Delta`` of its range; the elementary effect ``(Y(x + Delta e_i) - Y(x)) / Delta``;
  ``mu_star`` the mean of its magnitude (the metric's change over the parameter's whole range,
  with bootstrap confidence), ``sigma`` its standard deviation (non-linearity or interactions)
  (``SALib.analyze.morris``).

A block (a Sobol' sample, a Morris trajectory) with a failed run, or a metric without a value,
is left out whole: the estimators need every point of a block. SALib is the extra
``vslog[sweep]``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from vslog.errors import BadInput

#: a metric whose spread over the design is below this (in its own unit) is constant: no indices
CONSTANT = 1e-12
#: SALib's bootstrap resamples for the confidence intervals
RESAMPLES = 100


def _salib(module: str):
    try:
        if module == "sobol":
            from SALib.analyze import sobol
            return sobol
        from SALib.analyze import morris
        return morris
    except ImportError:
        raise BadInput("the global sensitivity of a [sobol] or [morris] sweep needs SALib: install the extra "
                       "vslog[sweep]") from None


def complete_blocks(y: np.ndarray, block: int) -> np.ndarray:
    """Indices of the blocks of ``block`` consecutive points whose values are all finite."""
    y = np.asarray(y, dtype=float)
    n = y.size // block
    return np.flatnonzero(np.isfinite(y[: n * block].reshape(n, block)).all(axis=1))


def _rows_of(y: np.ndarray, blocks: np.ndarray, block: int) -> np.ndarray:
    return (blocks[:, None] * block + np.arange(block)).ravel()


def sobol_indices(design: Any, y: np.ndarray) -> dict[str, Any] | None:
    """Sobol' indices of ``y`` (one value per point of ``design``, in its order) per parameter:
    ``{"S1", "S1_conf", "ST", "ST_conf", ("S2", "S2_conf" (D, D), symmetric), "samples"}``;
    None when fewer than 2 complete samples remain or the metric is constant over them."""
    y = np.asarray(y, dtype=float)
    if y.size != len(design):
        raise ValueError(f"y has {y.size} values, the design {len(design)} points")
    blocks = complete_blocks(y, design.block)
    if blocks.size < 2:
        return None
    yy = y[_rows_of(y, blocks, design.block)]
    if np.ptp(yy) <= CONSTANT:
        return None
    si = _salib("sobol").analyze(design.problem(), yy, calc_second_order=design.second_order,
                                 num_resamples=RESAMPLES, seed=design.seed + 1)  # SALib ignores a seed of 0
    out: dict[str, Any] = {k: np.asarray(si[k], dtype=float) for k in ("S1", "S1_conf", "ST", "ST_conf")}
    if design.second_order:
        for k in ("S2", "S2_conf"):
            m = np.asarray(si[k], dtype=float)
            out[k] = np.where(np.isnan(m), m.T, m)  # SALib fills the upper triangle
    out["samples"] = int(blocks.size)
    return out


def morris_indices(design: Any, x: np.ndarray, y: np.ndarray) -> dict[str, Any] | None:
    """Morris screening of ``y`` at the design's points ``x``: ``{"mu_star", "mu_star_conf",
    "sigma", "mu", "trajectories"}`` per parameter; None as for :func:`sobol_indices`."""
    y = np.asarray(y, dtype=float)
    blocks = complete_blocks(y, design.block)
    if blocks.size < 2:
        return None
    rows = _rows_of(y, blocks, design.block)
    if np.ptp(y[rows]) <= CONSTANT:
        return None
    si = _salib("morris").analyze(design.problem(), np.asarray(x, dtype=float)[rows], y[rows],
                                  num_resamples=RESAMPLES, num_levels=design.levels, seed=design.seed + 1)
    out: dict[str, Any] = {k: np.asarray(si[k], dtype=float) for k in ("mu_star", "mu_star_conf", "sigma", "mu")}
    out["trajectories"] = int(blocks.size)
    return out


def _f(x) -> float | None:
    x = float(x)
    return x if np.isfinite(x) else None


def design_rows(design: Any, values: Mapping[tuple[str, str], np.ndarray]) -> tuple[list[dict], list[dict]]:
    """The report's rows for every ``(law, metric) -> y`` (y in the design's order): for a Sobol'
    design ``{law, metric, key, S1, S1_conf, ST, ST_conf, samples}`` (and ``S2``, ``S2_conf``: key
    -> value for every other key, with second order); for Morris ``{law, metric, key, mu_star,
    mu_star_conf, sigma, mu, trajectories}``; each (law, metric) ranked by ``ST`` / ``mu_star``.
    Second: ``{law, metric, reason}`` of the pairs without indices."""
    keys = design.keys
    rows: list[dict] = []
    skipped: list[dict] = []
    for (law, metric), y in values.items():
        res = sobol_indices(design, y) if design.method == "sobol" else morris_indices(design, design.points(), y)
        if res is None:
            n_ok = complete_blocks(y, design.block).size
            what = "samples" if design.method == "sobol" else "trajectories"
            reason = ("no value in any run" if not np.isfinite(y).any() else
                      f"{n_ok} {what} with every run's value" if n_ok < 2 else "constant over the design")
            skipped.append({"law": law, "metric": metric, "reason": reason})
            continue
        group = []
        for i, key in enumerate(keys):
            row: dict[str, Any] = {"law": law, "metric": metric, "key": key}
            if design.method == "sobol":
                row.update({k: _f(res[k][i]) for k in ("S1", "S1_conf", "ST", "ST_conf")})
                if design.second_order:
                    for k in ("S2", "S2_conf"):
                        row[k] = {other: _f(res[k][i, j]) for j, other in enumerate(keys) if j != i}
                row["samples"] = res["samples"]
            else:
                row.update({k: _f(res[k][i]) for k in ("mu_star", "mu_star_conf", "sigma", "mu")})
                row["trajectories"] = res["trajectories"]
            group.append(row)
        rank = "ST" if design.method == "sobol" else "mu_star"
        rows.extend(sorted(group, key=lambda r: -(r[rank] if r[rank] is not None else -np.inf)))
    return rows, skipped


def values_in_design_order(order: Sequence[str], run_ids: np.ndarray, column: np.ndarray) -> np.ndarray:
    """``column`` (one value per results row, rows named by ``run_ids``) in the design's ``order``
    of run ids; NaN for a run without a row."""
    where = {rid: i for i, rid in enumerate(run_ids)}
    idx = np.array([where.get(rid, -1) for rid in order], dtype=int)
    col = np.asarray(column, dtype=float)
    out = np.where(idx >= 0, col[np.maximum(idx, 0)], np.nan) if col.size else np.full(idx.size, np.nan)
    return out


# -- figures --------------------------------------------------------------------------------------
def fig_ranked(plt, rows: Sequence[dict], method: str, title: str, law_names: Mapping[str, str], short):
    """One metric's indices (a matplotlib figure of ``plt``), a panel per law, parameters ranked
    (largest first, top) with their 95 % confidence intervals: Sobol' S1 and ST side by side;
    Morris mu_star, sigma beside it."""
    laws = list(dict.fromkeys(r["law"] for r in rows))
    n_keys = max(sum(1 for r in rows if r["law"] == law) for law in laws)
    fig, axes = plt.subplots(1, len(laws), figsize=(4.4 * len(laws) + 0.8, 0.45 * n_keys + 1.5), squeeze=False,
                             layout="constrained")
    bars = (("S1", "S1_conf", "first order S1", "tab:blue"), ("ST", "ST_conf", "total ST", "tab:orange")) \
        if method == "sobol" else (("mu_star", "mu_star_conf", "mu* (mean |effect|)", "tab:blue"),
                                   ("sigma", None, "sigma (spread of effects)", "tab:gray"))
    for ax, law in zip(axes[0], laws, strict=True):
        group = [r for r in rows if r["law"] == law]  # ranked already
        pos = np.arange(len(group))[::-1]
        h = 0.38
        for k, (val, conf, label, color) in enumerate(bars):
            v = np.array([np.nan if r[val] is None else r[val] for r in group])
            e = np.array([0.0 if conf is None or r[conf] is None else r[conf] for r in group])
            ax.barh(pos + (0.5 - k) * h, v, height=h, xerr=e, color=color, label=label, capsize=2,
                    error_kw={"lw": 0.8})
        ax.set_yticks(pos, [short(r["key"]) for r in group], fontsize=7)
        ax.axvline(0.0, color="0.3", lw=0.6)
        ax.tick_params(axis="x", labelsize=7)
        ax.grid(axis="x", alpha=0.3)
        ax.set_title(law_names.get(law, law), fontsize=8)
        ax.set_xlabel("share of the variance" if method == "sobol" else "metric's unit per whole range", fontsize=7)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=7, loc="outside lower center", ncols=2)
    fig.suptitle(title, fontsize=9)
    return fig
