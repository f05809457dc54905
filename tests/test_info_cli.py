"""``vslog info``: readable table and --json; truncated runs say so; bad files exit 2."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from vslog.cli import main
from vslog.log import McapSink
from vslog.log.synthetic import synthetic_metadata, synthetic_run

N = 40


@pytest.fixture(scope="module")
def run_path(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("info") / "real_stereo.mcap"
    sink = McapSink(path, image_every=4, flush_interval=0.2)
    sink.begin(synthetic_metadata())
    for st, ob in synthetic_run(N, with_images=True, width=96, height=64):
        sink.write_step(st, ob)
    sink.event(0.1, "info", "phase: positioning")
    sink.end({"steps": N})
    return path


def test_json(run_path: Path, capsys) -> None:
    assert main(["info", str(run_path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["steps"] == N and not info["truncated"]
    assert info["duration_s"] == pytest.approx((N - 1) / 30)
    topics = {t["topic"]: t for t in info["topics"]}
    assert topics["/servo/step"] == {"topic": "/servo/step", "schema": "vslog.ServoStep", "encoding": "protobuf",
                                     "messages": N}
    assert topics["/camera/left/image"]["messages"] == N // 4
    assert topics["/camera/left/image"]["schema"] == "foxglove.CompressedImage"
    assert topics["/events"]["messages"] == 1 and topics["/tf"]["schema"] == "foxglove.FrameTransforms"
    assert info["metadata"]["vslog.run"]["law"] == "real_stereo"
    assert info["metadata"]["vslog.summary"] == {"steps": N}
    integ = info["integrity"]
    assert integ["summary"] and integ["chunk_crcs"] == integ["data_crc"] == integ["summary_crc"] == "ok"


def test_table(run_path: Path, capsys) -> None:
    assert main(["info", str(run_path)]) == 0
    out = capsys.readouterr().out
    assert f"complete: {N} steps" in out
    for needle in ("/servo/step", "vslog.ServoStep", "/camera/right/calibration_true", "foxglove.CameraCalibration",
                   "real_stereo", "rough", "summary CRC ok"):
        assert needle in out, needle


def test_truncated(run_path: Path, tmp_path: Path, capsys) -> None:
    cut = tmp_path / "cut.mcap"
    data = run_path.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    assert main(["info", str(cut), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["truncated"] and 0 < info["steps"] < N and not info["integrity"]["summary"]
    assert main(["info", str(cut)]) == 0
    assert f"truncated: {info['steps']} steps readable" in capsys.readouterr().out


def test_several_runs_json_list(run_path: Path, capsys) -> None:
    assert main(["info", str(run_path), str(run_path), "--json"]) == 0
    assert [i["steps"] for i in json.loads(capsys.readouterr().out)] == [N, N]


def test_bad_file_exit_2(tmp_path: Path) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_text("nope")
    proc = subprocess.run([sys.executable, "-m", "vslog", "info", str(bad), "--json"], capture_output=True, text=True)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.strip().splitlines() == [f"vslog info: {bad}: not an MCAP file"]


def test_help() -> None:
    proc = subprocess.run([sys.executable, "-m", "vslog", "info", "--help"], capture_output=True, text=True)
    assert proc.returncode == 0 and "--json" in proc.stdout


def _backend_row(out: str) -> str:
    return next(line for line in out.splitlines() if line.strip().startswith("backend"))


def test_backend_row_names_the_simulator_of_either_backend(tmp_path: Path, capsys) -> None:
    """One key, ``backend.name``, for every backend: a kinematic run's, and the robosuite log of
    vslog 0.1 (which wrote ``backend.backend``: read under ``name``). The robosuite backend's own
    fresh log: tests/test_robosuite_backend.py."""
    from vslog.log import read_run
    from vslog.scenario import load_scenario
    from vslog_sim.experiment import ExperimentConfig, run_experiment
    from vslog_sim.kinematic import KinematicBackend

    kin = tmp_path / "kin.mcap"
    run_experiment(KinematicBackend(load_scenario("rough")), load_scenario("rough"),
                   ExperimentConfig(positioning_steps=3, secondary_steps=0), [McapSink(kin)])
    old = Path(__file__).parent / "data" / "v1_real_stereo.mcap"
    for path, name in ((kin, "kinematic"), (old, "robosuite")):
        assert read_run(path).metadata["backend"]["name"] == name
        assert "backend" not in read_run(path).metadata["backend"]
        assert main(["info", str(path)]) == 0
        row = _backend_row(capsys.readouterr().out)
        assert row.split()[:2] == ["backend", name] and "?" not in row, row
