"""The agreement check flags a controller/analysis disagreement, and only then."""

from __future__ import annotations

import numpy as np
import pytest

from vslog.errors import BadInput
from vslog_analysis import analyze, check_agreement, recompute

from .test_analysis_claims import kinematic_run


@pytest.mark.parametrize("name, index, delta", [("W", (40, 1, 4), 1e-3), ("L", (7, 3, 0), 0.5),
                                                ("v_cmd", (299, 5), 1e-4), ("e1", (10, 0), 1e-3),
                                                ("v_ker", (500, 2), 1e-5), ("z_hat", (3,), 1e-4)])
def test_tampered_logged_quantity_is_flagged(name, index, delta) -> None:
    run = kinematic_run("stacked_mono")
    rec = recompute(run)
    assert check_agreement(run, rec).ok
    run.arrays[name][index] += delta
    agr = check_agreement(run, rec)
    assert not agr.ok and agr.mismatches == [name]
    assert agr.items[name].max_abs_diff == pytest.approx(delta, rel=1e-6)
    assert "DISAGREE" in agr.summary_line()


def test_model_mismatch_in_metadata_is_loud() -> None:
    """The metadata claims another nominal focal length than the controller used: L, W and the command differ."""
    run = kinematic_run("real_stereo")
    rig = run.metadata["nominal_rig"]
    run.metadata = {**run.metadata, "nominal_rig": {**rig, "left": {**rig["left"], "fu": 310.0}}}
    a = analyze(run)
    assert not a.agreement.ok and {"L", "v_cmd"} <= set(a.agreement.mismatches)
    assert a.json["agreement"]["ok"] is False
    assert a.json["notes"][0].startswith("AGREEMENT CHECK FAILED")


def test_a_different_W_shape_is_a_mismatch() -> None:
    run = kinematic_run("real_stereo")
    run.arrays["W"] = np.zeros((run.n_steps, 4, 6))
    agr = check_agreement(run, recompute(run))
    assert "W" in agr.mismatches and "shape" in agr.items["W"].detail


def test_missing_logged_arrays_are_not_checked_and_said_so() -> None:
    run = kinematic_run("real_stereo")
    del run.arrays["W"], run.arrays["L"]
    a = analyze(run)
    assert a.agreement.ok and set(a.agreement.not_logged) == {"W", "L"}
    assert any("not checked: L, W" in n for n in a.json["notes"])


@pytest.mark.parametrize("edit, message", [
    (lambda r: r.metadata.pop("law"), "the log does not name its law"),
    (lambda r: r.metadata.pop("nominal_rig"), "no 'nominal_rig'"),
    (lambda r: r.metadata.update(nominal_rig={"baseline": 0.1}), "not a calibration the analysis knows"),
    (lambda r: r.metadata["config"].update(interaction="sideways"), "interaction='sideways'"),
    (lambda r: r.arrays.pop("s"), "missing /servo/step"),
    (lambda r: r.arrays.update(s=np.zeros((r.n_steps, 8))), "config s_star must hold 8 features"),
    (lambda r: r.arrays.update(s=np.zeros((r.n_steps, 6))), "s must hold 4 features per point"),
])
def test_runs_the_analysis_does_not_know_are_bad_input(edit, message) -> None:
    run = kinematic_run("stacked_mono", secondary_steps=10)
    run.metadata = {**run.metadata, "config": dict(run.metadata["config"])}
    run.law = ""
    edit(run)
    with pytest.raises(BadInput, match=message.replace("(", r"\(").replace("?", r"\?")):
        run.validated()


def test_a_log_without_a_vslog_controller_says_what_could_not_be_checked(tmp_path) -> None:
    """A loop of the user's own, logged with McapSink (no ``controller`` record): its commands are
    compared with vslog's rebuild all the same, and a difference says what could not be checked,
    not that a controller is wrong; ``vslog report`` exits 0. The same log claiming vslog's
    controller of its law is a real disagreement (exit 1)."""
    from vslog.cli import main
    from vslog.log.synthetic import synthetic_metadata, write_synthetic_log

    own = write_synthetic_log(tmp_path / "own.mcap", 40)
    a = analyze(own)
    assert not a.agreement.ok and not a.agreement.controller_recorded and not a.agreement.failed
    assert a.json["agreement"]["controller_recorded"] is False
    line = a.agreement.summary_line()
    assert line.startswith("not checked: the log records no vslog controller") and "DISAGREE" not in line
    assert not any("AGREEMENT CHECK FAILED" in n for n in a.json["notes"])
    assert main(["report", str(own), "--no-figures", "--out", str(tmp_path / "own_report")]) == 0
    md = (tmp_path / "own_report" / "report.md").read_text()
    assert "DISAGREE" not in md and "not checked (the log records no vslog controller)" in md

    claimed = write_synthetic_log(tmp_path / "claimed.mcap", 40,
                                  metadata={**synthetic_metadata(), "controller": {"law": "real_stereo"}})
    b = analyze(claimed)
    assert b.agreement.failed and "DISAGREE" in b.agreement.summary_line()
    assert main(["report", str(claimed), "--no-figures", "--out", str(tmp_path / "claimed_report")]) == 1
