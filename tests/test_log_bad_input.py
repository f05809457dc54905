"""Bad files: one clear LogError from the reader, one line and exit 2 from the CLI. A truncated
file is not bad input."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from vslog.cli import main
from vslog.errors import BadInput
from vslog.log import LogError, McapSink, read_run
from vslog.log._scanner import scan
from vslog.log.synthetic import synthetic_metadata, synthetic_run


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("bad") / "good.mcap"
    sink = McapSink(path, flush_interval=0.2)
    sink.begin(synthetic_metadata())
    for st, ob in synthetic_run(60, with_images=True, width=96, height=64):
        sink.write_step(st, ob)
    sink.end({})
    return path


def _chunks(path: Path):
    with open(path, "rb") as f:
        return scan(f, path.stat().st_size)


def _flip(src: Path, dst: Path, offset: int) -> Path:
    shutil.copy(src, dst)
    data = bytearray(dst.read_bytes())
    data[offset] ^= 0x5A
    dst.write_bytes(bytes(data))
    return dst


def _cli(argv: list[str], capsys) -> tuple[int, str, str]:
    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


def test_logerror_is_badinput() -> None:
    assert issubclass(LogError, BadInput)


@pytest.mark.parametrize("content,needle", [(b"", "empty"), (b"hello, not a log at all\n" * 10, "not an MCAP"),
                                            (b"\x89MCAP0\r\n", "no /servo/step")])
def test_not_a_log(tmp_path: Path, capsys, content: bytes, needle: str) -> None:
    path = tmp_path / "x.mcap"
    path.write_bytes(content)
    with pytest.raises(LogError, match=needle):
        read_run(path)
    rc, out, err = _cli(["info", str(path)], capsys)
    assert rc == 2 and out == "" and len(err.strip().splitlines()) == 1 and needle in err


def test_missing_file_and_directory(tmp_path: Path, capsys) -> None:
    with pytest.raises(LogError, match="no such file"):
        read_run(tmp_path / "nope.mcap")
    with pytest.raises(LogError, match="directory"):
        read_run(tmp_path)
    assert _cli(["info", str(tmp_path / "nope.mcap")], capsys)[0] == 2


def test_no_servo_step_topic(tmp_path: Path, capsys) -> None:
    from mcap.writer import Writer

    path = tmp_path / "other.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("x", "jsonschema", b"{}")
        cid = w.register_channel("/other", "json", sid)
        for i in range(5):
            w.add_message(cid, i, b"{}", i)
        w.finish()
    with pytest.raises(LogError, match="no /servo/step"):
        read_run(path)
    # vslog info lists a file that is not a run log instead of failing (issue 15)
    rc, out, _ = _cli(["info", str(path), "--json"], capsys)
    info = json.loads(out)
    assert rc == 0 and info["vslog_log"] is False
    assert info["topics"] == [{"topic": "/other", "schema": "x", "schema_encoding": "jsonschema", "encoding": "json",
                               "messages": 5}]
    assert (info["start_time_ns"], info["end_time_ns"]) == (0, 4)


def test_crc_error_in_step_chunk(good: Path, tmp_path: Path, capsys) -> None:
    sc = _chunks(good)
    state = next(c for c in sc.chunks if 1 in (c.channels or ()))  # channel 1 is /servo/step
    bad = _flip(good, tmp_path / "crc.mcap", state.data_offset + state.data_length // 2)
    with pytest.raises(LogError, match="corrupt"):
        read_run(bad)
    rc, out, err = _cli(["info", str(bad)], capsys)
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "corrupt" in err


def test_crc_error_in_image_chunk(good: Path, tmp_path: Path, capsys) -> None:
    sc = _chunks(good)
    image_ids = {cid for cid, ch in sc.channels.items() if ch.topic.endswith("/image")}
    chunk = next(c for c in sc.chunks if c.channels and c.channels <= image_ids)
    bad = _flip(good, tmp_path / "img.mcap", chunk.data_offset + chunk.data_length // 2)
    with pytest.raises(LogError, match="corrupt at byte .*data-section CRC"):
        read_run(bad)  # a closed log's data-section CRC covers the image chunks too
    assert _cli(["info", str(bad)], capsys)[0] == 2  # info names the chunk
    # a truncated log has no data-section CRC: the steps read, the damaged image does not
    cut = tmp_path / "img_cut.mcap"
    cut.write_bytes(bad.read_bytes()[: sc.data_end_at])
    run = read_run(cut)
    assert run.completeness == "truncated" and run.n_steps == 60
    with pytest.raises(LogError, match=f"corrupt at byte {chunk.offset}"):
        for k in range(run.n_images("l")):
            run.image("l", k)


def test_crc_error_in_summary(good: Path, tmp_path: Path) -> None:
    sc = _chunks(good)
    bad = _flip(good, tmp_path / "sum.mcap", sc.footer.summary_start + 12)
    with pytest.raises(LogError, match="summary"):
        read_run(bad)


def test_truncated_file_is_not_bad_input(good: Path, tmp_path: Path, capsys) -> None:
    cut = tmp_path / "cut.mcap"
    data = good.read_bytes()
    cut.write_bytes(data[: len(data) * 2 // 3])
    run = read_run(cut)
    assert run.truncated and 0 < run.n_steps < 60
    assert list(run.arrays["iteration"]) == list(range(run.n_steps))
    assert run.metadata["law"] == "real_stereo" and run.summary == {}
    rc, out, _ = _cli(["info", str(cut)], capsys)
    assert rc == 0 and f"truncated: {run.n_steps} steps readable" in out


def test_cli_bad_file_subprocess_has_no_traceback(tmp_path: Path) -> None:
    path = tmp_path / "junk.mcap"
    path.write_bytes(b"\x00" * 100)
    proc = subprocess.run([sys.executable, "-m", "vslog", "info", str(path)], capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip() == f"vslog info: {path}: not an MCAP file"
