"""Opening a recording for a target, and what every run logs once (static): camera models,
the desired point, series styles, run info. Shared by the live sink and the replay."""

from __future__ import annotations

import json
import os
import uuid
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr

from ..model import Rig
from ..outputs import temporary_name
from . import layout
from .blueprint import RunView, make_blueprint
from .destination import DEFAULT_GRPC_PORT, HOST, WebServer, display_problem, note, spawn_viewer

APPLICATION_ID = "vslog"

CENTROID = (230, 40, 40)
DESIRED = (40, 200, 60)
TRAIL = (255, 170, 0)
SIDE_COLOR = {"left": (60, 120, 255), "right": (255, 120, 40)}
#: the cameras of a rig of N cameras, in order (a stereo rig's keep SIDE_COLOR)
CAMERA_COLORS = ((60, 120, 255), (255, 120, 40), (40, 180, 80), (170, 60, 200))


@dataclass
class Opened:
    """A recording stream connected to its target."""

    rec: rr.RecordingStream
    mode: str  # what it actually went to: "spawn", "save" (also the spawn fallback) or "serve"
    path: Path | None = None  # the .rrd written
    server: WebServer | None = None
    writing: Path | None = None  # save: the temporary file being written, renamed to ``path`` by commit()
    viewer_pid: int | None = None  # spawn: the viewer this started (None: an already running one)

    def commit(self) -> None:
        """Save: rename the finished recording into place (after flush and disconnect)."""
        if self.writing is not None and self.path is not None:
            os.replace(self.writing, self.path)
            self.writing = None

    def discard(self) -> None:
        """Save: remove the unfinished recording (a failed or interrupted write)."""
        if self.writing is not None:
            self.writing.unlink(missing_ok=True)
            self.writing = None


def save_error(path: Path, exc: BaseException):
    """The one-line BadInput of a failed ``.rrd`` write. Rerun's file writer reports a full disk
    as a RuntimeError without an errno ("Failed to encode LogMsg", "File-writer thread shut down
    prematurely"): a directory with almost no space left is taken to be the cause."""
    import shutil

    from ..errors import BadInput
    from ..outputs import os_error_in, write_error

    if os_error_in(exc) is not None:
        return write_error(path, exc)
    try:
        full = shutil.disk_usage(path.parent).free < (1 << 20)
    except OSError:
        full = False
    if full:
        return BadInput(f"{path}: no space left on device")
    return BadInput(f"cannot write {path}: {exc}")


def open_recording(mode: str, *, path: Path | None, blueprint, recording_id: str | None = None,
                   web_port: int | None = None, server: WebServer | None = None, detach: bool = False,
                   log_time: bool = True) -> Opened:
    """A recording stream to a target, with a default blueprint.

    Args:
        mode: "save", "spawn" (without a display it falls back to saving ``path``, and says
            where) or "serve" (a web viewer on 127.0.0.1).
        path: the ``.rrd`` of "save" and of the fallback of "spawn".
        blueprint: the recording's default blueprint.
        recording_id: the recording's id (None: a new one).
        web_port: the web viewer's port of "serve" (None: Rerun's default).
        server: an already running web viewer, for "serve" (None: one is started).
        detach: a started web viewer outlives this process.
        log_time: stamp rows with the wall clock (meaningless on replay).

    Raises:
        ValueError: an unknown mode, or no ``path`` to save to.
    """
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id or str(uuid.uuid4()))
    rec.set_log_time_enabled(log_time)
    if mode == "spawn" and (problem := display_problem()) is not None:
        if path is None:
            raise ValueError("spawn without a display needs a path to fall back to")
        note(f"{problem}: no window for the Rerun viewer, saving to {path} instead "
             f"(open it later with: uv run rerun {path})")
        mode = "save"
    if mode == "save":
        if path is None:
            raise ValueError("save needs a path")
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        writing = temporary_name(path)  # renamed to path by Opened.commit(): never a half-written .rrd
        rec.save(writing, default_blueprint=blueprint)
        return Opened(rec, "save", path=path, writing=writing)
    if mode == "spawn":
        viewer = spawn_viewer(DEFAULT_GRPC_PORT)  # its gRPC server on 127.0.0.1 only
        rec.connect_grpc(f"rerun+http://{HOST}:{DEFAULT_GRPC_PORT}/proxy", default_blueprint=blueprint)
        return Opened(rec, "spawn", viewer_pid=viewer.pid if viewer is not None else None)
    if mode == "serve":
        server = server or WebServer.start(web_port, detach=detach)
        rec.connect_grpc(server.grpc_url, default_blueprint=blueprint)
        return Opened(rec, "serve", server=server)
    raise ValueError(f"unknown Rerun target {mode!r}")


def _transform(T: np.ndarray) -> rr.Transform3D:
    return rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3])


def log_static(rec: rr.RecordingStream, root: str, law: str, metadata: Mapping[str, Any], s_star: np.ndarray,
               series: tuple[layout.Series, ...]) -> None:
    """Everything of a run that does not change with time."""
    rec.log(f"/{root}/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log(f"/{root}/world/rig", rr.TransformAxes3D(0.08), static=True)
    true_rig = Rig.from_dict(metadata["true_rig"]) if "true_rig" in metadata else None
    rig_d = metadata.get("true_rig") or metadata.get("nominal_rig")
    cams = layout.cameras_of(Rig.from_dict(rig_d) if isinstance(rig_d, dict) else None)
    per = 2 * len(cams)
    for (side, i, _), cam in zip(cams, true_rig.cameras if true_rig else (None,) * len(cams), strict=False):
        color = SIDE_COLOR.get(side, CAMERA_COLORS[i % len(CAMERA_COLORS)])
        pp: tuple[float | None, float | None] = (None, None)
        if cam is not None:
            # the frustum shows the *true* camera (what the simulator rendered), not the nominal one
            rec.log(f"/{root}/world/rig/{side}", _transform(cam.e_T_c),
                    rr.Pinhole(focal_length=[cam.fu, cam.fv], principal_point=[float(cam.cx), float(cam.cy)],  # type: ignore[arg-type]
                               width=cam.width, height=cam.height, image_plane_distance=0.08,
                               color=color), static=True)
            w, h = cam.width, cam.height
            pp = (cam.cx, cam.cy)
        else:
            w, h = 640, 480
        star = s_star.reshape(-1, per)[:, 2 * i:2 * i + 2]  # every marker's desired point
        rec.log(f"/{root}/camera/{side}/desired",
                rr.Points2D(layout.pixel_coords(star, w, h, *pp), radii=5.0, colors=DESIRED,
                            labels="s*" if len(star) == 1 else [f"s{q}*" for q in range(len(star))],
                            draw_order=40.0), static=True)
        # styles once, static: the per-step rows carry positions only. Negative radii are UI
        # points: the image-plane view zooms onto trajectories a few tens of pixels long
        rec.log(f"/{root}/image_plane/{side}", rr.Points2D.from_fields(radii=-1.5, colors=color), static=True)
        rec.log(f"/{root}/camera/{side}/centroid", rr.Points2D.from_fields(radii=4.0, colors=CENTROID,
                                                                           draw_order=50.0), static=True)
        rec.log(f"/{root}/camera/{side}/trail", rr.LineStrips2D.from_fields(radii=1.0, colors=TRAIL,
                                                                            draw_order=45.0), static=True)
    rec.log(f"/{root}/image_plane/desired", rr.Points2D(s_star.reshape(-1, 2), radii=-5.0, colors=DESIRED),
            static=True)
    rec.log(f"/{root}/world/trajectory", rr.LineStrips3D.from_fields(radii=0.003, colors=TRAIL), static=True)
    markers = (metadata.get("target") or {}).get("markers")
    if markers:  # a k-point target: its markers in the object frame, in their colours
        rec.log(f"/{root}/world/object", rr.Points3D([m["position_m"] for m in markers], radii=0.012,
                                                     colors=[[int(255 * c) for c in m["rgb"]] for m in markers],
                                                     labels=[m["name"] for m in markers]), static=True)
    else:
        rec.log(f"/{root}/world/object", rr.Points3D([[0.0, 0.0, 0.0]], radii=0.02, colors=(220, 30, 30),
                                                     labels="object"), static=True)
    for s in series:  # every line its signal's colour and name (palette), the same in every run
        rec.log(f"/{root}/series/{s.path}", rr.SeriesLines(names=list(s.names), colors=s.line_colors(),
                                                            widths=list(s.widths) if s.widths else None),
                static=True)
    info = {k: metadata.get(k) for k in ("law", "seed", "vslog_version", "backend", "controller")}
    scen = metadata.get("scenario", {})
    text = (f"# {root}\n\nlaw **{law}**, scenario **{scen.get('name', '?')}**, seed {metadata.get('seed')}\n\n"
            f"```json\n{json.dumps(info, indent=1, default=str)}\n```\n")
    imported = metadata.get("imported")
    if isinstance(imported, dict):  # a recording (vslog import): say what it cannot show
        fr = imported.get("frames", {})
        kept = (f"{fr.get('pairs_used')} frame pairs ({fr.get('left_dropped')} left, {fr.get('right_dropped')} "
                "right frames unpaired)" if "cameras" not in fr else
                f"{fr.get('sets_used')} frame sets ("
                + ", ".join(f"{c.get('dropped')} {name}" for name, c in fr["cameras"].items()) + " frames unmatched)")
        text += (f"\nimported from `{imported.get('source_bag')}`: {kept}\n\n"
                 "**ground truth: not available** (no true depth, no true pose, no world frames)\n")
    rec.log(f"/{root}/info", rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN), static=True)


def run_view(root: str, law: str, metadata: Mapping[str, Any], analysis: bool = False,
             y_ranges: dict[str, tuple[float, float]] | None = None) -> RunView:
    """The blueprint's view of a run, with the true cameras' image sizes.

    Args:
        root: the run's entity root.
        law: the run's law.
        metadata: the run metadata (its rigs).
        analysis: the run has recomputed series.
        y_ranges: series path -> range, from the data (a replay); they add to the fixed ranges
            (ranks).
    """
    sizes: tuple[tuple[int, int], ...] = ((640, 480), (640, 480))
    pps: tuple[tuple[float, float] | None, ...] = (None, None)
    rig_d = metadata.get("true_rig") or metadata.get("nominal_rig")  # a recording has no true rig
    rig = Rig.from_dict(rig_d) if isinstance(rig_d, dict) else None
    if rig is not None:
        sizes = tuple((c.width, c.height) for c in rig.cameras)
        pps = tuple((float(c.cx), float(c.cy)) for c in rig.cameras)  # type: ignore[arg-type]
    fixed = {s.path: s.fixed_range for s in layout.series_for(law, root) if s.fixed_range is not None}
    fixed["analysis/rank"] = layout.RANK_RANGE
    return RunView(root=root, law=law, image_sizes=sizes, analysis=analysis, y_ranges={**fixed, **(y_ranges or {})},
                   cameras=layout.cameras_of(rig), principal_points=pps)


__all__ = ["Opened", "open_recording", "log_static", "run_view", "make_blueprint"]
