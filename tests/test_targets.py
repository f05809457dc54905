"""k-point targets: the TOML format and its checks, the desired features, the kinematic backend
with k markers, the log's per-marker blobs, and real ``vslog run --target`` runs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vslog.log import read_run, step_decoding
from vslog.model import StereoRig, triangulate
from vslog.scenario import load_scenario
from vslog.step import steps_to_arrays
from vslog.target import E_R_O_START, SHIPPED, TargetError, load_target, parse_target
from vslog_sim.experiment import ExperimentConfig, run_experiment
from vslog_sim.kinematic import WORLD_R_E0, KinematicBackend

from .conftest import vslog

NOMINAL = StereoRig(300.0, 450.0, 0.118)
S_STAR = (40.0, 0.0, -40.0, 0.0)


def test_object_frame_is_world_aligned_in_the_kinematic_world():
    np.testing.assert_array_equal(WORLD_R_E0, E_R_O_START.T)


@pytest.mark.parametrize("name, k", [("point", 1), ("pair", 2), ("triangle", 3), ("square", 4)])
def test_shipped_targets_load(name, k):
    t = load_target(name)
    assert t.k == k and t.name == name
    assert len({m.colour.name for m in t.markers}) == k


def test_one_marker_keeps_s_star_as_given():
    s = (35.0, 2.0, -41.0, 2.0)
    np.testing.assert_array_equal(load_target("point").desired_features(NOMINAL, s), s)


@pytest.mark.parametrize("name", ["pair", "triangle", "square"])
def test_desired_features_are_the_nominal_projection_at_the_desired_pose(name):
    t = load_target(name)
    s = t.desired_features(NOMINAL, S_STAR).reshape(-1, 4)
    p = triangulate(NOMINAL, s)  # back to 3D through the nominal rig
    z_star = NOMINAL.baseline * NOMINAL.fu / 80.0
    # the object origin on the rig axis at the one-point distance, its axes as at the start
    np.testing.assert_allclose(p, np.array([0.0, 0.0, z_star]) + t.points_o() @ E_R_O_START.T, atol=1e-12)


def test_a_desired_pose_from_the_file_is_used():
    t = parse_target('[[marker]]\nposition_m = [0, 0.03, 0]\ncolour = "orange"\n'
                     '[[marker]]\nposition_m = [0, -0.03, 0]\ncolour = "green"\n'
                     '[desired]\nobject_in_e_m = [0.01, 0.02, 0.5]\nrotation_deg = [0, 0, 90]\n')
    p = triangulate(NOMINAL, t.desired_features(NOMINAL, S_STAR).reshape(-1, 4))
    # turned 90 deg about the optical axis: the horizontal pair stands vertical
    np.testing.assert_allclose(p, [[0.01, 0.02 - 0.03, 0.5], [0.01, 0.02 + 0.03, 0.5]], atol=1e-12)


MARKER = '[[marker]]\nposition_m = [0, {y}, 0]\ncolour = "{c}"\n'


@pytest.mark.parametrize("text, message", [
    ('name = "empty"\n', "at least one [[marker]]"),
    (MARKER.format(y=0, c="orange") + MARKER.format(y=0.0002, c="green"), "coincide"),
    (MARKER.format(y=0, c="teal"), "unknown colour 'teal'"),
    (MARKER.format(y=0, c="orange") + MARKER.format(y=0.05, c="orange"), "share the colour"),
    (MARKER.format(y=0, c="orange") + "[colours.orange]\nhsv = [3, 200, 0, 255, 0, 255]\n", "colours.orange.hsv"),
    ('[[marker]]\nposition_m = [0, 0]\ncolour = "orange"\n', "must be 3 finite numbers"),
    (MARKER.format(y=0, c="orange") + "wat = 1\n", "unknown key"),
])
def test_bad_target_files_raise(text, message):
    with pytest.raises(TargetError, match=message.replace("[", r"\[").replace("(", r"\(")):
        parse_target(text)


@pytest.mark.parametrize("desired, message", [
    ("object_in_e_m = [0, 0, -0.5]", "behind camera 'left' at the desired pose"),
    ("object_in_e_m = [0.6, 0, 0.45]", "outside camera 'left''s image at the desired pose"),
])
def test_a_desired_pose_out_of_view_raises(desired, message):
    t = parse_target(MARKER.format(y=0.03, c="orange") + MARKER.format(y=-0.03, c="green") + f"[desired]\n{desired}\n")
    with pytest.raises(TargetError, match=message):
        t.desired_features(NOMINAL, S_STAR)


@pytest.mark.parametrize("content, message", [
    (None, "target 'nowhere.toml': not one of point, pair, triangle, square and no such file"),
    (MARKER.format(y=0, c="orange") + MARKER.format(y=0, c="green"), "coincide"),
    (MARKER.format(y=0, c="chartreuse"), "unknown colour 'chartreuse'"),
    (MARKER.format(y=0.03, c="orange") + MARKER.format(y=-0.03, c="green") + "[desired]\nobject_in_e_m = [0, 0, -1]\n",
     "behind camera 'left' at the desired pose"),
    (MARKER.format(y=0.03, c="orange") + MARKER.format(y=-0.03, c="green") + "[desired]\nobject_in_e_m = [0, 1, 0.5]\n",
     "outside camera 'left''s image at the desired pose"),
    (MARKER.format(y=0.03, c="orange") + MARKER.format(y=-0.9, c="green"),
     "outside camera 'left''s image at the start"),
])
def test_bad_targets_are_one_line_exit_2_before_the_run(tmp_path, content, message):
    path = tmp_path / "nowhere.toml"
    if content is not None:
        path = tmp_path / "t.toml"
        path.write_text(content)
    out = vslog("run", "--backend", "kinematic", "--target", str(path) if content else "nowhere.toml",
                "--out", str(tmp_path / "o"))
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], out.stderr
    assert not (tmp_path / "o").exists()  # nothing written


# -- the kinematic backend with k markers ------------------------------------------------------
def test_kinematic_projects_every_marker_through_the_true_rig():
    scenario = load_scenario("rough")
    t = load_target("square")
    b = KinematicBackend(scenario, target=t)
    obs = b.reset(0)
    p = obs.p_e_true.reshape(-1, 3)
    np.testing.assert_allclose(p, t.points_e(scenario.object_in_e), atol=1e-12)
    np.testing.assert_allclose(obs.s.reshape(-1, 4), scenario.true.project(p), atol=1e-12)
    assert len(obs.marker_blobs) == 4 and obs.valid
    for (bl, br), s in zip(obs.marker_blobs, obs.s.reshape(-1, 4), strict=True):
        assert (bl.u, bl.v, br.u, br.v) == tuple(s)
    assert b.describe()["feature"] == "centroid" and "projected" in b.describe()["feature_note"]


def test_kinematic_noise_is_seeded_and_per_feature():
    scenario = load_scenario("ideal")
    t = load_target("triangle")
    s = [KinematicBackend(scenario, target=t, feature_noise_px=0.5).reset(3).s for _ in range(2)]
    np.testing.assert_array_equal(s[0], s[1])
    clean = KinematicBackend(scenario, target=t).reset(3).s
    d = s[0] - clean
    assert np.all(d != 0) and np.all(np.abs(d) < 5 * 0.5)


def test_one_lost_marker_invalidates_the_step():
    scenario = load_scenario("ideal")
    t = parse_target(MARKER.format(y=0, c="orange") + MARKER.format(y=-0.25, c="green"))  # marker 1 near the right edge
    b = KinematicBackend(scenario, target=t)
    assert b.reset(0).valid
    obs = b.step(np.array([0.0, 0.0, 0.0, 0.0, -12.0, 0.0]))  # pan: the image moves right by ~120 px
    assert obs.blobs[0].valid and obs.blobs[1].valid
    assert obs.extra_blobs[0][0].reason == "touches border" and not obs.valid
    assert np.isnan(obs.s[4:6]).all() and np.isfinite(obs.s[:4]).all()


def test_the_log_carries_every_marker_and_reads_back_both_ways(tmp_path):
    from vslog.log import McapSink

    scenario = load_scenario("rough")
    t = load_target("square")
    cfg = ExperimentConfig(law="real_stereo", s_star=tuple(t.desired_features(scenario.nominal, S_STAR)),
                           positioning_steps=20, secondary_steps=10)
    path = tmp_path / "r.mcap"
    result = run_experiment(KinematicBackend(scenario, target=t), scenario, cfg, [McapSink(path)])
    expected = steps_to_arrays(result.steps)
    run = read_run(path)
    for name in ("s", "s_star", "p_e_true", "L", "markers_u", "markers_valid", "blob_u"):
        np.testing.assert_array_equal(run.arrays[name], expected[name], err_msg=name)
    assert run.arrays["markers_u"].shape == (30, 4, 2) and run.arrays["s"].shape == (30, 16)
    np.testing.assert_array_equal(run.arrays["markers_u"][:, :, 0], run.arrays["s"][:, 0::4])
    np.testing.assert_array_equal(run.arrays["markers_reason"], np.full((30, 4, 2), ""))
    steps = list(run.iter_steps())
    assert steps[5].extra_blobs == result.steps[5].extra_blobs
    # the per-message decoder (used when the column view cannot be) agrees with the column one
    datas = [s for s in _step_bytes(path)]
    slow, _ = step_decoding._decode_each(datas)
    fast, _ = step_decoding._decode_columns(datas)
    for name in ("markers_u", "markers_valid", "markers_reason", "blob_u", "s"):
        np.testing.assert_array_equal(slow[name], fast[name], err_msg=name)
    assert run.metadata["target"]["name"] == "square" and run.metadata["target"]["k"] == 4


def _step_bytes(path: Path) -> list[bytes]:
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return [m.data for _, c, m in make_reader(f).iter_messages(topics=["/servo/step"])]


def test_one_point_steps_have_no_marker_fields(tmp_path):
    from vslog.log import McapSink

    scenario = load_scenario("rough")
    cfg = ExperimentConfig(positioning_steps=5, secondary_steps=0)
    path = tmp_path / "p.mcap"
    run_experiment(KinematicBackend(scenario, target=load_target("point")), scenario, cfg, [McapSink(path)])
    from vslog.log.proto.vslog import servo_step_pb2 as pb

    for data in _step_bytes(path):
        m = pb.ServoStep.FromString(data)
        assert len(m.blobs_left) == 0 and len(m.blobs_right) == 0
    run = read_run(path)
    assert not any(k.startswith("markers_") for k in run.arrays) and "target" not in run.metadata


def test_default_target_log_equals_no_target(tmp_path):
    """``--target point`` is today's experiment: the same step messages as a backend without a target."""
    from vslog.log import McapSink

    scenario = load_scenario("rough")
    cfg = ExperimentConfig(positioning_steps=30, secondary_steps=20)
    paths = []
    for i, target in enumerate((None, load_target("point"))):
        paths.append(tmp_path / f"{i}.mcap")
        run_experiment(KinematicBackend(scenario, target=target, feature_noise_px=0.3), scenario, cfg,
                       [McapSink(paths[-1])])
    assert _step_bytes(paths[0]) == _step_bytes(paths[1])


@pytest.mark.parametrize("name", SHIPPED)
def test_every_shipped_target_runs_end_to_end_on_the_kinematic_backend(tmp_path, name):
    out = vslog("run", "--backend", "kinematic", "--target", name, "--positioning-steps", "300", "--secondary-steps",
                "30", "--calibration", "ideal", "--out", str(tmp_path), "--no-progress")
    assert out.returncode == 0, out.stderr
    k = load_target(name).k
    for law in ("real_stereo", "stacked_mono"):
        run = read_run(tmp_path / f"{law}.mcap")
        assert run.arrays["s"].shape == (330, 4 * k) and run.arrays["p_e_true"].shape == (330, 3 * k)
        err = run.arrays["s"][299] - run.arrays["s_star"][299]
        assert np.abs(err).max() < 0.05, (law, err)  # the ideal rig converges on every marker


def test_feature_option_is_recorded(tmp_path):
    out = vslog("run", "--backend", "kinematic", "--feature", "bbox_center", "--law", "real_stereo",
                "--positioning-steps", "3", "--secondary-steps", "0", "--out", str(tmp_path), "--no-progress")
    assert out.returncode == 0, out.stderr
    backend = read_run(tmp_path / "real_stereo.mcap").metadata["backend"]
    assert backend["feature"] == "bbox_center" and "projected" in backend["feature_note"]


@pytest.mark.parametrize("k", [1, 4, 8])
def test_the_run_table_gives_a_row_per_marker_or_the_norm_per_marker(k):
    """The final-error row of ``vslog run``'s table: a point's 4 features; up to six markers a row
    per marker; beyond, one row of the error norm per marker (a table as wide as a terminal)."""
    from types import SimpleNamespace

    from vslog.cli._run_table import MAX_MARKER_ROWS, summary_rows

    err = [float(i) for i in range(4 * k)]
    result = SimpleNamespace(config=SimpleNamespace(s_star=(0.0,) * (4 * k)), summary={
        "steps": 3, "real_time_factor": 2.0, "positioning": {"final_error_px": err, "roll_rate_rad_s_last_100": 0.0},
        "secondary": {}})
    rows = {key: v for key, v in summary_rows(result, None).items() if key.startswith("final error")}
    if k == 1:
        assert rows == {"final error, positioning (px)": "(+0.00, +1.00, +2.00, +3.00)"}
    elif k <= MAX_MARKER_ROWS:
        assert len(rows) == k and rows["final error, positioning, marker 1 (px)"] == "(+4.00, +5.00, +6.00, +7.00)"
    else:
        (key, value), = rows.items()
        assert key == f"final error norm per marker 0-{k - 1}, positioning (px)"
        assert value.strip("()").split(", ")[1] == f"{np.linalg.norm(err[4:8]):.2f}"
    assert max(len(v) for v in rows.values()) <= 60
