"""Synthetic steps and observations with the shapes of a real run, for the log's tests and
benchmarks (no simulator needed). The values are arbitrary but deterministic per seed."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator

import numpy as np

from vslog.run_metadata import RunMetadata
from vslog.step import BlobStats, Observation, Phase, ServoStep


def synthetic_image(t: float, width: int = 640, height: int = 480, seed: int = 0) -> np.ndarray:
    """A smooth RGB frame with a moving coloured blob and a little sensor noise (what a JPEG
    encoder sees in a rendered scene; pure noise would be unrealistically expensive)."""
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
    img = np.empty((height, width, 3), np.float32)
    img[..., 0] = 90 + 60 * xx / width
    img[..., 1] = 110 + 50 * yy / height
    img[..., 2] = 140
    cx, cy = width / 2 + 80 * np.cos(t), height / 2 + 50 * np.sin(t)
    blob = ((xx - cx) ** 2 / 40 ** 2 + (yy - cy) ** 2 / 25 ** 2) < 1
    img[blob] = (220, 40, 30)
    rng = np.random.default_rng(seed)
    img += rng.normal(0, 2.0, size=(height, width, 1)).astype(np.float32)
    return np.clip(img, 0, 255).astype(np.uint8)


def _pose(x: float, y: float, z: float, yaw: float = 0.0) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    T[:3, 3] = (x, y, z)
    return T


def synthetic_step(i: int, *, dt: float = 1 / 30, law: str = "real_stereo", dof: int = 7,
                   rng: np.random.Generator | None = None, rank: int | None = None,
                   images: dict[str, np.ndarray] | None = None) -> tuple[ServoStep, Observation]:
    """Step ``i`` of a synthetic run: real_stereo has W 3x6 (rank 3), stacked_mono W 4x6."""
    rng = rng or np.random.default_rng(i)
    t = i * dt
    m = 3 if law == "real_stereo" else 4
    r = m if rank is None else rank
    W = rng.normal(size=(m, 6))
    kernel = np.linalg.qr(rng.normal(size=(6, 6)))[0][:, : 6 - r]
    v = rng.normal(size=6)
    v_ker = kernel @ (kernel.T @ v)
    lost = i % 97 == 50
    blobs = (BlobStats.lost("missing") if lost else BlobStats(True, 40 + 0.1 * i, 1.0, 310.0, 0.6, 0.2),
             BlobStats(True, -40 - 0.1 * i, 2.0, 305.0, 0.61, 0.21))
    p = np.array([0.05, -0.03, 0.6]) + 0.001 * i
    step = ServoStep(
        iteration=i, sim_time=t, phase=Phase.POSITIONING if i < 300 else Phase.SECONDARY, law=law,
        valid=not lost, s=rng.normal(size=4), s_star=np.array([40.0, 0, -40, 0]), e1=rng.normal(size=m),
        z_hat=0.6 + 0.001 * i, z_true=0.6, blobs=blobs, v_cmd=v, v_meas=v + 1e-3, v_sec=np.zeros(6),
        L=rng.normal(size=(4, 6)), W=W, W_singular_values=np.sort(rng.random(min(m, 6)))[::-1], W_rank=r,
        W_kernel=kernel, v_ker=v_ker, v_range=v - v_ker, q=rng.normal(size=dof), qdot=rng.normal(size=dof),
        p_e_true=p)
    world_e = _pose(0.5 + 0.01 * np.sin(t), 0.0, 0.8, yaw=0.1 * t)
    world_T = {"base": np.eye(4), "flange": world_e @ _pose(0, 0, -0.05), "e": world_e,
               "l": world_e @ _pose(-0.059, 0, 0), "r": world_e @ _pose(0.059, 0.004, 0, yaw=0.01),
               "object": world_e @ _pose(*p)}
    obs = Observation(sim_time=t, s=step.s, blobs=blobs, p_e_true=p, v_meas=step.v_meas, q=step.q,
                      qdot=step.qdot, world_T=world_T, images=images)
    return step, obs


def synthetic_run(n: int, *, law: str = "real_stereo", with_images: bool = False, width: int = 640,
                  height: int = 480, seed: int = 0) -> Iterator[tuple[ServoStep, Observation]]:
    """``n`` synthetic (step, observation) pairs; frames are rendered once and reused (cheap)."""
    rng = np.random.default_rng(seed)
    frames = None
    if with_images:
        frames = [{"l": synthetic_image(k, width, height, seed), "r": synthetic_image(k + 0.3, width, height, seed + 1)}
                  for k in range(4)]
    for i in range(n):
        yield synthetic_step(i, law=law, rng=rng, images=frames[i % 4] if frames else None)


def synthetic_metadata(law: str = "real_stereo") -> RunMetadata:
    """Run metadata shaped like the runner's (rigs as ``StereoRig.to_dict()``)."""
    from vslog.model import StereoRig

    nominal = StereoRig(300.0, 450.0, 0.118)
    true = StereoRig.perturbed(nominal, right_offset_m=(0, 0.004, 0), right_rotation_deg=(0.5, 0, 0),
                               left_f=(306, 441), right_f=(297, 456))
    return {"law": law, "seed": 0, "backend": {"name": "synthetic"}, "scenario": {"name": "rough"},
            "nominal_rig": nominal.to_dict(), "true_rig": true.to_dict(),
            "config": {"lambda": 1.0, "gamma": 0.2, "dt": 1 / 30, "s_star": [40, 0, -40, 0]},
            "command_line": ["vslog", "run", "--law", law], "vslog_version": "test"}


def write_synthetic_log(path: str | os.PathLike, n: int, *, metadata: RunMetadata | None = None,
                        law: str = "real_stereo",
                        edit: Callable[[ServoStep], None] | None = None) -> str | os.PathLike:
    """A closed run log of ``n`` synthetic steps at ``path`` (metadata: :func:`synthetic_metadata`
    unless given); ``edit(step)``, if given, may change each step before it is written."""
    from .writer import McapSink

    sink = McapSink(path)
    sink.begin(synthetic_metadata(law) if metadata is None else metadata)
    for step, obs in synthetic_run(n, law=law):
        if edit is not None:
            edit(step)
        sink.write_step(step, obs)
    sink.end({"steps": n})
    return path
