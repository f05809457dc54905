"""A full disk, on a real small tmpfs (skipped where mounting is not permitted): every command says
so in one line naming the path, and leaves nothing that looks complete or blocks a re-run."""

from __future__ import annotations

import errno
import subprocess
from pathlib import Path

import pytest

from tests.test_run_faults import vslog
from vslog.log import read_run

from .conftest import SUBPROCESS_TIMEOUT_S

pytestmark = pytest.mark.slow  # subprocess-heavy: `uv run pytest --all` (CI) runs it

SHORT = ("--backend", "kinematic", "--positioning-steps", "300", "--secondary-steps", "600", "--no-progress")


@pytest.fixture
def disk(tmp_path) -> Path:
    """A 256 KiB tmpfs: smaller than one default kinematic log (~0.4 MB)."""
    d = tmp_path / "disk"
    d.mkdir()
    try:
        out = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(d)], capture_output=True,
                             text=True, timeout=SUBPROCESS_TIMEOUT_S)
    except (OSError, subprocess.TimeoutExpired) as exc:
        pytest.skip(f"cannot run mount: {exc}")
    if out.returncode != 0:
        pytest.skip(f"mounting a tmpfs is not permitted here: {out.stderr.strip()}")
    try:
        yield d
    finally:
        subprocess.run(["umount", "-l", str(d)], capture_output=True, timeout=SUBPROCESS_TIMEOUT_S)


def fill(disk: Path) -> Path:
    """Fill the disk up (the file stays until removed)."""
    filler = disk / "filler"
    with open(filler, "wb", buffering=0) as f:
        try:
            while True:
                f.write(b"\0" * 4096)
        except OSError as exc:
            assert exc.errno == errno.ENOSPC
    return filler


@pytest.fixture(scope="module")
def run_log(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("runs")
    assert vslog("run", *SHORT, "--law", "real_stereo", "--out", d).returncode == 0
    return d / "real_stereo.mcap"


def one_line(out: subprocess.CompletedProcess, code: int, path: Path) -> None:
    assert out.returncode == code, (out.returncode, out.stdout, out.stderr)
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0] and "no space left" in lines[0], out.stderr


def test_run_that_fills_the_disk_keeps_its_readable_partial_log_and_exits_1(disk):
    out = vslog("run", *SHORT, "--law", "both", "--out", disk / "r")
    partial = disk / "r" / "stacked_mono.partial.mcap"
    one_line(out, 1, partial)
    log = read_run(partial)
    assert log.truncated and log.n_steps > 0 and f"its {log.n_steps} readable steps" in out.stderr
    assert not list((disk / "r").glob("*[!l].mcap"))  # no finished-looking log, no second law


def test_run_on_a_full_disk_exits_2_and_leaves_nothing_that_blocks_a_rerun(disk):
    filler = fill(disk)
    out = vslog("run", *SHORT, "--law", "real_stereo", "--out", disk / "r")
    one_line(out, 2, disk / "r" / "real_stereo.partial.mcap")
    assert not list((disk / "r").glob("*.mcap"))
    filler.unlink()
    again = vslog("run", "--backend", "kinematic", "--law", "real_stereo", "--positioning-steps", "60",
                  "--secondary-steps", "0", "--no-progress", "--out", disk / "r")  # no --force needed
    assert again.returncode == 0, again.stderr
    assert not read_run(disk / "r" / "real_stereo.mcap").truncated


def test_view_save_on_a_full_disk(disk, run_log):
    out = vslog("view", run_log, "--save", disk / "x.rrd", "--no-analysis")
    one_line(out, 2, disk / "x.rrd")
    assert list(disk.iterdir()) == []  # neither x.rrd nor its temporary


def test_check_junit_on_a_full_disk(disk, run_log):
    fill(disk)
    out = vslog("check", run_log, "--junit", disk / "j.xml")
    one_line(out, 2, disk / "j.xml")
    assert [p.name for p in disk.iterdir()] == ["filler"]


def test_report_on_a_full_disk(disk, run_log):
    out = vslog("report", run_log, "--out", disk / "rep")
    one_line(out, 2, disk / "rep")
    assert list(disk.iterdir()) == []  # no empty figures/, no half report


def test_run_with_a_live_rrd_on_a_full_disk_leaves_no_half_rrd(disk):
    out = vslog("run", *SHORT, "--law", "real_stereo", "--out", disk / "r", "--rerun", "save")
    assert out.returncode in (1, 2), out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "no space left" in lines[0] and "Traceback" not in out.stderr, out.stderr
    assert not [p.name for p in (disk / "r").iterdir() if p.suffix == ".rrd"]  # neither the .rrd nor its temporary


@pytest.mark.parametrize("fmt", ["--ros2", "--parquet"])
def test_export_on_a_full_disk(disk, run_log, fmt):
    fill(disk)
    out = vslog("export", run_log, fmt, disk / "out", "--no-progress")
    one_line(out, 2, disk / "out")
    assert [p.name for p in disk.iterdir()] == ["filler"]  # no .out.<pid>.partial/ left
