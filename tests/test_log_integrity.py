"""Whole, truncated, stopped-early and corrupt logs: the reader tells them apart."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import pytest

from vslog.log import LogError, LogWriteError, McapSink, read_run
from vslog.log.synthetic import synthetic_metadata, synthetic_run

from .conftest import SUBPROCESS_TIMEOUT_S

N = 40


def _write(path: Path, *, summary: dict | None, n: int = N, **kw) -> None:
    sink = McapSink(path, chunk_size=4096, **kw)
    sink.begin(synthetic_metadata("real_stereo"))
    for st, ob in synthetic_run(n, with_images=True, width=64, height=48):
        sink.write_step(st, ob)
    if summary is None:
        sink.close()
    else:
        sink.end(summary)


@pytest.fixture(scope="module")
def logs(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("integrity")
    out = {"complete": d / "complete.mcap", "stopped": d / "stopped.mcap", "closed": d / "closed.mcap"}
    _write(out["complete"], summary={"steps": N, "stopped_reason": None})
    _write(out["stopped"], summary={"steps": N, "stopped_reason": "features lost for more than 1 s"})
    _write(out["closed"], summary=None)
    return out


def test_complete_run(logs) -> None:
    run = read_run(logs["complete"])
    assert (run.completeness, run.stopped_reason, run.truncated) == ("complete", None, False)


def test_stopped_early_run_says_why(logs) -> None:
    run = read_run(logs["stopped"])
    assert run.completeness == "stopped_early" and not run.truncated
    assert run.stopped_reason == "features lost for more than 1 s"


def test_closed_without_summary_is_stopped_early(logs) -> None:
    run = read_run(logs["closed"])
    assert run.completeness == "stopped_early" and "without a run summary" in (run.stopped_reason or "")


def test_cut_file_is_truncated(logs, tmp_path: Path) -> None:
    data = logs["complete"].read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    run = read_run(cut)
    assert run.completeness == "truncated" and run.truncated and run.stopped_reason is None
    assert 0 < run.n_steps < N


def test_report_json_carries_completeness(logs) -> None:
    from vslog_analysis import report_json

    rep = report_json(logs["stopped"])
    assert rep["completeness"] == "stopped_early"
    assert rep["stopped_reason"] == "features lost for more than 1 s"
    assert report_json(logs["complete"])["completeness"] == "complete"


# -- damage: corrupt is an error naming the byte, truncated is not ------------------------------

def _scan(path: Path):
    from vslog.log._scanner import scan

    with open(path, "rb") as f:
        return scan(f, path.stat().st_size)


def _write_bytes(path: Path, data: bytes | bytearray) -> Path:
    path.write_bytes(bytes(data))
    return path


def test_flipped_data_end_opcode_is_corrupt(logs, tmp_path: Path) -> None:
    """A DataEnd record that is no longer one must not skip the data-section CRC check."""
    data = logs["complete"].read_bytes()
    at = _scan(logs["complete"]).data_end_at
    for opcode in [*range(0x00, 0x0F), 0x10, 0xFF]:
        b = bytearray(data)
        b[at] = opcode
        with pytest.raises(LogError, match="corrupt at byte"):
            read_run(_write_bytes(tmp_path / "de.mcap", b))


def test_lengths_that_claim_terabytes(logs, tmp_path: Path) -> None:
    """Lengths are checked against the file before anything is allocated."""
    data = logs["complete"].read_bytes()
    sc = _scan(logs["complete"])
    step_channel = next(c.id for c in sc.channels.values() if c.topic == "/servo/step")
    chunk = next(c for c in sc.chunks if c.channels and step_channel in c.channels)
    for _what, at, value in [("chunk record", chunk.offset + 1, 1 << 44),
                            ("chunk payload", chunk.data_offset - 8, 1 << 44),
                            ("uncompressed size", chunk.offset + 9 + 16, 1 << 44)]:
        b = bytearray(data)
        struct.pack_into("<Q", b, at, value)
        for cut in (len(b), sc.data_end_at):  # closed and cut files alike
            with pytest.raises(LogError, match=f"corrupt at byte {chunk.offset}"):
                read_run(_write_bytes(tmp_path / "len.mcap", b[:cut]))


def test_damage_in_a_cut_file_is_corrupt_not_truncated(logs, tmp_path: Path) -> None:
    data = logs["complete"].read_bytes()
    sc = _scan(logs["complete"])
    step_channel = next(c.id for c in sc.channels.values() if c.topic == "/servo/step")
    chunk = next(c for c in sc.chunks if c.channels and step_channel in c.channels)
    b = bytearray(data[: sc.data_end_at])
    b[chunk.data_offset + 5] ^= 0x40
    with pytest.raises(LogError, match=f"corrupt at byte {chunk.offset}"):
        read_run(_write_bytes(tmp_path / "mid.mcap", b))


def test_duplicated_chunk_never_counts_a_step_twice(logs, tmp_path: Path) -> None:
    data = logs["complete"].read_bytes()
    sc = _scan(logs["complete"])
    k = 1
    start, end = sc.chunks[k].offset, sc.chunks[k + 1].offset
    dup = data[:end] + data[start:end] + data[end: sc.data_end_at]  # a cut file: no CRC to catch it
    with pytest.raises(LogError, match=f"corrupt at byte {end}: the chunk repeats the chunk at byte {start}"):
        read_run(_write_bytes(tmp_path / "dup.mcap", dup))


def test_a_repeated_step_is_corrupt(tmp_path: Path) -> None:
    """Steps logged twice (a writer bug or a spliced file) are not counted twice."""
    path = tmp_path / "rep.mcap"
    sink = McapSink(path)
    sink.begin(synthetic_metadata("real_stereo"))
    pairs = list(synthetic_run(5, with_images=False))
    for st, ob in pairs + pairs[-2:]:
        sink.write_step(st, ob)
    sink.end({})
    with pytest.raises(LogError, match="corrupt at byte .*iteration 4 repeats 3"):
        read_run(path)


@pytest.mark.parametrize("key,old,new", [("scenario", b'{"name": "rough"}', b'"a string, 17 ch"'),  # a type
                                         ("config", b'{"lambda"', b'["lambda"'),  # not JSON
                                         ("nominal_rig", b'"left"', b'"lefT"')])  # not a rig
def test_damaged_metadata_is_one_line_in_every_command(tmp_path: Path, capsys, key: str, old: bytes,
                                                       new: bytes) -> None:
    """A cut log (no data-section CRC) whose run metadata has one byte changed."""
    from vslog.cli import main

    path = tmp_path / "meta.mcap"
    sink = McapSink(path)
    sink.begin(synthetic_metadata("real_stereo"))
    for st, ob in synthetic_run(4, with_images=True, width=32, height=24):
        sink.write_step(st, ob)
    sink.end({})
    data = bytearray(path.read_bytes()[: _scan(path).data_end_at])
    at = data.index(old)
    data[at: at + len(old)] = new
    _write_bytes(path, data)
    for argv in (["info", str(path)], ["report", "--json", str(path)], ["check", str(path)],
                 ["compare", str(path), str(path)], ["view", "--save", str(tmp_path / "x.rrd"), str(path)]):
        rc = main(argv)
        out, err = capsys.readouterr()
        assert rc == 2 and len(err.strip().splitlines()) == 1, (argv, err)
        assert "damaged metadata" in err and key in err, (argv, err)
    assert not (tmp_path / "x.rrd").exists()


def test_info_shows_the_verdict(logs, tmp_path: Path, capsys) -> None:
    from vslog.cli import main

    assert main(["info", str(logs["stopped"])]) == 0
    assert "stopped early: 40 steps (features lost for more than 1 s)" in capsys.readouterr().out
    cut = _write_bytes(tmp_path / "cut.mcap", logs["complete"].read_bytes()[:-100])
    assert main(["info", str(cut)]) == 0
    assert "truncated: 40 steps readable" in capsys.readouterr().out
    assert main(["info", "--json", str(logs["complete"])]) == 0
    info = json.loads(capsys.readouterr().out)
    assert (info["completeness"], info["stopped_reason"]) == ("complete", None)
    b = bytearray(logs["complete"].read_bytes())
    b[len(b) // 2] ^= 1
    assert main(["info", str(_write_bytes(tmp_path / "bad.mcap", b))]) == 2
    assert "corrupt at byte" in capsys.readouterr().err


# -- a full disk ---------------------------------------------------------------------------------

def test_full_disk_at_the_start(tmp_path: Path) -> None:
    """/dev/full fails every write with ENOSPC: one error naming the file, nothing removed."""
    sink = McapSink("/dev/full", force=True)
    with pytest.raises(LogWriteError, match="/dev/full: no space left on device"):
        sink.begin(synthetic_metadata("real_stereo"))
    assert Path("/dev/full").exists()


_FILL = """
import sys
from vslog.log import LogWriteError, McapSink, read_run
from vslog.log.synthetic import synthetic_metadata, synthetic_run
path = sys.argv[1]
sink = McapSink(path, image_format="png", png_compression=0, flush_interval=0.1)
sink.begin(synthetic_metadata("real_stereo"))
try:
    for st, ob in synthetic_run(400, with_images=True, width=160, height=120):
        sink.write_step(st, ob)
    sink.end({})
except LogWriteError as exc:
    print("ERROR", exc)
run = read_run(path)
print("READ", run.completeness, run.n_steps)
"""


def test_full_disk_during_a_run(tmp_path: Path) -> None:
    """On a 256 kB tmpfs (a private mount namespace: where the machine allows it) the sink
    raises one error naming the file, and the partial log reads as truncated."""
    import shutil
    import subprocess
    import sys

    if shutil.which("unshare") is None or subprocess.run(["unshare", "-rm", "true"], capture_output=True).returncode:
        pytest.skip("no unprivileged mount namespaces here")
    mnt = tmp_path / "small"
    mnt.mkdir()
    script = tmp_path / "fill.py"
    script.write_text(_FILL)
    log = mnt / "run.mcap"
    cmd = f"mount -t tmpfs -o size=256k tmpfs {mnt} && {sys.executable} {script} {log}"
    res = subprocess.run(["unshare", "-rm", "sh", "-c", cmd], capture_output=True, text=True,
                         timeout=SUBPROCESS_TIMEOUT_S)
    if "mount:" in res.stderr and res.returncode:
        pytest.skip(f"cannot mount a tmpfs: {res.stderr.strip()}")
    assert res.returncode == 0, res.stderr
    assert f"ERROR {log}: no space left on device" in res.stdout, res.stdout
    status = res.stdout.split("READ ")[1].split()
    assert status[0] == "truncated" and 0 < int(status[1]) < 400


def test_a_fifo_is_refused_without_blocking(tmp_path: Path) -> None:
    import os

    fifo = tmp_path / "pipe.mcap"
    os.mkfifo(fifo)
    with pytest.raises(LogError, match="not a regular file"):
        read_run(fifo)
