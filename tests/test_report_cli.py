"""``vslog report`` through a real subprocess, on MCAP logs of real kinematic runs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from vslog.log import McapSink
from vslog.scenario import load_scenario
from vslog_sim.experiment import ExperimentConfig, run_experiment
from vslog_sim.kinematic import KinematicBackend

from .conftest import vslog as _vslog


def vslog(*args, cwd=None):
    """``vslog report ARGS``."""
    return _vslog("report", *args, cwd=cwd)


class _EditedMetadata:
    """A sink that logs a run with edited metadata (a log the analysis must not accept as is)."""

    def __init__(self, sink: McapSink, edit) -> None:
        self.sink, self.edit = sink, edit

    def begin(self, metadata: dict) -> None:
        metadata = json.loads(json.dumps(metadata, default=list))
        self.edit(metadata)
        self.sink.begin(metadata)

    def write_step(self, step, obs) -> None:
        self.sink.write_step(step, obs)

    def event(self, t, level, message) -> None:
        self.sink.event(t, level, message)

    def end(self, summary) -> None:
        self.sink.end(summary)


def _log(path: Path, law: str, edit=None, **options) -> Path:
    sc = load_scenario("rough")
    sink = McapSink(path, image_format="none")
    run_experiment(KinematicBackend(sc), sc, ExperimentConfig(law=law, **options),
                   [sink if edit is None else _EditedMetadata(sink, edit)])
    return path


@pytest.fixture(scope="module")
def logs(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("runs")
    out = {law: _log(d / f"{law}.mcap", law) for law in ("stacked_mono", "real_stereo")}
    out["short"] = _log(d / "short.mcap", "real_stereo", secondary_steps=30)
    out["unknown_law"] = _log(d / "unknown_law.mcap", "real_stereo", lambda m: m.update(law="visual_magic"),
                              secondary_steps=5)

    def other_fu(m):
        m["nominal_rig"]["left"]["fu"] = 310.0

    out["mismatch"] = _log(d / "mismatch.mcap", "stacked_mono", other_fu, secondary_steps=5)
    data = out["real_stereo"].read_bytes()
    cut = d / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    out["cut"] = cut
    junk = d / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    out["junk"] = junk
    return out


@pytest.mark.slow
def test_two_laws_full_report(logs, tmp_path) -> None:
    out = tmp_path / "rep"
    p = vslog(logs["stacked_mono"], logs["real_stereo"], "--out", out)
    assert p.returncode == 0, p.stderr
    md = (out / "report.md").read_text()
    assert "## Run stacked_mono\n" in md and "## Comparison" in md
    for name in ("fig03_features", "fig04_image_trajectories", "fig07_positioning_rotation", "fig10_secondary_rotation",
                 "singular_values", "twist_kernel"):
        assert f"figures/{name}.png" in md
        png = out / "figures" / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size < 200_000
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") >= 11 and "src='figures/" not in html  # self-contained
    j = json.loads((out / "report.json").read_text())
    assert [r["law"] for r in j] == ["stacked_mono", "real_stereo"]
    # the comparison puts stacked mono left, as in the paper, whatever the argument order
    p2 = vslog(logs["real_stereo"], logs["stacked_mono"], "--out", tmp_path / "rep2", "--no-figures")
    md2 = (tmp_path / "rep2" / "report.md").read_text()
    assert p2.returncode == 0 and md2.index("## Run stacked_mono") < md2.index("## Run real_stereo")


def test_json_one_and_several(logs) -> None:
    p = vslog(logs["short"], "--json")
    assert p.returncode == 0, p.stderr
    j = json.loads(p.stdout)
    assert isinstance(j, dict) and j["law"] == "real_stereo" and j["steps"] == 330
    for key in ("calibration", "rank", "kernel_vs_eq6_max_angle_deg", "phases", "depth", "agreement"):
        assert key in j
    assert j["agreement"]["ok"] and j["source"] == str(logs["short"])
    assert not (logs["short"].parent / "short_report").exists()  # --json alone writes nothing
    p = vslog(logs["short"], logs["short"], "--json")
    assert isinstance(json.loads(p.stdout), list)


def test_default_out_dir_and_no_overwrite(logs) -> None:
    out = logs["short"].parent / "short_report"
    p = vslog(logs["short"], "--no-figures")
    assert p.returncode == 0 and (out / "report.md").is_file()
    p = vslog(logs["short"], "--no-figures")
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "--force" in p.stderr
    assert vslog(logs["short"], "--no-figures", "--force").returncode == 0


def test_truncated_log_is_reported_as_truncated(logs) -> None:
    p = vslog(logs["cut"], "--json")
    assert p.returncode == 0, p.stderr
    j = json.loads(p.stdout)
    assert j["truncated"] is True and 0 < j["steps"] < 900
    assert any("TRUNCATED" in n for n in j["notes"]) and "truncated" in p.stderr


def test_disagreeing_model_exits_1_loudly(logs, tmp_path) -> None:
    p = vslog(logs["mismatch"], "--out", tmp_path / "m", "--no-figures")
    assert p.returncode == 1
    assert "WARNING" in p.stderr and "DISAGREE" in p.stderr
    assert "**WARNING:**" in (tmp_path / "m" / "report.md").read_text()


@pytest.mark.parametrize("which, message", [("missing", "no such file"), ("junk", "junk.mcap"),
                                            ("unknown_law", "the steps say law 'real_stereo', the run metadata "
                                                            "'visual_magic'")])
def test_bad_input_one_line_exit_2(logs, tmp_path, which, message) -> None:
    path = tmp_path / "nope.mcap" if which == "missing" else logs[which]
    p = vslog(path, "--json")
    assert p.returncode == 2
    assert p.stderr.count("\n") == 1 and message in p.stderr and "Traceback" not in p.stderr
    assert p.stdout == ""
