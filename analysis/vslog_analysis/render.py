"""The report documents: Markdown (figures as sibling PNG files) and self-contained HTML
(figures embedded as base64 PNGs), from the same content.

Layout: a header (runs, rank tolerance, agreement verdict), one section per run (its numbers,
its notes), a side-by-side comparison when the runs use different laws, then the figures
(one column per run: stacked mono left, real stereo right, as in the paper). Three runs or more
(:func:`build_many_blocks`): a table of what differs between the runs, one of their headline
numbers, their notes, then each figure overlaid across the runs (:mod:`vslog_analysis.overlay`),
every run labelled by what differs.
"""

from __future__ import annotations

import base64
import html
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .figures import order_runs
from .plotting import RenderedFigure
from .summary import RunAnalysis


@dataclass(frozen=True)
class _Block:
    kind: str  # "h1", "h2", "h3", "p", "alert", "list", "table", "figure"
    content: Any  # str, list of str, (header, rows) or a RenderedFigure, by kind


def _fmt(x, digits: int = 4) -> str:
    if x is None:
        return "n/a"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float):
        if x == 0.0:
            return "0"
        if abs(x) < 1e-3 or abs(x) >= 1e5:
            return f"{x:.2e}"
        return f"{x:.{digits}g}"
    if isinstance(x, (list, tuple)):
        return "(" + ", ".join(_fmt(v, digits) for v in x) + ")"
    return str(x)


def _rows(j: dict) -> list[tuple[str, str, str]]:
    """(quantity, value, JSON key) rows of one run's table."""
    pos, sec = j["phases"]["positioning"], j["phases"]["secondary"]
    r = j["rank"]
    # on a rig of N cameras L_st and L_sm are the proper and naive stacks (their expected ranks at s*)
    st, sm = ("L_st", "L_sm") if "rig" not in j else ("proper stack", "naive stack")
    return [
        ("law / calibration", f"{j['law']} / {j['calibration']}", "law, calibration"),
        ("steps (analysable)", f"{j['steps']} ({j['analysable_steps']})", "steps, analysable_steps"),
        (f"rank {st} (min-max, expected {r['L_st']['expected']})", f"{r['L_st']['min']}-{r['L_st']['max']}",
         "rank.L_st"),
        (f"rank {sm} (min-max, expected {r['L_sm']['expected']})", f"{r['L_sm']['min']}-{r['L_sm']['max']}",
         "rank.L_sm"),
        ("rank W (min-max)", f"{r['W']['min']}-{r['W']['max']}", "rank.W"),
        ("max angle ker L_st vs eq. 6 span (deg)", _fmt(j["kernel_vs_eq6_max_angle_deg"]),
         "kernel_vs_eq6_max_angle_deg"),
        ("angles ker L_sm vs ker L_st at the end (deg)", _fmt(j["kernel_sm_vs_st_angles_deg"]["final"]),
         "kernel_sm_vs_st_angles_deg.final"),
        ("eq. 8 residual, relative (max)", _fmt(j["eq8_max_residual_rel"]), "eq8_max_residual_rel"),
        ("feature residual |s - s_hat| (rms, px)", _fmt(j["feature_residual_px"]["rms"]), "feature_residual_px.rms"),
        ("positioning: final error (px)", _fmt(pos["final_error_px"], 3), "phases.positioning.final_error_px"),
        ("positioning: fitted offset (px)", _fmt(pos.get("offset_px"), 3), "phases.positioning.offset_px"),
        ("positioning: time constant (s) / 1/lambda", f"{_fmt(pos.get('time_constant_s'))} / "
         f"{_fmt(pos.get('time_constant_expected_s'))}", "phases.positioning.time_constant_s"),
        ("positioning: fit R^2", _fmt(pos.get("error_fit_r2")), "phases.positioning.error_fit_r2"),
        ("positioning: velocity time constant (s)", _fmt(pos.get("velocity_time_constant_s")),
         "phases.positioning.velocity_time_constant_s"),
        ("positioning: mean abs W_z, last 100 (rad/s)", _fmt(pos["roll_rate_rad_s_last_100"]),
         "phases.positioning.roll_rate_rad_s_last_100"),
        ("secondary: rms W_z (rad/s)", _fmt(sec["roll_rate_rad_s_rms"]), "phases.secondary.roll_rate_rad_s_rms"),
        ("secondary: rms error (px)", _fmt(sec["error_px_rms"]), "phases.secondary.error_px_rms"),
        ("secondary: twist share in ker L_st", _fmt(sec.get("twist_kernel_fraction_L_st")),
         "phases.secondary.twist_kernel_fraction_L_st"),
        ("accumulated roll angle (rad)", _fmt(j["roll_angle_rad"]), "roll_angle_rad"),
        ("depth rmse (m)", _fmt(j["depth"]["rmse_m"]) + (f" ({j['depth']['reason']})" if j["depth"].get("reason")
                                                          else ""), "depth.rmse_m"),
        ("joint-limit margin min (rad)", _fmt(j["joint_limits"].get("min_margin_rad"))
         if j["joint_limits"]["available"] else f"n/a ({j['joint_limits']['reason']})", "joint_limits.min_margin_rad"),
        ("agreement with the logged L, W, command", _agreement_cell(j["agreement"]), "agreement.ok"),
    ] + _convergence_rows(j.get("convergence")) + (_points_rows(j["points"]) if "points" in j else []) \
        + (_rig_rows(j["rig"]) if "rig" in j else [])


def _convergence_rows(c: dict | None) -> list[tuple[str, str, str]]:
    """The stop rule's rows (runs with one: ``convergence``)."""
    if not c or c.get("rule") is None:
        return []
    where = "never" if c["iterations"] is None else f"iteration {c['iterations']} ({c['rule']} {_fmt(c['error'])})"
    return [(f"converged ({c['rule']} < {c['threshold']:g})", where, "convergence.iterations"),
            ("object in camera 0 there (m, theta-u deg)", _fmt(c.get("final_object_in_camera"), 4),
             "convergence.final_object_in_camera")]


def _rig_rows(rig: dict) -> list[tuple[str, str, str]]:
    """The rows of a rig of N cameras (the ``rig`` section)."""
    rows = [("cameras", ", ".join(rig["names"]), "rig.names")]
    for name in ("proper", "naive"):
        s = rig[name]
        rows.append((f"{name} stack at s*: rank / kernel", f"{s['rank']} / {s['what']} (dim {s['kernel_dim']})",
                     f"rig.{name}"))
    rows.append(("per-camera rank at s*", ", ".join(f"{c['name']} {c['rank_at_s_star']}" for c in rig["per_camera"]),
                 "rig.per_camera"))
    rows.append(("ker W dimension (secondary task)", str(rig["secondary_task"]["kernel_dim_W"]),
                 "rig.secondary_task.kernel_dim_W"))
    return rows


def _agreement_cell(agreement: dict) -> str:
    if agreement["ok"]:
        return "agree"
    if not agreement.get("controller_recorded", True):
        return "not checked (the log records no vslog controller); differs from the rebuild in " + ", ".join(
            agreement["mismatches"])
    return "DISAGREE: " + ", ".join(agreement["mismatches"])


def _points_rows(pts: dict) -> list[tuple[str, str, str]]:
    """The k-point rows (runs with several markers: the ``points`` section)."""
    nom, r = pts["nominal"], pts["rank"]
    rows = [
        ("points k", str(pts["k"]), "points.k"),
        ("stacked L_st at s*: rank / kernel", f"{nom['L_st']['rank']} / {nom['L_st']['what']}", "points.nominal.L_st"),
        ("stacked L_sm at s*: rank / kernel", f"{nom['L_sm']['rank']} / {nom['L_sm']['what']}", "points.nominal.L_sm"),
        ("stacked rank L_st per step (min-max)", f"{r['L_st']['min']}-{r['L_st']['max']}", "points.rank.L_st"),
        ("stacked rank L_sm per step (min-max)", f"{r['L_sm']['min']}-{r['L_sm']['max']}", "points.rank.L_sm"),
    ]
    if "ker_L_st_vs_line_rotation_deg" in nom:
        rows.append(("angle ker L_st vs rotation about the marker line (deg)",
                     _fmt(nom["ker_L_st_vs_line_rotation_deg"]), "points.nominal.ker_L_st_vs_line_rotation_deg"))
    if "ker_L_sm_vs_ker_L_st_deg" in nom:
        rows.append(("angle ker L_sm vs ker L_st (deg)", _fmt(nom["ker_L_sm_vs_ker_L_st_deg"]),
                     "points.nominal.ker_L_sm_vs_ker_L_st_deg"))
    rows.append(("secondary task", pts["secondary_task"]["note"], "points.secondary_task"))
    for phase in ("positioning", "secondary"):
        ph = pts["phases"][phase]
        rows.append((f"{phase}: mean abs W_z, last 100 (rad/s)", _fmt(ph["roll_rate_rad_s"]["last_100_mean_abs"]),
                     f"points.phases.{phase}.roll_rate_rad_s"))
        if "line_rotation_rate_rad_s" in ph:
            rows.append((f"{phase}: mean abs rotation about the marker line, last 100 (rad/s)",
                         _fmt(ph["line_rotation_rate_rad_s"]["last_100_mean_abs"]),
                         f"points.phases.{phase}.line_rotation_rate_rad_s"))
        rows.append((f"{phase}: final error per marker (px)", _fmt(ph["marker_final_error_norm_px"], 3),
                     f"points.phases.{phase}.marker_final_error_norm_px"))
    return rows


def build_blocks(analyses: Sequence[RunAnalysis], figures: Sequence[RenderedFigure], command: str) -> list[_Block]:
    runs = order_runs(analyses)
    b: list[_Block] = [_Block("h1", "vslog null-space report")]
    b.append(_Block("p", f"Generated by `{command}`. Every number is recomputed from the logged features, depths "
                         "and the nominal calibration in the run metadata (Martinet & Cervera, ICRA 2001, eq. 2-11), "
                         f"not copied from the controller's log. Rank tolerance: sigma_i > {runs[0].rec.rtol:g} "
                         "* sigma_max. docs/report.md explains every number and figure."))
    for a in runs:
        if not a.agreement.ok:  # a disagreement, or what could not be checked (no vslog controller)
            b.append(_Block("alert" if a.agreement.failed else "p", f"{a.run.label}: {a.agreement.summary_line()}"))
    for a in runs:
        if a.run.truncated:
            b.append(_Block("alert",
                            f"{a.run.label}: the log is truncated; the report covers its {a.run.n_steps} steps."))
    for a in runs:
        j = a.json
        b.append(_Block("h2", f"Run {a.run.label}"))
        b.append(_Block("p", f"Source: `{a.run.source}`; backend {j['backend']}; "
                             f"interaction at {j['config']['interaction']} "
                             f"features, {j['config']['depth']} depth; lambda = {_fmt(j['config']['lambda'])}, "
                             f"gamma = {_fmt(j['config']['gamma'])}."))
        b.append(_Block("table", (["quantity", "value", "JSON key"], [list(r) for r in _rows(j)])))
        b.append(_Block("p", a.agreement.summary_line() + "."))
        if a.notes:
            b.append(_Block("list", a.notes))
    laws = {a.law for a in runs}
    if len(runs) >= 2 and len(laws) >= 2:
        b.append(_Block("h2", "Comparison"))
        tables = [_rows(a.json) for a in runs]
        header = ["quantity"] + [a.run.label for a in runs]
        rows = [[tables[0][i][0]] + [t[i][1] for t in tables] for i in range(1, len(tables[0]))]
        b.append(_Block("table", (header, rows)))
        b.append(_Block("p", "Columns in the paper's order: stacked mono, then real stereo. The paper's claim: "
                             "stacked mono keeps a persistent roll rate W_z at the end of positioning and during "
                             "the secondary task; real stereo drives it to zero."))
    if figures:
        b.append(_Block("h2", "Figures"))
        b.append(_Block("p", "Columns: " + ", ".join(a.run.label for a in runs) + "."))
        for f in figures:
            b.append(_Block("h3", f.spec.title))
            b.append(_Block("figure", f))
    return b


#: configuration keys shown as columns of the table of many runs, at most
TABLE_KEYS = 8
#: the headline numbers of a run in the table of many runs: (column, JSON path)
HEADLINE = (("rank L_st", "rank.L_st"), ("rank L_sm", "rank.L_sm"),
            ("final error (px)", "phases.positioning.final_error_norm_px"),
            ("W_z, last 100 (rad/s)", "phases.positioning.roll_rate_rad_s_last_100"),
            ("tau (s)", "phases.positioning.time_constant_s"),
            ("secondary W_z rms (rad/s)", "phases.secondary.roll_rate_rad_s_rms"),
            ("secondary error rms (px)", "phases.secondary.error_px_rms"), ("depth rmse (m)", "depth.rmse_m"))


def _at(report: dict, path: str):
    from vslog.keys import get

    j = get(report, path)
    if isinstance(j, dict) and "min" in j and "max" in j:  # a rank
        return f"{j['min']}-{j['max']}" if j["min"] != j["max"] else str(j["min"])
    return _fmt(j)


def build_many_blocks(analyses: Sequence[RunAnalysis], labels: Sequence[str], configurations: Sequence[dict],
                      figures: Sequence[RenderedFigure], left_out: Sequence[str], command: str) -> list[_Block]:
    """The report of three runs or more, in the order given (module docstring)."""
    from vslog.log.runs import differing, short_key, telling_keys

    diff = differing(configurations)
    telling = telling_keys(configurations)
    keys = telling[:TABLE_KEYS]
    b: list[_Block] = [_Block("h1", "vslog null-space report")]
    b.append(_Block("p", f"Generated by `{command}`: {len(analyses)} runs. Every number is recomputed from the logged "
                         "features, depths and the nominal calibration in the run metadata (Martinet & Cervera, ICRA "
                         f"2001, eq. 2-11). Rank tolerance: sigma_i > {analyses[0].rec.rtol:g} * sigma_max. "
                         "docs/report.md explains every number and figure; report.json holds each run's numbers."))
    for a, lab in zip(analyses, labels, strict=True):
        if not a.agreement.ok:
            b.append(_Block("alert" if a.agreement.failed else "p", f"{lab}: {a.agreement.summary_line()}"))
        if a.run.truncated:
            b.append(_Block("alert", f"{lab}: the log is truncated; the report covers its {a.run.n_steps} steps."))
    b.append(_Block("h2", "Runs"))
    b.append(_Block("p", "Each run is labelled by what differs between the runs" + (
        ": " + ", ".join(f"`{k}`" for k in ["law", *telling] if k in diff) if diff else
        " (nothing does: by file name)") + "." + (
        f" {len(diff) - len(telling) - ('law' in diff)} more keys differ along with these (the same split of "
        "the runs)." if len(diff) - ("law" in diff) > len(telling) else "") + (
        f" The table shows the first {TABLE_KEYS} of {len(telling)}; every run's configuration is in its "
        "metadata (`vslog export --parquet` has them as columns)." if len(telling) > TABLE_KEYS else "")))
    short = [short_key(k, keys) for k in keys]
    b.append(_Block("table", (["run", "law", *short, "source"],
                              [[lab, a.law, *(_fmt(c.get(k)) for k in keys), f"`{a.run.source}`"]
                               for a, lab, c in zip(analyses, labels, configurations, strict=True)])))
    b.append(_Block("h2", "Headline numbers"))
    b.append(_Block("table", (["run", *(h for h, _ in HEADLINE), "agreement"],
                              [[lab, *(_at(a.json, k) for _, k in HEADLINE),
                                "agree" if a.agreement.ok else ("DISAGREE" if a.agreement.failed else "not checked")]
                               for a, lab in zip(analyses, labels, strict=True)])))
    notes = [f"{lab}: {n}" for a, lab in zip(analyses, labels, strict=True) for n in a.notes]
    if notes:
        b.append(_Block("h2", "Notes"))
        b.append(_Block("list", notes))
    if figures:
        b.append(_Block("h2", "Figures"))
        b.append(_Block("p", "Every figure overlays the runs, one colour and one label per run."))
        for sentence in left_out:
            b.append(_Block("p", sentence))
        for f in figures:
            b.append(_Block("h3", f.spec.title))
            b.append(_Block("figure", f))
    return b


def _md_cell(x: str) -> str:
    return str(x).replace("|", "\\|")


def to_markdown(blocks: Sequence[_Block]) -> str:
    out: list[str] = []
    for blk in blocks:
        if blk.kind in ("h1", "h2", "h3"):
            out.append("#" * int(blk.kind[1]) + " " + str(blk.content))
        elif blk.kind == "p":
            out.append(str(blk.content))
        elif blk.kind == "alert":
            out.append(f"> **WARNING:** {blk.content}")
        elif blk.kind == "list":
            out.append("\n".join(f"- {x}" for x in blk.content))
        elif blk.kind == "table":
            header, rows = blk.content
            lines = ["| " + " | ".join(_md_cell(h) for h in header) + " |", "|" + "---|" * len(header)]
            lines += ["| " + " | ".join(_md_cell(c) for c in r) + " |" for r in rows]
            out.append("\n".join(lines))
        elif blk.kind == "figure":
            f: RenderedFigure = blk.content
            out.append(f"![{f.spec.title}](figures/{f.spec.name}.png)\n\n{f.spec.caption}")
        out.append("")
    return "\n".join(out)


def _inline(text: str) -> str:
    """Escape, then turn `code` spans into <code>."""
    parts = html.escape(str(text)).split("`")
    return "".join(f"<code>{p}</code>" if i % 2 else p for i, p in enumerate(parts))


_CSS = ("body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}"
        "table{border-collapse:collapse;margin:1em 0;font-size:0.9em}td,th{border:1px solid #ccc;padding:3px 8px;"
        "text-align:left}th{background:#f3f3f3}.alert{background:#fdd;border:2px solid #c00;padding:0.6em;"
        "font-weight:bold}img{max-width:100%}code{background:#f5f5f5;padding:0 3px}figcaption{color:#555;"
        "font-size:0.9em}")


def to_html(blocks: Sequence[_Block], title: str = "vslog null-space report") -> str:
    out = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
           f"<style>{_CSS}</style></head><body>"]
    for blk in blocks:
        if blk.kind in ("h1", "h2", "h3"):
            out.append(f"<{blk.kind}>{_inline(blk.content)}</{blk.kind}>")
        elif blk.kind == "p":
            out.append(f"<p>{_inline(blk.content)}</p>")
        elif blk.kind == "alert":
            out.append(f"<p class='alert'>WARNING: {_inline(blk.content)}</p>")
        elif blk.kind == "list":
            out.append("<ul>" + "".join(f"<li>{_inline(x)}</li>" for x in blk.content) + "</ul>")
        elif blk.kind == "table":
            header, rows = blk.content
            out.append("<table><tr>" + "".join(f"<th>{_inline(h)}</th>" for h in header) + "</tr>"
                       + "".join("<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in r) + "</tr>" for r in rows)
                       + "</table>")
        elif blk.kind == "figure":
            f: RenderedFigure = blk.content
            data = base64.b64encode(f.png).decode("ascii")
            out.append(f"<figure><img alt='{html.escape(f.spec.title)}' src='data:image/png;base64,{data}'>"
                       f"<figcaption>{_inline(f.spec.caption)}</figcaption></figure>")
    out.append("</body></html>")
    return "\n".join(out)


def report_payload(analyses: Sequence[RunAnalysis]) -> dict | list:
    """What ``--json`` prints: one run's object, or a list of them in the order given."""
    items = [a.json for a in analyses]
    return items[0] if len(items) == 1 else items


#: from this many runs on, the report overlays them (:func:`build_many_blocks`)
MANY = 3


def write_report(analyses: Sequence[RunAnalysis], out_dir: Path, *, command: str = "vslog report",
                 figures: bool = True, labels: Sequence[str] | None = None) -> dict[str, Path]:
    """Write ``report.md``, ``report.html``, ``report.json`` and ``figures/*.png`` into ``out_dir``
    (created; the caller decides about overwriting). Returns the written paths by kind. With
    :data:`MANY` runs or more, the report of many runs, labelled by ``labels`` (default: what
    differs between their configurations, ``vslog.log.runs.labels``)."""
    from .figures import render_figures

    out_dir = Path(out_dir)
    fig_dir = out_dir / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    if len(analyses) >= MANY:
        from vslog.log.runs import configuration, order
        from vslog.log.runs import labels as run_labels

        from .overlay import left_out, render_overlays

        configs = [configuration(a.run.metadata) for a in analyses]
        labels = list(labels) if labels is not None else run_labels(configs, [Path(a.run.source).stem
                                                                             for a in analyses])
        by = order(configs)  # tables and legends in the order of what differs (report.json: as given)
        configs, labels = [configs[i] for i in by], [labels[i] for i in by]
        shown = [analyses[i] for i in by]
        rendered, notes = render_overlays(shown, labels, fig_dir) if figures else ([], left_out(shown, labels)[1])
        blocks = build_many_blocks(shown, labels, configs, rendered, notes, command)
    else:
        rendered = render_figures(analyses, fig_dir) if figures else []
        blocks = build_blocks(analyses, rendered, command)
    paths = {"markdown": out_dir / "report.md", "html": out_dir / "report.html", "json": out_dir / "report.json"}
    paths["markdown"].write_text(to_markdown(blocks))
    paths["html"].write_text(to_html(blocks))
    paths["json"].write_text(json.dumps(report_payload(analyses), indent=2, allow_nan=False) + "\n")
    return paths


def report_files(out_dir: Path) -> list[Path]:
    """The files :func:`write_report` would write (for the no-overwrite check); figures by glob."""
    out_dir = Path(out_dir)
    return [out_dir / "report.md", out_dir / "report.html", out_dir / "report.json"]
