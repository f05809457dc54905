"""Cost of the run log: what logging adds to the control loop, and how fast a run loads.

Targets (the log issue): logging a step with two JPEG images adds <= 3 ms to the loop;
loading the ``/servo/step`` data of a 10,000-step run runs at >= 50,000 steps/s.

The loop is timed with a stand-in for the simulation step, with and without logging, in two
flavours: ``sleep`` (the simulator runs in C without the GIL, like MuJoCo stepping and EGL
rendering) and ``cpu`` (it holds the GIL the whole time: the worst case for the writer
thread's Python parts).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from .reader import read_run
from .synthetic import synthetic_metadata, synthetic_run
from .writer import McapSink

LOG_TARGET_MS = 3.0
LOAD_TARGET_STEPS_S = 50_000.0


def _work(kind: str, ms: float) -> None:
    if kind == "sleep":
        time.sleep(ms / 1e3)
        return
    end = time.perf_counter() + ms / 1e3
    x = 0.0
    while time.perf_counter() < end:  # pure Python: holds the GIL
        for i in range(200):
            x += i * 1e-9


def _loop(pairs, sink: McapSink | None, kind: str, work_ms: float) -> tuple[np.ndarray, np.ndarray]:
    """Per-iteration wall times of (work + logging) and of the write_step call alone, ms."""
    loop, call = [], []
    for st, ob in pairs:
        t0 = time.perf_counter()
        _work(kind, work_ms)
        t1 = time.perf_counter()
        if sink is not None:
            sink.write_step(st, ob)
        t2 = time.perf_counter()
        loop.append(t2 - t0)
        call.append(t2 - t1)
    return np.array(loop) * 1e3, np.array(call) * 1e3


def bench_logging(n_steps: int = 300, *, work_ms: float = 15.0, width: int = 640, height: int = 480,
                  image_format: str = "jpeg", jpeg_quality: int = 90, kinds=("sleep", "cpu"),
                  directory: str | Path | None = None) -> dict:
    """Median ms added per step by logging two images per step, per workload kind."""
    pairs = list(synthetic_run(n_steps, with_images=image_format != "none", width=width, height=height))
    out: dict = {"n_steps": n_steps, "work_ms": work_ms, "image_size": [width, height],
                 "image_format": image_format, "jpeg_quality": jpeg_quality, "kinds": {}}
    with tempfile.TemporaryDirectory(dir=directory) as d:
        for kind in kinds:
            base, _ = _loop(pairs, None, kind, work_ms)
            sink = McapSink(Path(d) / f"{kind}.mcap", image_format=image_format, jpeg_quality=jpeg_quality)
            sink.begin(synthetic_metadata())
            loop, call = _loop(pairs, sink, kind, work_ms)
            t = time.perf_counter()
            sink.end({})
            end_ms = (time.perf_counter() - t) * 1e3
            st = sink.stats
            out["kinds"][kind] = {
                "loop_ms_median_without_log": float(np.median(base)),
                "loop_ms_median_with_log": float(np.median(loop)),
                "added_ms_median": float(np.median(loop) - np.median(base)),
                "write_step_ms_median": float(np.median(call)),
                "write_step_ms_p95": float(np.percentile(call, 95)),
                "image_encode_ms_mean": 1e3 * st.encode_s / max(st.images, 1),
                "image_kb_mean": st.image_bytes / max(st.images, 1) / 1e3,
                "end_ms": end_ms,
                "max_queue": st.max_queue,
            }
    worst = max(v["added_ms_median"] for v in out["kinds"].values())
    out["added_ms_median"] = worst
    out["target_ms"] = LOG_TARGET_MS
    out["ok"] = worst <= LOG_TARGET_MS
    return out


def bench_loading(n_steps: int = 10_000, *, image_every: int = 10, width: int = 640, height: int = 480,
                  repeats: int = 3, directory: str | Path | None = None) -> dict:
    """Steps/s of ``read_run`` (arrays of every ServoStep field) on an ``n_steps`` run that also
    holds camera frames (every ``image_every`` steps) and transforms."""
    with tempfile.TemporaryDirectory(dir=directory) as d:
        path = Path(d) / "load.mcap"
        sink = McapSink(path, image_every=image_every)
        sink.begin(synthetic_metadata())
        for st, ob in synthetic_run(n_steps, with_images=image_every > 0, width=width, height=height):
            sink.write_step(st, ob)
        sink.end({})
        times = []
        for _ in range(repeats):
            t = time.perf_counter()
            run = read_run(path)
            times.append(time.perf_counter() - t)
            assert run.n_steps == n_steps
        size = path.stat().st_size
    best, med = min(times), float(np.median(times))
    return {"n_steps": n_steps, "file_mb": size / 1e6, "load_s_median": med, "load_s_best": best,
            "steps_per_s": n_steps / med, "target_steps_per_s": LOAD_TARGET_STEPS_S,
            "ok": n_steps / med >= LOAD_TARGET_STEPS_S}


def bench_log(n_steps: int = 300, load_steps: int = 10_000, **kw) -> dict:
    """Both target numbers: ``{"log": bench_logging(...), "load": bench_loading(...)}``."""
    return {"log": bench_logging(n_steps, **kw), "load": bench_loading(load_steps)}
