"""A log written by vslog's first release format (tests/data/v1_real_stereo.mcap: a 30 + 30 step
robosuite run, one stereo pair every 30 steps, JPEG quality 20) still reads, and reports exactly
as that version reported it (tests/data/v1_real_stereo.report.json, written by ``vslog report
--json`` of the same version)."""

from __future__ import annotations

import json
import math
from pathlib import Path

from vslog.log import inspect_log, read_run

DATA = Path(__file__).parent / "data"
LOG = DATA / "v1_real_stereo.mcap"
#: keys the report gained after the log was written (the rest must be unchanged)
ADDED_KEYS = {"completeness", "ground_truth", "not_available"}
#: angles (deg) that are 0 in theory: their values are rounding noise, ~1e-9 deg from the SVDs of
#: that version, ~1e-14 from the Jacobi SVD; they must stay noise (both below NOISE_DEG)
ZERO_IN_THEORY = {".kernel_vs_eq6_max_angle_deg",
                  *(f".kernel_sm_vs_st_angles_deg.{k}[0]" for k in ("min", "max", "final"))}
NOISE_DEG = 1e-6


def _same(a, b, where: str = "") -> list[str]:
    """Differences of two JSON values (floats to 1e-9 relative: the summation order of BLAS)."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = [f"{where}.{k}: only in one" for k in set(a) ^ set(b)]
        for k in set(a) & set(b):
            out += _same(a[k], b[k], f"{where}.{k}")
        return out
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{where}: lengths {len(a)} != {len(b)}"]
        return [d for i, (x, y) in enumerate(zip(a, b, strict=True)) for d in _same(x, y, f"{where}[{i}]")]
    if where in ZERO_IN_THEORY:
        return [] if abs(a) < NOISE_DEG and abs(b) < NOISE_DEG else [f"{where}: {a!r}, {b!r} not both noise"]
    if isinstance(a, float) and isinstance(b, float) and not isinstance(a, bool):
        return [] if math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12) else [f"{where}: {a!r} != {b!r}"]
    return [] if a == b else [f"{where}: {a!r} != {b!r}"]


def test_old_log_reads() -> None:
    run = read_run(LOG)
    assert run.n_steps == 60 and run.law == "real_stereo"
    assert run.completeness == "complete" and run.stopped_reason is None
    assert [run.n_images(c) for c in ("l", "r")] == [2, 2]
    assert run.image("l", 1).ndim == 3
    info = inspect_log(LOG)
    assert info["steps"] == 60 and not info["truncated"]


def test_old_log_reports_identically() -> None:
    from vslog_analysis import report_json

    expected = json.loads((DATA / "v1_real_stereo.report.json").read_text())
    got = json.loads(json.dumps(report_json(LOG)))  # as the CLI prints it
    assert Path(got["source"]).name == Path(expected["source"]).name
    got["source"] = expected["source"]
    assert got["completeness"] == "complete"
    for k in ADDED_KEYS:
        got.pop(k)
    assert _same(got, expected) == []
