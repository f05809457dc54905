"""Seeded mutation test: damaged copies of a real log never crash a command, never pass as complete,
never count a step twice.

The log is tests/data/v1_real_stereo.mcap (60 steps, 6 chunks). Each mutant is one kind of damage
(a byte flip, a cut at any byte or at a record or chunk boundary, a zeroed region, a duplicated
chunk, a broken length field, a flipped opcode, damaged metadata JSON in a cut file) drawn by a
fixed-seed generator. Every command runs in-process (``vslog.cli.main``): any exception out of it
is a traceback the user would see.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import random
import struct
import traceback
from collections.abc import Iterator
from pathlib import Path

import pytest

from vslog.cli import main

pytestmark = pytest.mark.slow  # subprocess-heavy: `uv run pytest --all` (CI) runs it

GOOD = Path(__file__).parent / "data" / "v1_real_stereo.mcap"
STEPS = 60
SEED = 20260101
MAGIC_SIZE = 8
HEAD = struct.Struct("<BQ")  # record opcode, length
CHUNK, MESSAGE_INDEX, METADATA, DATA_END, FOOTER = 0x06, 0x07, 0x0C, 0x0F, 0x02


def records(data: bytes) -> list[tuple[int, int, int]]:
    """(offset, opcode, length) of the top-level records of an intact file (a walk of its own,
    independent of the reader under test)."""
    out, pos = [], MAGIC_SIZE
    while pos + HEAD.size <= len(data) - MAGIC_SIZE:
        opcode, length = HEAD.unpack_from(data, pos)
        out.append((pos, opcode, length))
        pos += HEAD.size + length
    assert pos == len(data) - MAGIC_SIZE and out[-1][1] == FOOTER
    return out


def mutants(data: bytes, rng: random.Random) -> Iterator[tuple[str, bytes]]:
    recs = records(data)
    n = len(data)
    chunks = [r for r in recs if r[1] == CHUNK]
    data_end = next(r[0] for r in recs if r[1] == DATA_END)
    for _ in range(50):
        b = bytearray(data)
        at = rng.randrange(n)
        b[at] ^= rng.randrange(1, 256)
        yield f"flip@{at}", bytes(b)
    for _ in range(30):
        at = rng.randrange(MAGIC_SIZE, n)
        yield f"cut@{at}", data[:at]
    for off, opcode, length in recs:  # every record boundary, and inside each chunk
        yield f"cut-before-{opcode:#x}@{off}", data[:off]
        if opcode == CHUNK:
            yield f"cut-in-chunk@{off}", data[: off + HEAD.size + rng.randrange(1, length)]
    for _ in range(30):
        b = bytearray(data)
        at = rng.randrange(n)
        size = rng.choice([1, 8, 64, 512, 4096])
        b[at: at + size] = bytes(len(b[at: at + size]))
        yield f"zero@{at}+{size}", bytes(b)
    for k, (off, _, _length) in enumerate(chunks):  # a chunk (and its message indexes) twice
        end = chunks[k + 1][0] if k + 1 < len(chunks) else data_end
        dup = data[:end] + data[off:end] + data[end:]
        yield f"dup-chunk@{off}", dup
        yield f"dup-chunk-cut@{off}", dup[: data_end + (end - off)]
    for off, opcode, length in rng.sample(recs, min(len(recs), 20)):  # broken length fields
        for new in (length + rng.choice([-3, -1, 1, 7]), length * 1000 + 13, 2**63 - 1, rng.randrange(2**40)):
            b = bytearray(data)
            struct.pack_into("<Q", b, off + 1, max(new, 0) % 2**64)
            yield f"length-{opcode:#x}@{off}={new}", bytes(b)
            if rng.random() < 0.3:
                yield f"length-{opcode:#x}@{off}={new}-cut", bytes(b[:data_end])
    for off, opcode, _ in recs:  # flipped opcodes, DataEnd's among them
        b = bytearray(data)
        b[off] = rng.choice([o for o in (*range(0x01, 0x10), 0x00, 0x80, 0xFF) if o != opcode])
        yield f"opcode-{opcode:#x}->{b[off]:#x}@{off}", bytes(b)
    for off, opcode, length in recs:  # metadata JSON damaged in a cut file (no CRC protects it)
        if opcode == METADATA:
            body = data[off: off + HEAD.size + length]
            for old, new in ((b'{"', b'["'), (b'": {', b'": ['), (b'"', b"'"), (b"0", b"x")):
                at = body.find(old, 20)
                if at >= 0:
                    b = bytearray(data[:data_end])
                    b[off + at: off + at + len(old)] = new
                    yield f"metadata-{old!r}->{new!r}@{off + at}", bytes(b)


def _run(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(argv)
        except SystemExit as exc:  # argparse
            rc = int(exc.code or 0)
        except BaseException:
            pytest.fail(f"vslog {' '.join(argv)} raised:\n{traceback.format_exc()}")
    return rc, out.getvalue(), err.getvalue()


def test_mutants(tmp_path: Path) -> None:
    data = GOOD.read_bytes()
    rng = random.Random(SEED)
    seen: set[bytes] = set()
    verdicts: dict[str, int] = {}
    readable = 0
    for k, (name, mutant) in enumerate(mutants(data, rng)):
        digest = hashlib.sha256(mutant).digest()
        if mutant == data or digest in seen:
            continue
        seen.add(digest)
        path = tmp_path / f"m{k}.mcap"
        path.write_bytes(mutant)
        where = f"mutant {name} ({len(mutant)} bytes)"
        rc, out, err = _run(["info", "--json", str(path)])
        assert rc in (0, 2), f"{where}: info exit {rc}: {err}"
        if rc == 2:
            assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, f"{where}: {err}"
            verdicts["error"] = verdicts.get("error", 0) + 1
        else:
            info = json.loads(out)
            assert info["completeness"] != "complete", f"{where}: info says complete"
            assert info["steps"] <= STEPS, f"{where}: {info['steps']} steps"
            verdicts[info["completeness"]] = verdicts.get(info["completeness"], 0) + 1
        rc_r, out, err = _run(["report", "--json", str(path)])
        assert rc_r in (0, 2), f"{where}: report exit {rc_r}: {err}"
        assert (rc_r == 0) == (rc == 0), f"{where}: info exit {rc}, report exit {rc_r}: {err}"
        if rc_r == 0:
            rep = json.loads(out)
            assert rep["completeness"] != "complete" and rep["steps"] <= STEPS, f"{where}: {rep['completeness']}"
            readable += 1
        rc_info = rc
        rc, _, err = _run(["check", str(path)])
        assert rc in (0, 1, 2), f"{where}: check exit {rc}: {err}"
        assert (rc == 2) == (rc_info == 2), f"{where}: info exit {rc_info}, check exit {rc}: {err}"
        if "dup-chunk" in name:
            assert rc == 2, f"{where}: a duplicated chunk is corruption"
        rc, _, err = _run(["compare", str(GOOD), str(path)])
        assert rc in (0, 1, 2), f"{where}: compare exit {rc}: {err}"
        if k % 25 == 0:
            rc, _, err = _run(["view", "--save", str(tmp_path / f"m{k}.rrd"), "--force", str(path)])
            assert rc in (0, 2), f"{where}: view exit {rc}: {err}"
        path.unlink()
    assert len(seen) >= 300, len(seen)
    assert verdicts.get("truncated", 0) + verdicts.get("error", 0) == len(seen)  # never complete, never stopped
    # both verdicts occur: the test exercises damage that reads (cut files) and damage that does not
    assert verdicts.get("error", 0) > 100 and verdicts.get("truncated", 0) > 30, verdicts
    assert readable > 30


def test_a_cut_is_never_corrupt(tmp_path: Path) -> None:
    """Cutting the log anywhere (a killed writer), with or without a zero-filled tail (what a
    crash can leave on some file systems), gives a truncated log or "no steps yet": never
    "corrupt"; the steps read grow with the cut and are never more than were logged."""
    from vslog.log import LogError, read_run

    data = GOOD.read_bytes()
    rng = random.Random(SEED)
    cuts = sorted({*rng.sample(range(MAGIC_SIZE, len(data)), 300),
                   *(off + d for off, _, _ in records(data) for d in (-1, 0, 1, HEAD.size) if off + d >= MAGIC_SIZE)})
    path = tmp_path / "cut.mcap"
    last = 0
    for at in cuts:
        tail = bytes(rng.choice([0, 100, 5000]))
        path.write_bytes(data[:at] + tail)
        try:
            run = read_run(path)
        except LogError as exc:
            assert "no /servo/step messages" in str(exc) and last == 0, f"cut at {at}: {exc}"
            continue
        assert run.completeness == "truncated" and last <= run.n_steps <= STEPS, f"cut at {at}: {run.n_steps}"
        last = run.n_steps
    assert last == STEPS  # the last cuts (in the summary) hold every step


def test_info_checks_the_summary_crc_as_check_does(tmp_path: Path) -> None:
    """A flipped bit in the summary section (each byte of its ``/servo/step`` topic names, and
    bytes drawn from the rest) is corruption to ``info`` as to ``check``: exit 2, the same one line
    (mostly the summary CRC), never "not a vslog run log" (a flip there renames the step topic)."""
    data = GOOD.read_bytes()
    recs = records(data)
    start = next(off + HEAD.size + length for off, op, length in recs if op == DATA_END)
    footer = next(off for off, op, _ in recs if op == FOOTER)
    names = [i for i in range(start, footer) if data.startswith(b"/servo/step", i)]
    assert names  # the summary repeats the channel records
    rng = random.Random(SEED)
    where = sorted({i + d for i in names for d in range(len("/servo/step"))}
                   | set(rng.sample(range(start, footer), 20)))
    path = tmp_path / "flipped.mcap"
    crc = 0
    for at in where:
        b = bytearray(data)
        b[at] ^= 1 << rng.randrange(8)
        path.write_bytes(b)
        rc_info, _, err_info = _run(["info", str(path)])
        rc_check, _, err_check = _run(["check", str(path)])
        assert rc_info == rc_check == 2, (at, err_info, err_check)
        assert "corrupt at byte" in err_info and len(err_info.strip().splitlines()) == 1, err_info
        assert err_info.split(": ", 1)[1] == err_check.split(": ", 1)[1], (err_info, err_check)
        crc += "summary-section CRC does not match" in err_info
    assert crc > len(where) // 2  # most flips are caught by the CRC (others first break a record)
