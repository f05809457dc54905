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
ADDED_KEYS = {"completeness", "ground_truth", "not_available", "agreement.controller_recorded", "convergence"}

# How precisely each number must match, by the method that makes it (the stored report was made on
# an Intel Xeon; this test must pass on any x86-64 or arm64 CPU, whichever BLAS kernel numpy's
# OpenBLAS picks there and with any number of BLAS threads):
#
# * EXACT_RTOL: every number made by direct arithmetic (features, errors, twists, means, RMS,
#   ranks, singular values, the fits' r2): only the summation order of BLAS can move these, by
#   about 1e-13 relative (measured across the Haswell, Zen and Sandybridge kernels).
# * FITTED: the positioning fits' time constants and offsets. Each is the minimiser of a residual
#   found by a bounded Brent search on log tau (vslog_analysis.fits). At a minimum the residual is
#   flat: a rounding change of relative size eps in its values moves the minimiser by about
#   sqrt(eps) (1.5e-8) times the fit's conditioning, and the offsets follow tau. Measured against
#   the stored report: up to 6.2e-7 relative (Sandybridge kernel, AMD EPYC). FIT_RTOL = 1e-5 is
#   16 times that, and still far below what any change of a fit's model or samples does (1e-3 and
#   more).
# * ZERO_IN_THEORY: angles (deg) that are 0 in theory: their values are rounding noise, ~1e-9 deg
#   from the SVDs of that version, ~1e-14 from the Jacobi SVD; they must stay noise (both below
#   NOISE_DEG). Residuals of identities and the agreement check's differences are noise too, near
#   1e-17 absolute: EXACT's ABS_TOL covers them.
EXACT_RTOL, ABS_TOL = 1e-9, 1e-12
FIT_RTOL = 1e-5
FITTED = {f".phases.positioning.{k}" for k in ("time_constant_s", "time_constant_ratio", "velocity_time_constant_s",
                                               "offset_norm_px", *(f"offset_px[{i}]" for i in range(4)))}
ZERO_IN_THEORY = {".kernel_vs_eq6_max_angle_deg",
                  *(f".kernel_sm_vs_st_angles_deg.{k}[0]" for k in ("min", "max", "final"))}
NOISE_DEG = 1e-6


def _same(a, b, where: str = "") -> list[str]:
    """Differences of two JSON values, each float at the precision of its method (above)."""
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
        rtol = FIT_RTOL if where in FITTED else EXACT_RTOL
        return [] if math.isclose(a, b, rel_tol=rtol, abs_tol=ABS_TOL) else [f"{where}: {a!r} != {b!r}"]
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
    for key in ADDED_KEYS:
        *parents, last = key.split(".")
        holder = got
        for p in parents:
            holder = holder[p]
        holder.pop(last)
    assert _same(got, expected) == []


def test_the_fitted_keys_are_in_the_report_and_nothing_else_is_loose() -> None:
    """FITTED names keys of the stored report (a renamed key would silently be compared exactly,
    or not at all), and a fitted number off by more than FIT_RTOL is still caught."""
    expected = json.loads((DATA / "v1_real_stereo.report.json").read_text())
    pos = expected["phases"]["positioning"]
    for key in FITTED:
        name, _, index = key.removeprefix(".phases.positioning.").partition("[")
        assert name in pos and (not index or int(index[:-1]) < len(pos[name])), key
    moved = json.loads(json.dumps(expected))
    moved["phases"]["positioning"]["time_constant_s"] *= 1 + 10 * FIT_RTOL
    moved["phases"]["positioning"]["final_error_norm_px"] *= 1 + 10 * EXACT_RTOL
    assert sorted(_same(moved, expected)) == [
        f".phases.positioning.final_error_norm_px: {moved['phases']['positioning']['final_error_norm_px']!r} != "
        f"{pos['final_error_norm_px']!r}",
        f".phases.positioning.time_constant_s: {moved['phases']['positioning']['time_constant_s']!r} != "
        f"{pos['time_constant_s']!r}"]
