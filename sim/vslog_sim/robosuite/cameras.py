"""The two true cameras, rendered and measured concurrently: one thread, one GL context each.

An EGL context is current in at most one thread at a time, so each camera's thread creates its
own ``mujoco.Renderer`` (context, framebuffer) and keeps it current for its whole life; it is
also closed there. MuJoCo's bindings release the GIL while rendering and reading pixels, and
OpenCV while segmenting, so the left camera's render and blob vision run alongside the right's.

Both threads only *read* ``MjData`` (``mjv_updateScene``), and only while the control thread
waits for them: the frames and blobs of step k are those of the state after step k's physics,
exactly as a serial render would give (the same renderer settings give the same pixels).
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable
from typing import NamedTuple

import mujoco
import numpy as np

from vslog.step import BlobStats

from .floor import make_renderer, visual_geoms_only


class CameraFrame(NamedTuple):
    image: np.ndarray  # RGB uint8 (H, W, 3), top row first
    blob: BlobStats | None  # None when no detector was asked for
    render_ms: float
    vision_ms: float


class _CameraThread:
    """One camera: a thread owning a renderer, serving one request at a time."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, camera: int, width: int, height: int,
                 option: mujoco.MjvOption, name: str) -> None:
        self._requests: queue.SimpleQueue = queue.SimpleQueue()
        self._replies: queue.SimpleQueue = queue.SimpleQueue()
        self._args = (model, data, camera, width, height, option)
        self._thread = threading.Thread(target=self._serve, name=name, daemon=True)
        self._thread.start()
        ready = self._replies.get()  # the renderer is made on the thread: errors surface here
        if isinstance(ready, BaseException):
            raise ready

    def _serve(self) -> None:
        model, data, camera, width, height, option = self._args
        try:
            renderer = make_renderer(model, width, height)
        except BaseException as exc:  # noqa: BLE001 (handed to the constructor's thread)
            self._replies.put(exc)
            return
        self._replies.put(None)
        try:
            while (detector := self._requests.get()) is not StopIteration:
                try:
                    t0 = time.perf_counter()
                    renderer.update_scene(data, camera=camera, scene_option=option)
                    image = renderer.render()
                    t1 = time.perf_counter()
                    blob = detector(image) if detector is not None else None
                    t2 = time.perf_counter()
                    self._replies.put(CameraFrame(image, blob, (t1 - t0) * 1e3, (t2 - t1) * 1e3))
                except BaseException as exc:  # noqa: BLE001
                    self._replies.put(exc)
        finally:
            renderer.close()  # on the thread whose context it is

    def request(self, detector: Callable[[np.ndarray], BlobStats] | None) -> None:
        self._requests.put(detector)

    def reply(self) -> CameraFrame | BaseException:
        return self._replies.get()

    def close(self) -> None:
        if self._thread.is_alive():
            self._requests.put(StopIteration)
            self._thread.join()


class StereoCameras:
    """Render both cameras (and run a detector on each frame) at the current state of the model's data."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, cameras: dict[str, int], width: int,
                 height: int, *, concurrent: bool = True) -> None:
        """One render thread per camera.

        Args:
            model: the MuJoCo model.
            data: its data, whose current state is rendered.
            cameras: side -> MuJoCo camera id, in the order the frames are returned.
            width: the images' width, px.
            height: the images' height, px.
            concurrent: False renders one camera after the other (the same threads and contexts:
                for measuring what the overlap gains).
        """
        self.concurrent = bool(concurrent)
        option = visual_geoms_only()
        self._threads: dict[str, _CameraThread] = {}
        try:
            for side, cam in cameras.items():
                self._threads[side] = _CameraThread(model, data, cam, width, height, option, f"camera-{side}")
        except BaseException:
            self.close()
            raise

    def capture(self, detector: Callable[[np.ndarray], BlobStats] | None = None) -> dict[str, CameraFrame]:
        """Every camera's frame (and blob) of the current state; returns when all are done."""
        if self.concurrent:
            for t in self._threads.values():
                t.request(detector)
            frames = {side: t.reply() for side, t in self._threads.items()}  # every reply: none left queued
        else:
            frames = {}
            for side, t in self._threads.items():
                t.request(detector)
                frames[side] = t.reply()
        for f in frames.values():
            if isinstance(f, BaseException):
                raise f
        return frames  # type: ignore[return-value]

    def close(self) -> None:
        for t in self._threads.values():
            t.close()
        self._threads = {}
