"""`vslog sweep` on worker processes of this machine (no ``--address``), through real subprocesses,
when things go wrong: a worker killed mid-sweep, a run that kills its worker every time, two sweeps
into one directory, SIGTERM, a killed driver, a full disk, sweep files that look alike; and what a
local sweep exposes to the network (nothing)."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from tests.test_disk_full import disk, fill  # noqa: F401 - the tmpfs fixture
from vslog.sweep import parse_sweep

from .conftest import one_line_exit_2, vslog, vslog_env
from .test_sweep_cli import SWEEP as CLI_SWEEP

pytestmark = pytest.mark.slow

#: A bound on waiting for a condition that only a hung sweep misses.
PATIENCE_S = 600.0

#: test_sweep_cli's sweep (3 tilts x 2 noise levels x SAMPLES draws x 2 laws), of SAMPLES draws
SWEEP = CLI_SWEEP.replace("samples = 4", "samples = SAMPLES")


def _sweep_file(tmp_path: Path, samples: int, name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(SWEEP.replace("SAMPLES", str(samples)))
    return p


def _start(*args, env: dict[str, str] | None = None) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "vslog", "sweep", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env or vslog_env())


def _wait_until(condition, proc: subprocess.Popen | None = None, what: str = "") -> None:
    t0 = time.monotonic()
    while not condition():
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"the sweep ended before {what}: {proc.communicate()}")
        if time.monotonic() - t0 > PATIENCE_S:
            raise TimeoutError(what)
        time.sleep(0.05)


def _parts(out: Path) -> list[Path]:
    return [p for p in (out / "parts").glob("*.parquet") if not p.name.startswith(".")] if (out / "parts").is_dir() \
        else []


def _children(pid: int) -> list[int]:
    """The processes ``pid`` started (Linux /proc)."""
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except FileNotFoundError:
        return []


def _descendants(pid: int) -> list[int]:
    kids = _children(pid)
    return [*kids, *(d for k in kids for d in _descendants(k))]


def _cmdline(pid: int) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except FileNotFoundError:
        return b""


def _workers(pid: int) -> list[int]:
    """The sweep's worker processes: the children of its fork server."""
    return [w for c in _children(pid) if b"multiprocessing.forkserver" in _cmdline(c) for w in _children(c)]


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(") ")[-1][0] != "Z"
    except FileNotFoundError:
        return False


def _table(out: Path) -> list[dict]:
    return pq.read_table(out / "results.parquet").to_pylist()


def test_a_worker_killed_mid_sweep_costs_a_retry_and_never_a_row(tmp_path):
    p = _sweep_file(tmp_path, 75)
    out = tmp_path / "res"
    proc = _start(p, "--out", out, "--workers", "2", "--json")
    _wait_until(lambda: _parts(out) and len(_workers(proc.pid)) == 2, proc, "a batch finished")
    victim = _workers(proc.pid)[0]
    os.kill(victim, signal.SIGKILL)
    stdout, stderr = proc.communicate(timeout=PATIENCE_S)
    assert proc.returncode == 0, stderr
    s = json.loads(stdout)
    n = len(parse_sweep(p.read_text()))
    assert s["retries"] >= 1 and s["failed"] == 0 and s["lost"] == 0 and s["ok"] == n, s
    rows = _table(out)
    assert sorted(r["run_index"] for r in rows) == list(range(n))  # every run once, none twice
    assert all(r["status"] == "ok" and r["error"] is None for r in rows)
    again = vslog("sweep", p, "--out", out, "--json")
    assert again.returncode == 0 and json.loads(again.stdout)["skipped"] == n


def test_a_run_that_kills_its_worker_every_time_is_not_recorded_and_the_rerun_runs_it(tmp_path):
    p = _sweep_file(tmp_path, 4)
    out = tmp_path / "res"
    killer = 5
    r = vslog("sweep", p, "--out", out, "--workers", "2", "--json",
              env=vslog_env(VSLOG_SWEEP_TEST_KILL_RUN=str(killer)))
    assert r.returncode == 1, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "1 run(s) not run" in lines[0] and f"run {killer} " in lines[0], r.stderr
    s = json.loads(r.stdout)
    n = len(parse_sweep(p.read_text()))
    assert s["lost"] == 1 and s["failed"] == 0 and s["ok"] == n - 1
    rows = _table(out)
    assert sorted(x["run_index"] for x in rows) == [i for i in range(n) if i != killer]
    assert {x["status"] for x in rows} == {"ok"}  # nothing mislabelled as the run's result
    again = vslog("sweep", p, "--out", out, "--json")
    assert again.returncode == 0, again.stderr
    s = json.loads(again.stdout)
    assert s["skipped"] == n - 1 and s["done_now"] == 1 and len(_table(out)) == n


def test_a_worker_that_dies_once_is_retried_and_the_sweep_ends_ok(tmp_path):
    p = _sweep_file(tmp_path, 4)
    out = tmp_path / "res"
    r = vslog("sweep", p, "--out", out, "--workers", "2", "--json",
              env=vslog_env(VSLOG_SWEEP_TEST_KILL_RUN=f"3:{tmp_path / 'killed-once'}"))
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    n = len(parse_sweep(p.read_text()))
    assert (tmp_path / "killed-once").exists() and s["retries"] >= 1 and s["ok"] == len(_table(out)) == n


def test_two_sweeps_into_one_directory_and_sigterm(tmp_path):
    p = _sweep_file(tmp_path, 75)
    out = tmp_path / "res"
    first = _start(p, "--out", out, "--workers", "1")
    try:
        _wait_until(lambda: (out / "sweep.json").exists(), first, "the first sweep took its directory")
        second = vslog("sweep", p, "--out", out)
        one_line_exit_2(second, f"pid {first.pid}")
        assert "in use" in second.stderr
        _wait_until(lambda: _parts(out), first, "a batch finished")
        assert first.poll() is None  # undisturbed
    finally:
        first.send_signal(signal.SIGTERM)
        _, err = first.communicate(timeout=PATIENCE_S)
    assert first.returncode == 130, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "interrupted" in lines[0] and "Traceback" not in err, err
    rows = _table(out)
    assert 0 < len(rows) == sum(pq.read_metadata(x).num_rows for x in _parts(out))  # every stored row merged
    assert not list(out.rglob(".*.tmp.*"))
    again = vslog("sweep", p, "--out", out, "--json")
    assert again.returncode == 0 and json.loads(again.stdout)["skipped"] == len(rows)
    assert len(_table(out)) == len(parse_sweep(p.read_text()))


def test_a_killed_driver_leaves_no_worker_behind(tmp_path):
    p = _sweep_file(tmp_path, 75)
    proc = _start(p, "--out", tmp_path / "res", "--workers", "2")
    _wait_until(lambda: len(_workers(proc.pid)) == 2, proc, "the workers started")
    children = _descendants(proc.pid)
    proc.kill()
    proc.communicate(timeout=60)
    _wait_until(lambda: not any(_alive(c) for c in children), what="the workers ended")


def test_files_of_the_same_text_with_other_calibration_files_are_other_sweeps(tmp_path):
    texts = {"a": "", "b": ""}
    rough = (Path(__file__).parents[1] / "vslog" / "data" / "scenarios" / "rough.toml").read_text()
    for d, cal in (("a", rough), ("b", rough.replace("[297.0, 456.0]", "[297.0, 462.0]"))):
        (tmp_path / d).mkdir()
        (tmp_path / d / "cal.toml").write_text(cal)
        texts[d] = SWEEP.replace("SAMPLES", "1").replace('"rough"', '"cal.toml"')
        (tmp_path / d / "s.toml").write_text(texts[d])
    assert texts["a"] == texts["b"]
    out = tmp_path / "res"
    r = vslog("sweep", tmp_path / "a" / "s.toml", "--out", out)
    assert r.returncode == 0, r.stderr
    rows_a = _table(out)
    r = vslog("sweep", tmp_path / "b" / "s.toml", "--out", out)
    one_line_exit_2(r, "holds the results of a different sweep")
    assert _table(out) == rows_a  # untouched
    r = vslog("sweep", tmp_path / "b" / "s.toml", "--out", out, "--force")
    assert r.returncode == 0, r.stderr
    rows_b = _table(out)
    assert len(rows_b) == len(rows_a) and not {x["run_id"] for x in rows_a} & {x["run_id"] for x in rows_b}
    key = "phases.positioning.final_error_px[1]"
    by_index = {x["run_index"]: x[key] for x in rows_a}
    assert all(x[key] != by_index[x["run_index"]] for x in rows_b)  # another rig, other numbers


def _listening(pids: set[int]) -> list[str]:
    """The lines of ``ss -ltnup`` (TCP listening and UDP sockets, with their processes) that
    belong to ``pids``."""
    out = subprocess.run(["ss", "-ltnupH"], capture_output=True, text=True, check=True).stdout
    return [line for line in out.splitlines() if any(f"pid={p}," in line for p in pids)]


def test_a_local_sweep_opens_no_socket(tmp_path):
    if subprocess.run(["ss", "-V"], capture_output=True).returncode != 0:
        pytest.skip("no ss (iproute2)")
    # ss sees this process's own listener: the check below can fail
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        probe.listen()
        assert _listening({os.getpid()})
    p = _sweep_file(tmp_path, 75)
    proc = _start(p, "--out", tmp_path / "res", "--workers", "2")
    try:
        _wait_until(lambda: _parts(tmp_path / "res") and len(_workers(proc.pid)) == 2, proc, "the runs went on")
        pids = {proc.pid, *_descendants(proc.pid)}
        assert len(pids) >= 4  # the driver, the fork server, two workers (and the resource tracker)
        assert _listening(pids) == []  # not even on loopback: the workers are fed over pipes
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=PATIENCE_S)
    assert proc.returncode == 130


def test_bad_sweep_files_are_one_line_and_exit_2(tmp_path):
    empty = tmp_path / "empty.toml"
    empty.write_text("\n")
    one_line_exit_2(vslog("sweep", empty, "--out", tmp_path / "a"), "an empty sweep file")
    huge = tmp_path / "huge.toml"
    huge.write_text(SWEEP.replace("SAMPLES", "2").replace("[-0.004, 0.004]", "[-1e308, 1e308]"))
    one_line_exit_2(vslog("sweep", huge, "--out", tmp_path / "b"), "the draws overflow")
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()
    one_line_exit_2(vslog("sweep", huge, "--out", tmp_path / "c", "--address", "ray://127.0.0.1:1"),
                    "the draws overflow")


# -- a full disk (the tmpfs of test_disk_full) --------------------------------------------------------
def test_a_sweep_that_fills_the_disk_stops_in_one_line_and_leaves_no_temporary_file(disk):  # noqa: F811
    p = _sweep_file(disk.parent, 20)
    out = disk / "res"
    r = vslog("sweep", p, "--out", out, "--workers", "2")
    assert r.returncode == 1, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "no space left on device" in lines[0] and "Traceback" not in r.stderr, r.stderr
    assert not list(out.rglob(".*.tmp.*")) and not list(out.rglob("*.tmp"))
    stored = sum(pq.read_metadata(x).num_rows for x in _parts(out))
    if (out / "results.parquet").exists():
        assert len(_table(out)) == stored
    # on a disk already full: nothing can be set up, bad input
    (out.parent / "filler").unlink(missing_ok=True)
    for x in _parts(out):
        x.unlink()
    fill(disk)
    r = vslog("sweep", p, "--out", disk / "other")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "no space left" in r.stderr and not list(disk.rglob(".*.tmp.*"))
