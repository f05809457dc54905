"""Whole, truncated, stopped-early and corrupt logs: the reader tells them apart."""

from __future__ import annotations

from pathlib import Path

import pytest

from vslog.log import McapSink, read_run
from vslog.log.synthetic import synthetic_metadata, synthetic_run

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
