"""Benchmark of ``vslog import``: speed and memory on a long recording.

    uv run python benchmarks/bench_ros_import.py [--pairs 1000 4000] [--json]

For each size, a rosbag2 (MCAP storage) of that many 640x480 JPEG frame pairs at 30 Hz with
camera infos, a twist and a joint state per pair is written with the ``rosbags`` writer (the
bags of ``tests/rosbag_fixtures.py``, the target moving on a circle), then imported by
``vslog import`` as a subprocess, with and without copying the frames into the log. Reported:
the bag size, the import's wall time, pairs per second, and the child's peak resident memory
(``getrusage`` ``ru_maxrss``): the import streams the bag, so the peak must not grow with it.
Target (any load: memory, not speed): the largest bag's peak over the smallest's
(``peak_rss_growth``, the larger of the two imports) <= 1.25; exit 1 when missed.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from targets import ANY_LOAD, Target, finish  # noqa: E402

from tests.rosbag_fixtures import topics_file, write_bag  # noqa: E402

LABELS = ("with_images", "no_images")
TARGETS: list[Target] = [("peak_rss_growth", "<=", 1.25, "peak memory of the largest bag's import over the "
                          "smallest's: the bag is streamed", ANY_LOAD)]


def circle(k: int) -> np.ndarray:
    a = 2 * np.pi * k / 300
    u, v = 60 * np.cos(a), 40 * np.sin(a)
    return np.array([u + 40, v, u - 40, v])


def peak_rss_mb(cmd: list[str]) -> tuple[float, float]:
    """Wall time (s) and peak RSS (MB) of a fresh subprocess (one per measurement)."""
    probe = ("import resource, subprocess, sys, time; t = time.perf_counter(); "
             "r = subprocess.run(sys.argv[1:]); dt = time.perf_counter() - t; "
             "print(dt, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024); sys.exit(r.returncode)")
    out = subprocess.run([sys.executable, "-c", probe, *cmd], capture_output=True, text=True, check=True)
    dt, rss = out.stdout.split()[-2:]
    return float(dt), float(rss)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, nargs="+", default=[1000, 4000])
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if len(args.pairs) < 2 or min(args.pairs) < 10:
        ap.error("--pairs takes two sizes or more, each >= 10")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.pairs:
            d = Path(tmp) / f"n{n}"
            d.mkdir()
            bag = d / "bag"
            write_bag(bag, n=n, track=circle)
            topics = topics_file(d / "topics.toml", {**{
                "left_image": "/stereo/left/image", "right_image": "/stereo/right/image",
                "left_camera_info": "/stereo/left/camera_info", "right_camera_info": "/stereo/right/camera_info",
                "twist": "/arm/twist_cmd", "joint_states": "/arm/joint_states"}})
            size = sum(p.stat().st_size for p in bag.iterdir()) / 1e6
            row = {"pairs": n, "bag_mb": round(size, 1)}
            for label, extra in zip(LABELS, ([], ["--no-images"]), strict=True):
                cmd = [sys.executable, "-m", "vslog", "import", str(bag), "--topics", str(topics),
                       "--out", str(d / label), *extra]
                dt, rss = peak_rss_mb(cmd)
                row[f"{label}_s"] = round(dt, 2)
                row[f"{label}_pairs_per_s"] = round(n / dt, 1)
                row[f"{label}_peak_rss_mb"] = round(rss, 1)
            rows.append(row)
    rows.sort(key=lambda r: r["pairs"])
    growth = max(rows[-1][f"{label}_peak_rss_mb"] / rows[0][f"{label}_peak_rss_mb"] for label in LABELS)
    res: dict = {"sizes": rows, "peak_rss_growth": growth}
    status = finish(res, TARGETS)
    if args.json:
        print(json.dumps(res, indent=2))
    else:
        for r in rows:
            print(r)
        print(f"peak RSS growth, {rows[-1]['pairs']} pairs over {rows[0]['pairs']}: {res['peak_rss_growth']:.2f}; "
              f"load average {res['load_average']}")
    return status


if __name__ == "__main__":
    sys.exit(main())
