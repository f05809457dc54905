"""The Python examples of docs/export.md run as written, on the default kinematic stacked-mono
run and on the document's sweep (made by the runner's own code, its logs kept), and print what the
document says."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from vslog.log import McapSink
from vslog.ros import export_bag

from .sweep_fixtures import make_sweep_dir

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
    rosbags_example, pandas_example, _ = _examples()
    exec(compile(rosbags_example, str(DOC), "exec"), {})
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 900 and abs(float(lines[-1].split()[1])) == pytest.approx(0.0662, abs=5e-4)
    exec(compile(pandas_example, str(DOC), "exec"), {})
    out = capsys.readouterr().out
    assert "900 steps, 600 in the secondary phase" in out
    wz = float(re.search(r"mean \|W_z\| in the secondary phase: ([0-9.]+) rad/s", out).group(1))
    assert f"{wz:.3f}" in DOC.read_text()  # the number the document quotes


@pytest.mark.slow
def test_the_many_runs_example_runs_on_the_documents_sweep(tmp_path, monkeypatch, capsys) -> None:
    text = DOC.read_text()
    sweep = re.search(r"Save this as `tilt.toml`:\n\n```toml\n(.*?)```", text, re.S).group(1)
    make_sweep_dir(sweep, tmp_path / "sweeps" / "tilt", keep_logs=True)
    monkeypatch.chdir(tmp_path)
    exec(compile(_examples()[2], str(DOC), "exec"), {})
    out = capsys.readouterr().out
    assert "4 runs; they differ in ['run.seed', 'scenario.true.right.rotation_offset_deg[0]']" in out
    assert out.index("4 runs") < out.index("logged_W_z")
    rows = [line.split() for line in out.splitlines()[3:]]
    assert [float(r[0]) for r in rows] == [-1.0, -0.5, -0.25, 0.0]
    for _tilt, logged, report in rows:
        assert logged == report  # the controller's W_z and the recomputed report agree to 4 digits
    quoted = re.search(r"the same, (.*?) rad/s for tilts", text, re.S).group(1).replace("\n", " ")
    assert [float(r[1]) for r in rows[::-1]] == [float(x) for x in re.split(r",? and |, ", quoted)]
