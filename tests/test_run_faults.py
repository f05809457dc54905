"""`vslog run` under faults, through real subprocesses: SIGINT/SIGTERM (a clean log, exit 130),
SIGKILL (a readable ``.partial.mcap`` that info/report/check call partial), two runs into one
directory (a lock: the second exits 2 naming the first), names that look like rich markup."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from importlib import resources
from pathlib import Path

import pytest

from vslog.log import read_run

from .conftest import SUBPROCESS_TIMEOUT_S, vslog

pytestmark = pytest.mark.slow  # subprocess-heavy: `uv run pytest --all` (CI) runs it

LONG = ("--backend", "kinematic", "--law", "both", "--positioning-steps", "300", "--secondary-steps", "100000",
        "--no-progress")


def start(*args) -> subprocess.Popen:
    """A child in its own session with the default SIGINT (a background job's child ignores it)."""
    return subprocess.Popen([sys.executable, "-m", "vslog", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def wait_for_steps(path: Path, proc: subprocess.Popen, min_bytes: int = 60_000,
                   timeout: float = SUBPROCESS_TIMEOUT_S) -> None:
    """Until the log holds flushed steps (it grows by a flush every 0.5 s of sim time)."""
    deadline = time.monotonic() + timeout
    while not (path.exists() and path.stat().st_size >= min_bytes):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the run wrote nothing"
        time.sleep(0.05)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_finishes_the_step_closes_the_log_and_exits_130(tmp_path, sig):
    proc = start("run", *LONG, "--out", tmp_path)
    wait_for_steps(tmp_path / "stacked_mono.partial.mcap", proc)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=SUBPROCESS_TIMEOUT_S)
    assert proc.returncode == 130, (out, err)
    assert "Traceback" not in err and signal.Signals(sig).name in err
    log = read_run(tmp_path / "stacked_mono.mcap")  # renamed into place: the file is whole
    assert not log.truncated and log.summary["stopped_reason"] == "interrupted"
    assert 0 < log.n_steps < 100300 and log.summary["steps"] == log.n_steps
    assert not (tmp_path / "stacked_mono.partial.mcap").exists()
    assert not list(tmp_path.glob("real_stereo*"))  # the second law never started
    assert "stopped early: interrupted" in out
    check = vslog("check", tmp_path / "stacked_mono.mcap", "--json")
    assert check.returncode == 1, check.stderr
    run = json.loads(check.stdout)["runs"][0]
    assert run["completeness"] == "stopped_early" and run["results"][0]["status"] == "fail"


def test_sigkill_leaves_a_partial_log_that_every_command_calls_partial(tmp_path):
    proc = start("run", *LONG, "--out", tmp_path)
    partial = tmp_path / "stacked_mono.partial.mcap"
    wait_for_steps(partial, proc)
    proc.kill()
    proc.communicate(timeout=SUBPROCESS_TIMEOUT_S)
    assert not (tmp_path / "stacked_mono.mcap").exists()
    assert read_run(partial).truncated
    info = vslog("info", partial)
    assert info.returncode == 0 and "truncated" in info.stdout, info.stderr
    report = vslog("report", partial, "--json")
    assert report.returncode == 0 and json.loads(report.stdout)["truncated"] is True
    check = vslog("check", partial)
    assert check.returncode == 1 and "truncated" in check.stdout
    # the partial log is something logged: a re-run keeps it unless --force
    again = vslog("run", *LONG[:7], "60", "--no-progress", "--out", tmp_path)
    assert again.returncode == 2 and str(partial) in again.stderr and "--force" in again.stderr
    forced = vslog("run", *LONG[:7], "60", "--no-progress", "--out", tmp_path, "--force")
    assert forced.returncode == 0, forced.stderr
    assert not partial.exists() and not read_run(tmp_path / "stacked_mono.mcap").truncated


def test_a_second_run_into_the_same_directory_exits_2_naming_the_first(tmp_path):
    first = start("run", *LONG, "--out", tmp_path, "--force")
    try:
        wait_for_steps(tmp_path / "stacked_mono.partial.mcap", first)
        second = vslog("run", *LONG[:7], "60", "--no-progress", "--out", tmp_path, "--force")
        assert second.returncode == 2, second.stderr
        lines = second.stderr.strip().splitlines()
        assert len(lines) == 1 and f"pid {first.pid}" in lines[0] and "in use" in lines[0]
        assert first.poll() is None  # undisturbed
    finally:
        first.send_signal(signal.SIGTERM)
        first.communicate(timeout=SUBPROCESS_TIMEOUT_S)
    assert first.returncode == 130
    assert read_run(tmp_path / "stacked_mono.mcap").summary["stopped_reason"] == "interrupted"
    # the lock died with the process: the directory is free again
    third = vslog("run", *LONG[:7], "60", "--no-progress", "--out", tmp_path, "--force")
    assert third.returncode == 0, third.stderr


def test_names_that_look_like_markup_are_printed_as_text(tmp_path):
    text = resources.files("vslog.data.scenarios").joinpath("rough.toml").read_text()
    scenario = tmp_path / "oops.toml"
    scenario.write_text(text.replace('name = "rough"', 'name = "[/oops]"'))
    run = vslog("run", "--backend", "kinematic", "--law", "real_stereo", "--positioning-steps", "60",
                "--secondary-steps", "0", "--calibration", scenario, "--out", tmp_path / "[bold]", "--no-progress")
    assert run.returncode == 0, run.stderr
    assert "[/oops]" in run.stdout and "Traceback" not in run.stderr
    log = tmp_path / "[bold]" / "real_stereo.mcap"
    info = vslog("info", log)
    assert info.returncode == 0 and "[/oops]" in info.stdout and "[bold]" in info.stdout, info.stderr
    check = vslog("check", log)
    assert check.returncode in (0, 1) and "Traceback" not in check.stderr and "[/oops]" in check.stdout
