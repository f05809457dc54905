"""The one-screen summary printed at the end of ``vslog run``: one column per law."""

from __future__ import annotations

import math

#: Up to this many markers the final error has a row per marker (its features); beyond, one row
#: of the error norm per marker, so that the table stays as wide as a terminal.
MAX_MARKER_ROWS = 6


def _fmt_err(err) -> str:
    return "(" + ", ".join(f"{e:+.2f}" for e in err) + ")"


def _final_error_rows(pos: dict, per_point: int, k: int) -> dict[str, str]:
    """The final-error rows, the same keys whether or not the phase has a valid step (``-``)."""
    err = pos.get("final_error_px") if pos else None
    if k == 1:
        return {"final error, positioning (px)": _fmt_err(err) if err else "-"}
    if k > MAX_MARKER_ROWS:
        norms = [math.hypot(*err[i * per_point:(i + 1) * per_point]) for i in range(k)] if err else []
        return {f"final error norm per marker 0-{k - 1}, positioning (px)":
                "(" + ", ".join(f"{n:.2f}" for n in norms) + ")" if err else "-"}
    return {f"final error, positioning, marker {i} (px)": _fmt_err(err[i * per_point:(i + 1) * per_point])
            if err else "-" for i in range(k)}


def summary_rows(result, path, per_point: int = 4) -> dict[str, str]:
    """The column of one law's run in the summary table.

    Args:
        result: the run's result.
        path: its log (None: no log).
        per_point: features per marker (2 per camera).
    """
    s = result.summary
    pos, sec = s.get("positioning", {}), s.get("secondary", {})
    k = max(1, len(result.config.s_star) // per_point)
    return {
        "steps": str(s["steps"]),
        **_final_error_rows(pos, per_point, k),
        "mean |W_z|, last 100 positioning (rad/s)": f"{pos['roll_rate_rad_s_last_100']:.2e}" if pos else "-",
        "mean |W_z|, secondary (rad/s)": f"{sec['roll_rate_rad_s_mean_abs']:.2e}" if sec else "-",
        "error RMS, secondary (px)": f"{sec['error_px_rms']:.2f}" if sec else "-",
        "real-time factor": f"{s['real_time_factor']:.1f}x",
        "log": str(path) if path else "-",
    }


def print_summary(console, scenario, results, paths) -> None:
    from rich.markup import escape
    from rich.table import Table

    # names and reasons come from files: text, never markup
    t = Table(title=escape(f"vslog run: calibration {scenario.name}"), title_justify="left")
    t.add_column("")
    per_point = 2 * len(scenario.nominal.cameras)
    rows = [summary_rows(r, paths[r.config.law] if paths else None, per_point) for r in results]
    for r in results:
        t.add_column(escape(r.config.law_name), justify="right")
    for key in rows[0]:
        t.add_row(escape(key), *(escape(row[key]) for row in rows))
    console.print(t)
    for r in results:
        if r.stopped_reason:
            why = r.stopped_reason + (f" ({r.summary['law_error']})" if r.summary.get("law_error") else "")
            console.print(f"[bold red]{escape(r.config.law_name)}: stopped early: {escape(why)}[/] "
                          "(everything up to then is logged)")
