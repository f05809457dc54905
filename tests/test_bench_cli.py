"""`vslog bench` through real subprocesses: the JSON keys, how they relate, bad input."""

from __future__ import annotations

import json

import pytest

from .conftest import vslog

KEYS = {"real_time_factor", "real_time_factor_median", "floor_ms", "ratio_to_floor", "startup_s", "stages_ms"}


def test_kinematic_bench_json_has_the_keys_and_no_floor():
    out = vslog("bench", "--backend", "kinematic", "--steps", "60", "--json")
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    assert KEYS <= set(d) and d["floor_ms"] is None and d["ratio_to_floor"] is None
    assert d["steps"] == 60 and d["startup_s"] > 0
    assert d["real_time_factor"] == pytest.approx(1000 / 30 / d["wall_ms_per_iteration"])
    assert d["real_time_factor_median"] == pytest.approx(1000 / 30 / d["stages_ms"]["iteration"])
    assert len(d["machine"]["load_average"]) == 3
    # the kinematic backend holds the GIL: its log is written in the loop, inside the median
    assert d["log_writer"] == "control thread" and d["stages_ms"]["logging"] > 0
    assert 0 < d["cpu_per_wall"] < 1.5  # one thread (numpy's own may add a little)
    parts = {"step_message", "tf_message", "chunks"}  # the log's parts, mean per iteration
    assert parts <= set(d["stages_ms"]) and all(d["stages_ms"][p] > 0 for p in parts)


def test_kinematic_bench_without_a_log_has_no_writer():
    out = vslog("bench", "--backend", "kinematic", "--steps", "10", "--no-log", "--json")
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    assert d["log_writer"] is None and not {"step_message", "tf_message", "chunks"} & set(d["stages_ms"])


@pytest.mark.robosuite
def test_robosuite_bench_measures_its_floor():
    pytest.importorskip("vslog_sim.robosuite")
    out = vslog("bench", "--steps", "20", "--floor-repeats", "10", "--json")
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    assert KEYS <= set(d) and d["backend"] == "robosuite" and d["log_writer"] == "writer thread"
    f = d["floor"]
    assert f["substeps"] == 20 and f["physics_ms"] > 0 and f["render_ms"] > 0
    assert d["floor_ms"] == pytest.approx(f["physics_ms"] + f["render_ms"])
    assert d["ratio_to_floor"] == pytest.approx(d["wall_ms_per_iteration"] / d["floor_ms"])
    stages = {"physics", "cameras", "render_l", "render_r", "vision_l", "vision_r", "image_encoding"}
    assert stages <= set(d["stages_ms"]) and set(d["cameras_ms"]) == {"concurrent", "serial"}


@pytest.mark.parametrize("args, message", [
    (("--steps", "5"), "--steps must be >= 10"),
    (("--floor-repeats", "3"), "--floor-repeats must be >= 10"),
])
def test_bad_options_give_one_line_and_exit_2(args, message):
    out = vslog("bench", "--backend", "kinematic", *args)
    assert out.returncode == 2 and message in out.stderr and len(out.stderr.strip().splitlines()) == 1, out.stderr
