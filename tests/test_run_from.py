"""``vslog run --from RUN.mcap``: a logged run made again from its own metadata, options given on
the command line overriding it; logs that cannot be repeated refused in one line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from vslog.log import McapSink, read_run
from vslog.scenario import load_scenario
from vslog_sim import ExperimentConfig, KinematicBackend, run_experiment

from .conftest import one_line_exit_2, vslog


def _exact(base: Path, cand: Path) -> dict:
    out = vslog("compare", base, cand, "--exact", "--json")
    assert out.returncode in (0, 1), out.stderr
    return json.loads(out.stdout)


@pytest.fixture(scope="module")
def square(tmp_path_factory) -> Path:
    """A four-marker run at the current features with a rough calibration's file and a seed."""
    d = tmp_path_factory.mktemp("from")
    (d / "mine.toml").write_text((Path(__file__).resolve().parents[1] / "vslog" / "data" / "scenarios" /
                                  "rough.toml").read_text().replace('name = "rough"', 'name = "mine"'))
    out = vslog("run", "--backend", "kinematic", "--law", "stacked_mono", "--target", "square", "--interaction",
                "current", "--calibration", d / "mine.toml", "--positioning-steps", "90", "--secondary-steps", "60",
                "--gamma", "0.3", "--seed", "7", "--feature-noise", "0.2", "--out", d / "runs", "--no-progress")
    assert out.returncode == 0, out.stderr
    (d / "mine.toml").unlink()  # the log holds the scenario: the file is not needed again
    return d / "runs" / "stacked_mono.mcap"


@pytest.mark.slow
def test_a_run_from_its_log_is_identical(square, tmp_path):
    out = vslog("run", "--from", square, "--out", tmp_path, "--no-progress")
    assert out.returncode == 0 and out.stderr == "", out.stderr
    cmp = _exact(square, tmp_path / "stacked_mono.mcap")
    assert cmp["passed"] and cmp["identical"], cmp
    assert [m["key"] for m in cmp["metadata_changes"]] == []
    assert read_run(tmp_path / "stacked_mono.mcap").metadata["scenario"]["name"] == "mine"


@pytest.mark.slow
def test_options_given_override_the_log(square, tmp_path):
    out = vslog("run", "--from", square, "--seed", "8", "--law", "real_stereo", "--out", tmp_path, "--no-progress")
    assert out.returncode == 0, out.stderr
    meta = read_run(tmp_path / "real_stereo.mcap").metadata
    assert meta["law"] == "real_stereo" and meta["config"]["seed"] == 8
    assert (meta["config"]["interaction"], meta["config"]["gamma"], meta["config"]["positioning_steps"]) == \
        ("current", 0.3, 90)
    assert meta["backend"]["feature_noise_px"] == 0.2 and meta["target"]["name"] == "square"


def test_another_version_is_said(tmp_path):
    class OlderVersion(McapSink):
        def begin(self, metadata: dict) -> None:
            super().begin({**metadata, "vslog_version": "0.0.1"})

    sc = load_scenario("ideal")
    with OlderVersion(tmp_path / "old" / "real_stereo.mcap") as sink:
        run_experiment(KinematicBackend(sc), sc, ExperimentConfig(positioning_steps=30, secondary_steps=10), [sink])
    out = vslog("run", "--from", tmp_path / "old" / "real_stereo.mcap", "--out", tmp_path / "new", "--no-progress")
    assert out.returncode == 0
    assert "note: the log was written by vslog 0.0.1, this is vslog" in out.stderr
    assert _exact(tmp_path / "old" / "real_stereo.mcap", tmp_path / "new" / "real_stereo.mcap")["identical"]


def test_logs_that_cannot_be_repeated_are_bad_input(tmp_path):
    from vslog.log.synthetic import synthetic_step
    from vslog.replay import replay_run

    sc = load_scenario("rough")
    with McapSink(tmp_path / "stacked_mono.mcap") as sink:
        run_experiment(KinematicBackend(sc), sc, ExperimentConfig(law="stacked_mono", secondary_steps=10), [sink])
    replayed = replay_run(tmp_path / "stacked_mono.mcap", "real_stereo", tmp_path / "replay").path
    one_line_exit_2(vslog("run", "--from", replayed, "--out", tmp_path / "x"),
                    "a replay (vslog replay) is not a run: repeat its source")
    own = tmp_path / "own.mcap"
    with McapSink(own) as sink:  # one's own loop: no scenario, no config
        sink.begin({"law": "real_stereo"})
        sink.write_step(*synthetic_step(0))
        sink.end({"steps": 1, "stopped_reason": None})
    one_line_exit_2(vslog("run", "--from", own, "--out", tmp_path / "x"),
                    "the log does not say how it was made (no config, scenario, backend")
    one_line_exit_2(vslog("run", "--from", tmp_path / "none.mcap", "--out", tmp_path / "x"), "no such file")
    assert not (tmp_path / "x").exists()


@pytest.mark.slow
def test_an_imported_recording_cannot_be_run_again(tmp_path):
    from vslog.ros import import_bag, load_topics

    from .rosbag_fixtures import topics_file, write_bag

    topics = topics_file(tmp_path / "t.toml", write_bag(tmp_path / "bag", n=6))
    imported = import_bag(tmp_path / "bag", load_topics(topics), tmp_path / "imp", images=False).path
    one_line_exit_2(vslog("run", "--from", imported, "--out", tmp_path / "x"),
                    "an imported recording (vslog import) cannot be run again")


@pytest.mark.slow
def test_a_robosuite_run_from_its_log_is_identical(tmp_path):
    out = vslog("run", "--backend", "robosuite", "--law", "real_stereo", "--positioning-steps", "20",
                "--secondary-steps", "10", "--images", "jpeg", "--image-every", "10", "--out", tmp_path / "a",
                "--no-progress")
    assert out.returncode == 0, out.stderr
    out = vslog("run", "--from", tmp_path / "a" / "real_stereo.mcap", "--out", tmp_path / "b", "--no-progress")
    assert out.returncode == 0, out.stderr
    cmp = _exact(tmp_path / "a" / "real_stereo.mcap", tmp_path / "b" / "real_stereo.mcap")
    assert cmp["passed"] and cmp["identical"], cmp
    assert [m["key"] for m in cmp["metadata_changes"]] == []
    b = read_run(tmp_path / "b" / "real_stereo.mcap")
    assert b.metadata["backend"]["name"] == "robosuite" and b.metadata["log"]["image_every"] == 10
