"""SIGTERM and SIGINT while a command writes (``report``, ``export --ros2``, ``import``): one line,
exit 130, and nothing left behind, neither the output nor its temporary (``kill PID`` ended them
with 143 and left ``.BAG.<pid>.partial/``). Real subprocesses, signalled once their temporary
output exists."""

from __future__ import annotations

import glob
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from .conftest import SUBPROCESS_TIMEOUT_S, vslog, vslog_env
from .rosbag_fixtures import painted_run

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def run_and_bag(tmp_path_factory) -> tuple[Path, Path]:
    """A 900-step run with painted frames, and its export as a bag (long enough to catch each
    command while it writes)."""
    d = tmp_path_factory.mktemp("signals")
    run = painted_run(d, positioning=300, secondary=600)
    assert vslog("export", run, "--ros2", d / "bag", "--no-progress").returncode == 0
    return run, d / "bag"


def _signal_while_writing(argv: list, temporary: str, sig: int,
                          timeout: float = SUBPROCESS_TIMEOUT_S) -> subprocess.CompletedProcess:
    """Run ``vslog ARGV``, send ``sig`` once a path matching the glob ``temporary`` exists, and
    wait for the end (the child's SIGINT handler restored: a background job's would be ignored)."""
    proc = subprocess.Popen([sys.executable, "-m", "vslog", *map(str, argv)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=vslog_env(), start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + timeout
    while not glob.glob(temporary):
        assert proc.poll() is None, ("ended before writing", proc.communicate())
        assert time.monotonic() < deadline, "never started writing"
        time.sleep(0.01)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=timeout)
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def _interrupted(r: subprocess.CompletedProcess, command: str) -> None:
    assert r.returncode == 130, (r.returncode, r.stderr)
    assert r.stderr.strip().splitlines() == [f"vslog {command}: interrupted"], r.stderr


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_export_ros2(run_and_bag, tmp_path: Path, sig: int) -> None:
    run, _ = run_and_bag
    r = _signal_while_writing(["export", run, "--ros2", tmp_path / "out", "--no-progress"],
                              str(tmp_path / ".out.*.partial" / "out" / "*.mcap"), sig)
    _interrupted(r, "export")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_import(run_and_bag, tmp_path: Path, sig: int) -> None:
    _, bag = run_and_bag
    out = tmp_path / "imported"
    r = _signal_while_writing(["import", bag, "--topics", bag / "topics.toml", "--out", out, "--no-progress"],
                              str(out / ".stacked_mono.mcap.*.partial"), sig)
    _interrupted(r, "import")
    assert list(tmp_path.iterdir()) == []  # the output directory it made is gone too


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_report(run_and_bag, tmp_path: Path, sig: int) -> None:
    run, _ = run_and_bag
    out = tmp_path / "report"
    r = _signal_while_writing(["report", run, "--out", out], str(tmp_path / ".report.*.tmp"), sig)
    _interrupted(r, "report")
    assert list(tmp_path.iterdir()) == []
