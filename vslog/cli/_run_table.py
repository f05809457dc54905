"""The one-screen summary printed at the end of ``vslog run``: one column per law."""

from __future__ import annotations


def _fmt_err(err) -> str:
    return "(" + ", ".join(f"{e:+.2f}" for e in err) + ")"


def summary_rows(result, path) -> dict[str, str]:
    s = result.summary
    pos, sec = s.get("positioning", {}), s.get("secondary", {})
    return {
        "steps": str(s["steps"]),
        "final error, positioning (px)": _fmt_err(pos["final_error_px"]) if pos else "-",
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
    rows = [summary_rows(r, paths[r.config.law] if paths else None) for r in results]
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
