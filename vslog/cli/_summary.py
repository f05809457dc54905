"""The one-screen summary printed at the end of ``vslog run``."""

from __future__ import annotations


def _fmt_err(err) -> str:
    return "(" + ", ".join(f"{e:+.2f}" for e in err) + ")"


def print_summary(console, scenario, results, paths) -> None:
    from rich.table import Table

    t = Table(title=f"vslog run - calibration {scenario.name}", title_justify="left")
    t.add_column("law")
    t.add_column("steps", justify="right")
    t.add_column("final error px (positioning)")
    t.add_column("mean |W_z| rad/s\npositioning, last 100", justify="right")
    t.add_column("mean |W_z| rad/s\nsecondary", justify="right")
    t.add_column("error RMS px\nsecondary", justify="right")
    t.add_column("real-time\nfactor", justify="right")
    t.add_column("log")
    for r in results:
        s = r.summary
        pos, sec = s.get("positioning", {}), s.get("secondary", {})
        t.add_row(r.config.law, str(s["steps"]),
                  _fmt_err(pos["final_error_px"]) if pos else "-",
                  f"{pos['mean_abs_wz_last_100_rad_s']:.2e}" if pos else "-",
                  f"{sec['mean_abs_wz_rad_s']:.2e}" if sec else "-",
                  f"{sec['error_px_rms']:.2f}" if sec else "-",
                  f"{s['real_time_factor']:.1f}x",
                  str(paths[r.config.law]) if paths else "-")
    console.print(t)
    for r in results:
        if r.stopped_reason:
            console.print(f"[bold red]{r.config.law}: stopped early: {r.stopped_reason}[/] (everything up to then is logged)")
