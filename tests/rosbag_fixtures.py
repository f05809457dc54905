"""Runs with camera frames for the ROS bag tests: the kinematic backend's true projection painted
as a disc of the object's colour (the kinematic simulator renders nothing), and bags written
directly with the ``rosbags`` writer (not by vslog's exporter)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from vslog.step import Observation

#: the scene object's colour (sim/vslog_sim/robosuite/assets/scene.xml), inside vslog.vision.OBJECT_HSV
OBJECT_RGB = (255, 89, 0)
BACKGROUND_RGB = (128, 128, 128)


def paint_blob(s_uv: tuple[float, float], width: int = 640, height: int = 480, radius: float = 9.0) -> np.ndarray:
    """An RGB frame with a disc centred at the feature ``(u, v)`` (px from the image centre):
    the pixels whose centres lie within ``radius``; nothing when the disc would leave the image."""
    img = np.empty((height, width, 3), np.uint8)
    img[...] = BACKGROUND_RGB
    u, v = s_uv
    if not (np.isfinite(u) and np.isfinite(v)):
        return img
    # pixel centres in the vslog convention: u = col + 0.5 - W/2
    cu, cv = np.arange(width) + 0.5 - width / 2, np.arange(height) + 0.5 - height / 2
    inside = (cu[None, :] - u) ** 2 + (cv[:, None] - v) ** 2 <= radius**2
    img[inside] = OBJECT_RGB
    return img


class PaintingBackend:
    """A backend wrapper that adds camera frames painted at the true features of each step."""

    def __init__(self, inner, radius: float = 9.0) -> None:
        self.inner, self.radius = inner, radius
        self.name, self.dt = inner.name, inner.dt

    def _paint(self, obs: Observation) -> Observation:
        s = np.asarray(obs.s, dtype=float)
        rig = self.inner.scenario.true
        imgs = {c: paint_blob((s[2 * i], s[2 * i + 1]), cam.width, cam.height, self.radius)
                for i, (c, cam) in enumerate(zip("lr", rig.cameras, strict=True))}
        return replace(obs, images=imgs, _encoded={})

    def reset(self, seed: int) -> Observation:
        return self._paint(self.inner.reset(seed))

    def step(self, v):
        return self._paint(self.inner.step(v))

    def describe(self) -> dict:
        return self.inner.describe()

    def close(self) -> None:
        self.inner.close()


def painted_run(out: Path, law: str = "stacked_mono", positioning: int = 40, secondary: int = 30,
                scenario: str = "rough", image_format: str = "jpeg") -> Path:
    """A short kinematic run with painted frames logged to ``out/<law>.mcap``."""
    from vslog.log import McapSink
    from vslog.scenario import load_scenario
    from vslog_sim.experiment import ExperimentConfig, run_experiment
    from vslog_sim.kinematic import KinematicBackend

    sc = load_scenario(scenario)
    path = out / f"{law}.mcap"
    with McapSink(path, image_every=1, image_format=image_format) as sink:
        run_experiment(PaintingBackend(KinematicBackend(sc)), sc,
                       ExperimentConfig(law=law, positioning_steps=positioning, secondary_steps=secondary), [sink])
    return path
