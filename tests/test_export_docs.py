"""The Python examples of docs/export.md run as written, on the default kinematic stacked-mono
run, and print what the document says."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from vslog.log import McapSink
from vslog.ros import export_bag

DOC = Path(__file__).resolve().parents[1] / "docs" / "export.md"


@pytest.fixture(scope="module")
def runs_dir(tmp_path_factory) -> Path:
    from vslog.scenario import load_scenario
    from vslog_sim.experiment import ExperimentConfig, run_experiment
    from vslog_sim.kinematic import KinematicBackend

    d = tmp_path_factory.mktemp("export_docs")
    sc = load_scenario("rough")
    with McapSink(d / "runs" / "stacked_mono.mcap") as sink:  # what `vslog run --backend kinematic` writes
        run_experiment(KinematicBackend(sc), sc, ExperimentConfig(law="stacked_mono"), [sink])
    export_bag(d / "runs" / "stacked_mono.mcap", d / "runs" / "stacked_mono_bag")
    return d


def _examples() -> list[str]:
    return re.findall(r"```python\n(.*?)```", DOC.read_text(), re.S)


def test_examples_run_as_written(runs_dir: Path, monkeypatch, capsys) -> None:
    monkeypatch.chdir(runs_dir)
    rosbags_example, pandas_example = _examples()
    exec(compile(rosbags_example, str(DOC), "exec"), {})
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 900 and abs(float(lines[-1].split()[1])) == pytest.approx(0.0662, abs=5e-4)
    exec(compile(pandas_example, str(DOC), "exec"), {})
    out = capsys.readouterr().out
    assert "900 steps, 600 in the secondary phase" in out
    wz = float(re.search(r"mean \|W_z\| in the secondary phase: ([0-9.]+) rad/s", out).group(1))
    assert f"{wz:.3f}" in DOC.read_text()  # the number the document quotes
