"""Memory of a long run and of its report: RSS against iteration, and the report's peak.

    uv run python benchmarks/bench_memory.py [--steps 108000] [--image-every 10] [--out DIR] [--json]

Runs the robosuite experiment as ``vslog run`` does (the same ``run_laws``: one law, MCAP log,
JPEG frames every ``--image-every`` iterations), sampling the process's resident set size every
500 iterations (a sink reading ``/proc/self/statm``), then ``vslog report`` on the log as a
subprocess: its wall time and peak RSS (``getrusage`` of the child). The default is one hour of
simulated time (108,000 iterations at 30 Hz), 20-40 minutes of wall time on 2 cores.

Writes ``DIR/memory.json`` (the samples, the numbers) and ``DIR/memory.png`` (the curve).
Targets: run RSS <= 600 MB throughout; report <= 1.5 GB and <= 60 s.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

from targets import ANY_LOAD, Target, finish

TARGETS: list[Target] = [
    ("run_rss_max_mb", "<=", 600.0, "RSS of vslog run, throughout", ANY_LOAD),
    ("report_rss_max_mb", "<=", 1500.0, "peak RSS of vslog report on the log", ANY_LOAD),
    ("report_s", "<=", 60.0, "wall time of vslog report on the log"),
]
RSS_TARGET_MB = 600.0
SAMPLE_EVERY = 500


def rss_mb() -> float:
    """Resident set size of this process (MB), from ``/proc/self/statm``."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


class RssSampler:
    """A run sink that records ``(iteration, RSS MB, wall s)`` every ``every`` steps."""

    def __init__(self, every: int = SAMPLE_EVERY) -> None:
        self.every = every
        self.samples: list[tuple[int, float, float]] = []
        self._t0 = time.perf_counter()

    def begin(self, metadata: dict) -> None:
        self.samples.append((0, rss_mb(), time.perf_counter() - self._t0))

    def write_step(self, step, obs) -> None:
        if (step.iteration + 1) % self.every == 0:
            self.samples.append((step.iteration + 1, rss_mb(), time.perf_counter() - self._t0))

    def event(self, sim_time: float, level: str, message: str) -> None:
        pass

    def end(self, summary: dict) -> None:
        self.samples.append((summary.get("steps", 0), rss_mb(), time.perf_counter() - self._t0))


def run_long(out: Path, steps: int, image_every: int) -> dict:
    from vslog.cli._console import make_console
    from vslog.cli._run_laws import run_laws
    from vslog.scenario import load_scenario
    from vslog_sim.experiment import ExperimentConfig

    sc = load_scenario("rough")
    cfg = ExperimentConfig(law="real_stereo", positioning_steps=min(300, steps), secondary_steps=max(steps - 300, 0))
    ns = argparse.Namespace(backend="robosuite", no_progress=True, force=True, images="jpeg",
                            image_every=image_every, jpeg_quality=90, feature_noise=0.0)
    sampler = RssSampler()
    path = out / f"{cfg.law}.mcap"
    t0 = time.perf_counter()
    with open(os.devnull, "w") as devnull:
        (result,) = run_laws(ns, sc, [cfg], {cfg.law: path}, make_console(file=devnull),
                             extra_sinks=lambda c: [sampler])
    wall = time.perf_counter() - t0
    rss = [r for _, r, _ in sampler.samples]
    return {"steps": result.summary["steps"], "image_every": image_every, "wall_s": wall,
            "real_time_factor": float(result.summary["real_time_factor"]), "log_mb": path.stat().st_size / 1e6,
            "run_rss_max_mb": max(rss), "run_rss_first_mb": rss[0], "samples": sampler.samples, "log": str(path)}


def run_report(log: Path, out: Path) -> dict:
    t0 = time.perf_counter()
    cmd = [sys.executable, "-c", "import sys; from vslog.cli import main; sys.exit(main())",
           "report", str(log), "--out", str(out / "report"), "--force"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode not in (0, 1):  # 1: a paper check failed, the report is still written
        raise RuntimeError(f"vslog report failed ({proc.returncode}): {proc.stderr.strip()[-500:]}")
    peak_kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss  # Linux: kB
    return {"report_s": wall, "report_rss_max_mb": peak_kb * 1024 / 1e6}


def plot(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    it = [s[0] for s in result["samples"]]
    rss = [s[1] for s in result["samples"]]
    fig, ax = plt.subplots(figsize=(7, 3.2), dpi=110)
    ax.plot(it, rss, lw=1.5, label="vslog run (robosuite, JPEG every 10th frame)")
    ax.axhline(RSS_TARGET_MB, color="tab:red", ls="--", lw=1, label="target 600 MB")
    if "report_rss_max_mb" in result:
        ax.axhline(result["report_rss_max_mb"], color="tab:green", ls=":", lw=1,
                   label=f"vslog report peak ({result['report_rss_max_mb']:.0f} MB, {result['report_s']:.0f} s)")
    ax.set_xlabel("iteration")
    ax.set_ylabel("RSS (MB)")
    ax.set_ylim(0, max(700.0, 1.1 * max(rss), 1.1 * result.get("report_rss_max_mb", 0.0)))
    ax.set_title(f"Memory of a {result['steps']:,}-iteration run ({result['steps'] / 30 / 60:.0f} min simulated)")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=108_000, help="iterations (default 108000: one simulated hour)")
    ap.add_argument("--image-every", type=int, default=10, help="log every Nth camera frame (default 10)")
    ap.add_argument("--out", type=Path, default=Path("bench-memory"), help="directory for the log, JSON, figure")
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    args = ap.parse_args(argv)
    if args.steps < 1 or args.image_every < 1:
        print("bench_memory: --steps and --image-every must be >= 1", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    result = run_long(args.out, args.steps, args.image_every)
    result.update(run_report(Path(result["log"]), args.out))
    code = finish(result, TARGETS)
    (args.out / "memory.json").write_text(json.dumps(result, indent=1))
    plot(result, args.out / "memory.png")
    if args.json:
        print(json.dumps({k: v for k, v in result.items() if k != "samples"}, indent=2))
    else:
        print(f"run: {result['steps']} iterations, {result['wall_s']:.0f} s, "
              f"RSS max {result['run_rss_max_mb']:.0f} MB; report: {result['report_s']:.1f} s, "
              f"peak RSS {result['report_rss_max_mb']:.0f} MB")
    return code


if __name__ == "__main__":
    sys.exit(main())
