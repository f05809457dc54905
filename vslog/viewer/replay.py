"""Replay of logged runs into one Rerun recording (``vslog view``).

Every run goes under its own entity root (the law's name), so that two runs (the two laws)
share one timeline. Scalars go in bulk (``send_columns``), images pass through as they were
logged (JPEG/PNG bytes: no decode, no re-encode), and the offline analysis
(:func:`vslog_analysis.recompute`) adds recomputed series under ``/<root>/series/analysis``.
Three runs or more (or fields to overlay): each run's root is its label, made of what differs
between the runs (``vslog.log.runs.labels``), and every run has one colour in the overlaid plots
and its trajectory (:mod:`vslog.viewer.overlay`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np
import rerun as rr

from ..errors import BadInput
from ..log import LogError, read_run
from . import columns, layout, overlay, palette
from .destination import note
from .record import Opened, log_static, make_blueprint, open_recording, run_view, save_error

IMAGE_BLOCK = 64  # images per send_columns call: bounds the bytes held at once
_MEDIA = {"jpeg": "image/jpeg", "jpg": "image/jpeg", "png": "image/png"}
_RAW = {"rgb8": (3, "RGB"), "bgr8": (3, "BGR"), "rgba8": (4, "RGBA"), "bgra8": (4, "BGRA"), "mono8": (1, "L")}


@dataclass(frozen=True)
class AnalysisSeries:
    """A recomputed series: ``/<root>/series/analysis/<path>`` from a field of ``Recomputed``
    (colours: each signal's, :mod:`vslog.viewer.palette`; y range as :class:`layout.Series`)."""

    path: str
    names: tuple[str, ...]
    field: str
    scale: float = 1.0
    widths: tuple[float, ...] | None = None
    min_span: float = 1e-3


ANALYSIS_SERIES = (
    AnalysisSeries("sv_L_st", tuple(f"σ{i}(L_st)" for i in range(1, 5)), "sv_L_st", min_span=1.0),
    AnalysisSeries("sv_L_sm", tuple(f"σ{i}(L_sm)" for i in range(1, 5)), "sv_L_sm", min_span=1.0),
    AnalysisSeries("rank", ("rank L_st", "rank L_sm"), "", widths=(2.0, 6.0)),  # 3 and 4: both show
    # the twist's component in ker L_st in the eq. 6 basis (v1, v2, v3): rotations about axes through p
    AnalysisSeries("kernel_eq6", ("v1", "v2", "v3"), "v_eq6"),
    # ~1e-6 deg: a range of 2 deg shows they are nil, with ticks that say so
    AnalysisSeries("angle_ker_L_st_eq6_deg", ("θ1", "θ2", "θ3"), "angles_st_eq6_rad", 180.0 / np.pi, min_span=2.0),
)


def load_run(path: Path):
    """``read_run`` with its errors as one-line BadInput."""
    if not path.exists():
        raise BadInput(f"{path}: no such file")
    try:
        run = read_run(path)
    except LogError as exc:
        raise BadInput(str(exc) if str(path) in str(exc) else f"{path}: {exc}") from None
    except OSError as exc:
        raise BadInput(f"{path}: {exc.strerror or exc}") from None
    if run.truncated:
        note(f"{path} is truncated (a crashed run?): replaying its {run.n_steps} complete steps")
    return run


def recompute_run(run):
    """``vslog_analysis.recompute`` of a RunLog, or None (with a note) when the analysis cannot take it."""
    try:
        from vslog_analysis import RunData, recompute
        from vslog_analysis.rigs import needs_rig_path, recompute_rig

        data = RunData(arrays=dict(run.arrays), metadata=dict(run.metadata), law=run.law, truncated=run.truncated,
                       frames=dict(run.frames), events=list(run.events), source=str(run.path)).validated()
        if needs_rig_path(data):  # N cameras, ibvs: every camera and point at once
            return recompute_rig(data)
        if data.n_points > 1:  # the recomputed series are the paper's one-point model: point 0's
            note(f"{run.path}: {data.n_points} points; the recomputed series are point 0's one-point model")
            return recompute(data.point_view(0))
        return recompute(data)
    except BadInput as exc:
        note(f"no recomputed series for {run.path}: {exc}")
        return None


def _analysis_values(rc, spec: AnalysisSeries) -> np.ndarray:
    if spec.path == "rank":
        return np.stack([rc.rank_L_st, rc.rank_L_sm], -1).astype(float)
    return np.asarray(getattr(rc, spec.field), dtype=float) * spec.scale


def send_analysis(rec: rr.RecordingStream, root: str, rc, k: np.ndarray, t: np.ndarray) -> None:
    ok = np.asarray(rc.analysable, dtype=bool)
    idx = columns.time_columns(k[ok], t[ok])
    for spec in ANALYSIS_SERIES:
        path = f"/{root}/series/analysis/{spec.path}"
        rec.log(path, rr.SeriesLines(names=list(spec.names), colors=[palette.color(n) for n in spec.names],
                                     widths=list(spec.widths) if spec.widths else None), static=True)
        rec.send_columns(path, indexes=idx, columns=rr.Scalars.columns(scalars=_analysis_values(rc, spec)[ok]))


def y_ranges(run, rc=None) -> dict[str, tuple[float, float]]:
    """Series path -> y range over the whole run.

    Args:
        run: the run (``RunLog``).
        rc: its recomputed series (``Recomputed``; None: none).
    """
    a = run.arrays
    cams = layout.cameras_of(run.calibration_nominal if "nominal_rig" in run.metadata else run.calibration_true)
    out = layout.series_ranges(layout.series_for(run.law, None, a["s"].shape[1], cams), layout.array_getter(a))
    if rc is not None:
        ok = np.asarray(rc.analysable, dtype=bool)
        for spec in ANALYSIS_SERIES:
            if spec.path != "rank":  # fixed, run_view
                r = layout.value_range(_analysis_values(rc, spec)[ok], spec.min_span)
                if r is not None:
                    out[f"analysis/{spec.path}"] = r
    return out


def send_images(rec: rr.RecordingStream, root: str, run, k: np.ndarray, t: np.ndarray,
                cameras: tuple[tuple[str, int, str], ...] = layout.STEREO_CAMERAS) -> int:
    """Every logged frame of every camera, as logged; returns the number of frames sent."""
    sent = 0
    for side, _, cam in cameras:
        steps = run.image_steps(cam)
        path = f"/{root}/camera/{side}/image"
        for start in range(0, len(steps), IMAGE_BLOCK):
            block = [i for i in range(start, min(start + IMAGE_BLOCK, len(steps))) if steps[i] >= 0]
            encoded = [run.encoded_image(cam, i) for i in block]
            rows = steps[block]
            media = [_MEDIA[e.format] for e in encoded if e.format in _MEDIA]
            if len(media) == len(encoded):
                rec.send_columns(path, indexes=columns.time_columns(k[rows], t[rows]),
                                 columns=rr.EncodedImage.columns(blob=[e.data for e in encoded],
                                                                 media_type=cast(list[str], media)))
            else:  # raw pixels (--images raw): no codec involved either
                for e, row in zip(encoded, rows, strict=False):
                    ch, model = _RAW.get(e.format, (None, None))
                    if ch is None or e.width is None or e.height is None:
                        raise BadInput(f"{run.path}: camera {cam!r} has images in an unsupported format {e.format!r}")
                    px = np.frombuffer(e.data, np.uint8)[: e.width * e.height * ch].reshape(e.height, e.width, ch)
                    rec.set_time(layout.STEP, sequence=int(k[row]))
                    rec.set_time(layout.SIM_TIME, duration=float(t[row]))
                    rec.log(path, rr.Image(px, color_model=cast(Any, model)))
            sent += len(block)
    return sent


@dataclass(frozen=True)
class RunStyle:
    """How a run of many is shown: its label, its colour, its values of the overlaid fields."""

    label: str
    color: palette.RGB
    fields: dict[str, np.ndarray]


def replay_run(rec: rr.RecordingStream, root: str, run, rc=None, style: RunStyle | None = None) -> dict:
    """One run under ``/<root>``.

    Args:
        rec: the recording.
        root: the run's entity root.
        run: the run (``RunLog``).
        rc: its recomputed series (None: none).
        style: how it is shown among many (None: as a run alone).

    Returns:
        Counts (steps, images) for the caller's message.
    """
    a = run.arrays
    k, t = np.asarray(a["iteration"], dtype=np.int64), np.asarray(a["sim_time"], dtype=float)
    meta = dict(run.metadata)
    view = run_view(root, run.law, meta)
    series = layout.series_for(run.law, root, a["s"].shape[1], view.cameras)
    s_star = np.asarray(a["s_star"][0], dtype=float)
    log_static(rec, root, run.law, meta, s_star, series)
    if style is not None:
        _send_style(rec, root, style, k, t)
    frames = run.frames
    columns.send_steps(rec, root, series, layout.array_getter(a), frames, view.image_sizes,
                       columns.TrailState(view.cameras), view.cameras, view.principal_points)
    if "e" in frames:
        columns.send_trajectory(rec, root, frames["e"][:, :3, 3], k, t)
    columns.send_events(rec, root, run.events, lambda x: int(np.searchsorted(t, x - 1e-9, side="left")))
    images = send_images(rec, root, run, k, t, view.cameras)
    if rc is not None:
        send_analysis(rec, root, rc, k, t)
    return {"steps": int(len(k)), "images": images}


def _send_style(rec: rr.RecordingStream, root: str, style: RunStyle, k: np.ndarray, t: np.ndarray) -> None:
    """The run's overlaid fields (a line each, named by the run, in its colour) and its trajectory
    and info in its colour and label."""
    for name, values in style.fields.items():
        path = overlay.overlay_path(root, name)
        rec.log(path, rr.SeriesLines(names=[style.label], colors=[style.color], widths=[2.0]), static=True)
        rec.send_columns(path, indexes=columns.time_columns(k, t), columns=rr.Scalars.columns(scalars=values))
    rec.log(f"/{root}/world/trajectory", rr.LineStrips3D.from_fields(radii=0.003, colors=style.color), static=True)
    rec.log(f"/{root}/label", rr.TextDocument(f"# {style.label}\n", media_type=rr.MediaType.MARKDOWN), static=True)


#: from this many runs on, the runs are named by their labels and overlaid
MANY = 3


def replay_runs(paths: list[Path], mode: str, *, save_path: Path | None = None, web_port: int | None = None,
                analysis: bool = True, overlay_fields: list[str] | None = None,
                labels: list[str] | None = None) -> Opened:
    """Replay runs (one or more MCAP logs) to a Rerun target.

    Args:
        paths: the run logs.
        mode: "save", "spawn" or "serve".
        save_path: the ``.rrd`` for "save" and the fallback of "spawn" without a display.
        web_port: the web viewer's port of "serve" (None: Rerun's default).
        analysis: add the series recomputed offline.
        overlay_fields: table columns to plot for every run in one view each (None: with
            :data:`MANY` runs or more, W_z, ``v_cmd.5``).
        labels: the runs' names (None: what differs between them).

    Returns:
        The opened target (flushed and disconnected; a "serve" server still runs).

    Raises:
        InvalidValue: ``("overlay", ...)`` for a field no run has.
    """
    paths = [Path(p) for p in paths]
    runs = [load_run(p) for p in paths]
    many = len(runs) >= MANY or bool(overlay_fields)
    styles: list[RunStyle | None] = [None] * len(runs)
    ov = None
    if many:
        from ..log.runs import configuration, order
        from ..log.runs import labels as run_labels

        configs = [configuration(r.metadata) for r in runs]
        if labels is None:
            labels = run_labels(configs, [p.stem for p in paths])
        if len(runs) >= MANY:  # in the order of what differs, as the report of many runs: the same colours
            by = order(configs)
            runs, paths, labels = [runs[i] for i in by], [paths[i] for i in by], [labels[i] for i in by]
        roots = overlay.label_roots(labels) if len(runs) >= MANY else layout.root_names(
            [r.law for r in runs], [p.stem for p in paths])
        ov, values, notes = overlay.overlay_fields(runs, roots, labels, overlay_fields or list(overlay.DEFAULT_FIELDS))
        for n in notes:
            note(n)
        ov.trajectories = [root for root, r in zip(roots, runs, strict=True) if "e" in r.frames]
        colors = palette.run_colors(len(runs))
        styles = [RunStyle(lab, c, {f: values[(root, f)] for f in ov.fields if (root, f) in values})
                  for root, lab, c in zip(roots, labels, colors, strict=True)]
    else:
        roots = layout.root_names([r.law for r in runs], [p.stem for p in paths])
    recs = [recompute_run(r) if analysis else None for r in runs]
    views = [run_view(root, r.law, dict(r.metadata), analysis=rc is not None, y_ranges=y_ranges(r, rc))
             for root, r, rc in zip(roots, runs, recs, strict=False)]
    opened = open_recording(mode, path=save_path, blueprint=make_blueprint(views, overlay=ov), web_port=web_port,
                            log_time=False)
    try:
        try:
            opened.rec.send_recording_name(" vs ".join(roots) if len(roots) < MANY else f"{len(roots)} runs")
            for root, run, rc, style in zip(roots, runs, recs, styles, strict=False):
                replay_run(opened.rec, root, run, rc, style)
            opened.rec.flush()
        finally:
            opened.rec.disconnect()
        opened.commit()
    except BaseException as exc:
        opened.discard()
        if opened.server is not None:  # serve: a failed or interrupted replay leaves no server behind
            opened.server.stop()
        if opened.mode == "save" and isinstance(exc, (RuntimeError, OSError)) and opened.path is not None:
            raise save_error(opened.path, exc) from None
        raise
    return opened
