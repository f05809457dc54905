"""Benchmark of ``vslog replay`` on a long run, and of a plug-in law's cost per step.

    uv run python benchmarks/bench_replay.py [--steps 100000] [--repeats 3] [--json]

A kinematic stacked-mono run of ``--steps`` iterations is logged (its MCAP as ``vslog run``
writes it), then replayed with ``real_stereo`` and with the plug-in law of docs/laws.md
(``FILE.py:CLASS``) by ``vslog replay`` as a subprocess, ``--repeats`` times each, alternating:
the wall time of the whole command (interpreter start, reading the log, the law, writing the
replay) and the child's CPU time (user + system, which the machine's other load moves less).
Then the law's cost per step in the loop: ``vslog bench --backend kinematic`` with the built-in
``real_stereo`` and the plug-in, at the desired and at the current features (evaluated every
step), alternating, the median ``control`` stage of each and their ratio.
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

from targets import finish  # noqa: E402

CONTROL_STEPS = 900  # iterations of each `vslog bench` run that times the law's control stage
TARGETS = [("replay.real_stereo.wall_s", "<=", 5.0, "a 100,000-step replay in 5 s on two cores"),
           ("control.desired.ratio", "<=", 1.1, "a plug-in law costs no more per step than a built-in one"),
           ("control.current.ratio", "<=", 1.1, "the same, evaluated at every step")]


def timed(cmd: list[str]) -> tuple[float, float]:
    """Wall time and CPU time (user + system) of a fresh subprocess."""
    probe = ("import resource, subprocess, sys, time; t = time.perf_counter(); "
             "r = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL); dt = time.perf_counter() - t; "
             "u = resource.getrusage(resource.RUSAGE_CHILDREN); print(dt, u.ru_utime + u.ru_stime); "
             "sys.exit(r.returncode)")
    out = subprocess.run([sys.executable, "-c", probe, *cmd], capture_output=True, text=True, check=True)
    wall, cpu = out.stdout.split()[-2:]
    return float(wall), float(cpu)


def plugin_law(tmp: Path) -> str:
    m = re.search(r"Save this as `feature_stereo.py`:\n\n```python\n(.*?)```", (ROOT / "docs" / "laws.md").read_text(),
                  re.S)
    assert m is not None
    (tmp / "feature_stereo.py").write_text(m.group(1))
    return f"{tmp / 'feature_stereo.py'}:FeatureStereoLaw"


def bench_control(law: str, interaction: str) -> float:
    extra = ["--interaction", interaction] if interaction != "desired" else []
    out = subprocess.run([sys.executable, "-m", "vslog", "bench", "--backend", "kinematic", "--law", law,
                          "--steps", str(CONTROL_STEPS), "--json", *extra], capture_output=True, text=True, check=True)
    stages = json.loads(out.stdout)["stages"]["control"]  # per-iteration statistics of the stage
    return float(stages["median_ms"])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    from vslog.log import McapSink
    from vslog.scenario import load_scenario
    from vslog_sim import ExperimentConfig, KinematicBackend, run_experiment

    result: dict = {"steps": args.steps, "repeats": args.repeats, "control_steps": CONTROL_STEPS, "replay": {},
                    "control": {}}
    with tempfile.TemporaryDirectory(prefix="vslog-bench-replay-") as tmp_s:
        tmp = Path(tmp_s)
        sc = load_scenario("rough")
        source = tmp / "stacked_mono.mcap"
        with McapSink(source, background=False) as sink:
            cfg = ExperimentConfig(law="stacked_mono", secondary_steps=args.steps - 300)
            run_experiment(KinematicBackend(sc), sc, cfg, [sink], keep_steps=False)
        result["source_mb"] = round(source.stat().st_size / 1e6, 1)
        laws = {"real_stereo": "real_stereo", "plugin": plugin_law(tmp)}
        samples: dict[str, list[tuple[float, float]]] = {k: [] for k in laws}
        for i in range(args.repeats):
            for name, law in laws.items():
                cmd = [sys.executable, "-m", "vslog", "replay", str(source), "--law", law, "--out",
                       str(tmp / f"{name}{i}"), "--force"]
                samples[name].append(timed(cmd))
        for name, s in samples.items():
            result["replay"][name] = {"wall_s": round(statistics.median(w for w, _ in s), 2),
                                      "cpu_s": round(statistics.median(c for _, c in s), 2),
                                      "wall_all_s": [round(w, 2) for w, _ in s]}
        for interaction in ("desired", "current"):
            ms: dict[str, list[float]] = {"builtin": [], "plugin": []}
            for _ in range(args.repeats):
                ms["builtin"].append(bench_control("real_stereo", interaction))
                ms["plugin"].append(bench_control(laws["plugin"], interaction))
            b, p = statistics.median(ms["builtin"]), statistics.median(ms["plugin"])
            result["control"][interaction] = {"builtin_ms": round(b, 4), "plugin_ms": round(p, 4),
                                              "ratio": round(p / b, 3)}
    status = finish(result, TARGETS)
    print(json.dumps(result, indent=2) if args.json else result)
    return status


if __name__ == "__main__":
    sys.exit(main())
