"""`vslog run`, `vslog bench` and `vslog --help` through real subprocesses."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from vslog.cli import COMMANDS

from .conftest import vslog


def test_help_lists_every_command_and_each_has_help():
    out = vslog("--help")
    assert out.returncode == 0
    for name in COMMANDS:
        assert name in out.stdout
        sub = vslog(name, "--help")
        assert sub.returncode == 0 and "usage: vslog" in sub.stdout, name


def test_light_commands_do_not_import_robosuite():
    code = ("import sys, vslog.cli as c; p = c.build_parser(); "
            "import vslog.model, vslog.control; "
            "print(sorted(m for m in ('robosuite', 'mujoco', 'rerun', 'matplotlib') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]", f"imported at start-up: {out.stdout.strip()}"


@pytest.mark.parametrize("args, message", [
    (["--calibration", "nowhere.toml"], "calibration 'nowhere.toml': not one of ideal, rough and no such file"),
    (["--positioning-steps", "-1"], "--positioning-steps must be >= 0, got -1"),
    (["--lambda", "0"], "--lambda must be a finite number in (0, 1000], got 0"),
    (["--law", "mono"], "--law mono: no such law (laws: real_stereo, stacked_mono, ibvs, MODULE:CLASS or "
                        "FILE.py:CLASS)"),
    (["--jpeg-quality", "0"], "--jpeg-quality must be in 1..100, got 0"),
])
def test_bad_options_give_one_line_and_exit_2(tmp_path, args, message):
    out = vslog("run", "--backend", "kinematic", "--out", str(tmp_path), *args)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], out.stderr
    assert "Traceback" not in out.stderr


def test_a_bad_scenario_file_is_bad_input(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[nominal]\nfu = -3\n")
    out = vslog("run", "--backend", "kinematic", "--calibration", str(bad), "--out", str(tmp_path / "o"))
    assert out.returncode == 2 and "fu must be > 0, got -3.0" in out.stderr and len(out.stderr.splitlines()) == 1


def test_an_existing_run_is_never_overwritten_without_force(tmp_path):
    existing = tmp_path / "real_stereo.mcap"
    existing.write_bytes(b"precious")
    out = vslog("run", "--backend", "kinematic", "--law", "real_stereo", "--out", str(tmp_path))
    assert out.returncode == 2 and "already exists (use --force" in out.stderr
    assert existing.read_bytes() == b"precious"


def test_bench_json_has_the_real_time_factor_and_stages():
    out = vslog("bench", "--backend", "kinematic", "--no-log", "--steps", "60", "--json")
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    assert d["real_time_factor"] > 1 and set(d["stages_ms"]) >= {"backend", "control", "logging", "iteration"}


@pytest.mark.parametrize("toml, message", [
    ("[true.left]\nfocal_px = [300]\n", "true.left.focal_px must be 2 numbers, got [300]"),
    ("start = 3\n", "[start] must be a table, got 3"),
    ("[true]\nleft = 1\n", "[true.left] must be a table"),
    ("[nominal]\nfu = 'big'\n", "nominal.fu must be a number, got 'big'"),
    ("[start]\nobject_in_e_m = [0, 0, -1]\n", "start.object_in_e_m must be 3 numbers with z > 0"),
    ("nominl = 1\n", "unknown key(s) ['nominl']"),
    ("[true.right]\nfocal_px = [300, 450]\nposition_offset_m = [0, 0]\n", "position_offset_m must be 3 numbers"),
])
def test_malformed_scenarios_give_one_line_and_exit_2(tmp_path, toml, message):
    bad = tmp_path / "bad.toml"
    bad.write_text(toml)
    out = vslog("run", "--backend", "kinematic", "--calibration", str(bad), "--out", str(tmp_path / "o"))
    assert out.returncode == 2 and message in out.stderr, out.stderr
    assert len(out.stderr.strip().splitlines()) == 1 and not (tmp_path / "o").exists()


@pytest.mark.parametrize("args, message", [
    (["--s-star", "40", "0", "40", "0"], "disparity u_l - u_r must be > 0"),
    (["--s-star", "40", "0", "-40", "nan"], "s_star must be finite"),
    (["--lambda", "nan"], "--lambda must be a finite number in (0, 1000], got nan"),
    (["--gamma", "inf"], "--gamma must be a finite number in [-1000, 1000], got inf"),
])
def test_bad_law_parameters_are_bad_input_and_nothing_is_created(tmp_path, args, message):
    out = vslog("run", "--backend", "kinematic", "--out", str(tmp_path / "o"), *args)
    assert out.returncode == 2 and message in out.stderr and "Traceback" not in out.stderr, out.stderr
    assert not (tmp_path / "o").exists()


def test_an_existing_rrd_is_never_overwritten_without_force(tmp_path):
    rrd = tmp_path / "real_stereo.rrd"
    rrd.write_bytes(b"precious")
    out = vslog("run", "--backend", "kinematic", "--law", "real_stereo", "--out", str(tmp_path), "--rerun", "save")
    assert out.returncode == 2 and "real_stereo.rrd already exists (use --force" in out.stderr, out.stderr
    assert rrd.read_bytes() == b"precious" and not (tmp_path / "real_stereo.mcap").exists()
