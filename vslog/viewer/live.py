"""The live Rerun stream of a run: a :class:`vslog.sink.RunSink` that logs every step as it happens.

Steps are buffered and sent in blocks (every quarter of a second of wall time) with
``send_columns``. Camera images arrive raw (RGB arrays); they are JPEG-encoded on a worker thread (OpenCV
releases the GIL) so that the control loop pays only for a copy. The queue is bounded and
never drops: when the encoder falls behind the loop waits, and the ``.rrd`` is complete.
"""

from __future__ import annotations

import queue
import threading
import time
import uuid
from pathlib import Path

import numpy as np
import rerun as rr

from ..run_metadata import RunMetadata
from ..step import Observation, ServoStep, steps_to_arrays
from . import columns, layout
from .destination import WebServer, note
from .record import Opened, log_static, make_blueprint, open_recording, run_view, save_error

#: the MCAP log's default quality: the frame is then encoded once and shared by both sinks
JPEG_QUALITY = 90
#: camera frames streamed live: every 3rd (10 Hz at 30 Hz): the JPEG encoder competes with the
#: renderer for the cores, and every frame goes over the live stream's budget per iteration
#: (benchmarks/bench_viewer.py measures it, docs/benchmarks.md). The replay sends every logged frame.
LIVE_IMAGE_EVERY = 3
#: a block is sent when it holds MIN_BLOCK_STEPS steps and FLUSH_EVERY_S have passed since the
#: last: the viewer lags by about that much, and the cost is bounded per second, not per step
MIN_BLOCK_STEPS = 5
FLUSH_EVERY_S = 0.25
#: how long an aborted stream may take to close before its file is discarded anyway (s)
ABORT_WAIT_S = 5.0

#: streams whose close did not return within ABORT_WAIT_S (their file writer died)
_STUCK: list[threading.Thread] = []


def stuck_streams() -> bool:
    """Whether an aborted stream is still closing: Rerun then cannot shut down cleanly."""
    return any(t.is_alive() for t in _STUCK)


class _Session:
    """Laws streamed to one viewer (spawn/serve) by one process share a recording, so that they
    appear side by side on one timeline; each new law re-sends the blueprint with all of them."""

    def __init__(self) -> None:
        self.recording_id = str(uuid.uuid4())
        self.views: list = []
        self.server: WebServer | None = None


_SESSIONS: dict[str, _Session] = {}


class _ImageEncoder:
    """Encodes and logs camera frames off the loop's thread."""

    def __init__(self, rec: rr.RecordingStream, root: str, quality: int = JPEG_QUALITY) -> None:
        self._rec, self._root, self._quality = rec, root, int(quality)
        self._queue: queue.Queue = queue.Queue(maxsize=8)
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._work, name="vslog-rerun-jpeg", daemon=True)
        self._thread.start()

    def put(self, k: int, t: float, side: str, obs: Observation, camera: str) -> None:
        if self._error is not None:
            raise RuntimeError(f"Rerun image encoder failed: {self._error}") from self._error
        # no copy: backends never modify a returned frame, and obs.encoded_image shares the
        # JPEG bytes with the MCAP log's writer (one encoding per frame for both sinks)
        self._queue.put((k, t, side, obs, camera))

    def _work(self) -> None:
        while (item := self._queue.get()) is not None:
            k, t, side, obs, camera = item
            try:
                data = obs.encoded_image(camera, "jpeg", self._quality)
                # time is per thread in the SDK: set it here, for this frame
                self._rec.set_time(layout.STEP, sequence=k)
                self._rec.set_time(layout.SIM_TIME, duration=t)
                self._rec.log(f"/{self._root}/camera/{side}/image",
                              rr.EncodedImage(contents=data, media_type="image/jpeg"))
            except BaseException as exc:  # reported to the loop's thread at the next put/close
                self._error = exc

    def close(self) -> None:
        self._queue.put(None)
        self._thread.join()
        if self._error is not None:
            raise RuntimeError(f"Rerun image encoder failed: {self._error}") from self._error


class RerunSink:
    """Streams a run to Rerun as it happens. Make one with :func:`vslog.viewer.live_sink`."""

    def __init__(self, mode: str, law: str, *, path: Path | None = None, web_port: int | None = None,
                 detach_server: bool = True, image_every: int = LIVE_IMAGE_EVERY) -> None:
        if int(image_every) < 0:
            raise ValueError(f"image_every must be >= 0 (0: no images), got {image_every!r}")
        self.law = self.root = law
        self.image_every = int(image_every)
        self._mode, self._path, self._web_port, self._detach = mode, path, web_port, detach_server
        self.opened: Opened | None = None
        self._series = layout.series_for(law, law)
        self._trail = columns.TrailState()
        self._path_pts: list[np.ndarray] = []
        self._block: list[ServoStep] = []
        self._world: list[dict[str, np.ndarray]] = []
        self._t = 0.0
        self._last_flush = time.perf_counter()
        self._encoder: _ImageEncoder | None = None
        self._n = 0
        self._sizes: tuple[tuple[int, int], ...] = ((640, 480), (640, 480))
        self._cameras = layout.STEREO_CAMERAS
        self._pps: tuple = (None, None)

    @property
    def rec(self) -> rr.RecordingStream:
        assert self.opened is not None, "begin() first"
        return self.opened.rec

    def begin(self, metadata: RunMetadata) -> None:
        view = run_view(self.root, self.law, metadata)
        self._sizes, self._cameras, self._pps = view.image_sizes, view.cameras, view.principal_points
        self._trail = columns.TrailState(view.cameras)
        session = _SESSIONS.setdefault(self._mode, _Session()) if self._mode != "save" else None
        if session is not None:
            session.views = [v for v in session.views if v.root != self.root] + [view]
            views = session.views
        else:
            views = [view]
        self.opened = open_recording(self._mode, path=self._path, blueprint=make_blueprint(views),
                                     recording_id=session.recording_id if session else None,
                                     web_port=self._web_port, server=session.server if session else None,
                                     detach=self._detach)
        if session is not None and self.opened.mode == "serve" and session.server is None:
            assert self.opened.server is not None  # serve mode: open_recording started one
            session.server = self.opened.server
            pid = session.server.process.pid
            note(f"Rerun web viewer (live): {session.server.url} (server pid {pid} keeps serving after the run; "
                 f"stop it with: kill {pid})")
        if session is not None and len(views) > 1:
            # the viewer already holds the first law's blueprint: make the one with all laws active
            self.rec.send_blueprint(make_blueprint(views), make_active=True)
        s_star = np.asarray(metadata.get("config", {}).get("s_star", [np.nan] * 4), dtype=float)
        # one error norm per marker if k > 1
        self._series = layout.series_for(self.law, self.root, s_star.size, self._cameras)
        log_static(self.rec, self.root, self.law, metadata, s_star, self._series)

    def write_step(self, step: ServoStep, obs: Observation) -> None:
        # buffered, sent in blocks (see columns.py for why)
        self._block.append(step)
        self._world.append({n: np.array(T, dtype=float) for n, T in obs.world_T.items()})
        self._n = int(step.iteration) + 1
        self._t = float(step.sim_time)
        if obs.images is not None and self.image_every and step.iteration % self.image_every == 0:
            for side, _, frame in self._cameras:
                if frame in obs.images:
                    if self._encoder is None:
                        self._encoder = _ImageEncoder(self.rec, self.root)
                    self._encoder.put(int(step.iteration), float(step.sim_time), side, obs, frame)
        if len(self._block) >= MIN_BLOCK_STEPS and time.perf_counter() - self._last_flush >= FLUSH_EVERY_S:
            self._flush()

    def _flush(self, final: bool = False) -> None:
        self._last_flush = time.perf_counter()
        if not self._block:
            k = self._n - 1
            if final and self._path_pts and (k + 1) % columns.TRAJECTORY_EVERY:
                # the last block went out before the end: the trajectory's closing row is still due
                columns.send_trajectory(self.rec, self.root, np.asarray(self._path_pts), np.array([k]),
                                        np.array([self._t]), start=len(self._path_pts) - 1)
            return
        arrays = steps_to_arrays(self._block)
        frames = {name: np.stack([w[name] if name in w else np.full((4, 4), np.nan) for w in self._world])
                  for name in {n for w in self._world for n in w}}
        columns.send_steps(self.rec, self.root, self._series, layout.array_getter(arrays), frames, self._sizes,
                           self._trail, self._cameras, self._pps)
        if "e" in frames:
            start = len(self._path_pts)
            self._path_pts.extend(frames["e"][:, :3, 3])
            columns.send_trajectory(self.rec, self.root, np.asarray(self._path_pts), arrays["iteration"],
                                    arrays["sim_time"], start=start, final=final)
        self._block.clear()
        self._world.clear()

    def event(self, sim_time: float, level: str, message: str) -> None:
        # step = number of steps before this time: the step about to be taken (as the replay does)
        k = self._n - (1 if self._n and self._t >= sim_time else 0)
        columns.send_events(self.rec, self.root, [(sim_time, level, message)], lambda _t: k)

    def end(self, summary: dict) -> None:
        assert self.opened is not None, "begin() first"
        try:
            try:
                self._flush(final=True)
                if self._encoder is not None:
                    self._encoder.close()
                self.rec.flush()
            finally:
                self.rec.disconnect()
            self.opened.commit()  # a saved .rrd gets its name once whole
        except BaseException as exc:
            self.opened.discard()
            path = self.opened.path
            if self.opened.mode == "save" and path is not None and isinstance(exc, (RuntimeError, OSError)):
                raise save_error(path, exc) from None  # one line, e.g. a full disk
            raise
        if self.opened.mode == "save":
            note(f"Rerun recording of {self.law} written to {self.opened.path} "
                 f"(open it with: uv run rerun {self.opened.path})")

    def abort(self) -> None:
        """The run failed elsewhere: stop streaming; a saved .rrd being written is removed.

        Rerun's ``disconnect`` can block for ever once its file writer has failed (a full disk):
        it is given ``ABORT_WAIT_S`` on a daemon thread, and the file is discarded either way."""
        if self.opened is not None:
            closer = threading.Thread(target=self.rec.disconnect, name="rerun-abort", daemon=True)
            try:
                closer.start()
                closer.join(ABORT_WAIT_S)
                if closer.is_alive():
                    _STUCK.append(closer)
            finally:
                self.opened.discard()
