"""RobosuiteBackend: camera model, images, vision at start, twist tracking, determinism, closed loop.

One rendering backend for the module (robosuite/MuJoCo: one env and GL context at a time is the
safe pattern, see docs/simulation.md section 7); the ideal-rig and no-render checks make and close their own.
"""

from __future__ import annotations

import numpy as np
import pytest

pytestmark = pytest.mark.robosuite

pytest.importorskip("vslog_sim.robosuite")  # sets MUJOCO_GL=egl before mujoco is imported

from vslog.model import invert, make_transform, so3_exp, transform_points, translation  # noqa: E402
from vslog.scenario import load_scenario  # noqa: E402
from vslog.vision import BlobDetector, HsvRange  # noqa: E402
from vslog_sim.backend import DT, Backend  # noqa: E402
from vslog_sim.robosuite.backend import RobosuiteBackend  # noqa: E402
from vslog_sim.robosuite.env import RIG_OFFSET  # noqa: E402

#: the scene's self-lit blue marker (RGB 0, 0.2, 1: hue ~113 in OpenCV units)
MARKER = BlobDetector(hsv=HsvRange(h_lo=105, h_hi=122, s_lo=150, v_lo=100), min_area=3)
S_STAR = np.array([40.0, 0.0, -40.0, 0.0])


@pytest.fixture(scope="module")
def rough():
    b = RobosuiteBackend(load_scenario("rough"))
    yield b
    b.close()


def marker_errors(backend: RobosuiteBackend, points_e: np.ndarray) -> np.ndarray:
    """Pixel error |measured - PinholeCamera.project| of the marker at each point of F_e, per camera."""
    backend.reset(0)
    world_T_e = backend.world_poses()["e"]
    errs = []
    try:
        for p_e in points_e:
            backend.set_marker(transform_points(world_T_e, p_e))
            images = backend.render_images()
            for side, cam in (("l", backend.rig.left), ("r", backend.rig.right)):
                blob = MARKER(images[side])
                assert blob.valid, f"marker at {p_e} not found in {side}: {blob.reason}"
                uv, _ = cam.project(p_e)
                errs.append(np.hypot(blob.u - uv[0], blob.v - uv[1]))
    finally:
        backend.set_marker(None)
    return np.array(errs)


MARKER_POINTS = np.array([[0.0, 0.0, 0.5], [0.12, -0.09, 0.55], [-0.15, 0.10, 0.45], [0.2, 0.15, 0.7],
                          [-0.25, -0.2, 0.8], [0.02, 0.05, 0.35]])


def test_is_a_backend(rough):
    assert isinstance(rough, Backend)
    assert rough.name == "robosuite" and rough.dt == DT == 1 / 30
    d = rough.describe()
    assert d["substeps"] == 20 and d["timestep_s"] == pytest.approx(1 / 600, abs=1e-15)
    assert d["robosuite"] == "1.5.2" and d["mujoco"].startswith("3.3")
    assert np.array(d["joint_limits_rad"]).shape == (7, 2)


def test_rendered_marker_lands_where_the_true_rough_cameras_project_it(rough):
    errs = marker_errors(rough, MARKER_POINTS)
    assert errs.max() < 1.0, f"marker reprojection errors (px): {np.round(errs, 3)}"


def test_rendered_marker_ideal_rig():
    b = RobosuiteBackend(load_scenario("ideal"))
    try:
        errs = marker_errors(b, MARKER_POINTS)
    finally:
        b.close()
    assert errs.max() < 1.0, f"marker reprojection errors (px): {np.round(errs, 3)}"


def test_images_are_right_side_up_and_not_mirrored(rough):
    o = rough.reset(0)
    assert o.images["l"].shape == (480, 640, 3) and o.images["l"].dtype == np.uint8
    world_T_e = o.world_T["e"]
    ahead = world_T_e[:3, 3] + 0.5 * world_T_e[:3, 2]
    up, world_right = np.array([0.0, 0.0, 0.1]), np.cross(world_T_e[:3, 2], [0.0, 0.0, 1.0]) * 0.1
    try:
        rough.set_marker(ahead + up)  # above the optical axes in the world: upper half of the image
        above = [MARKER(im) for im in rough.render_images().values()]
        rough.set_marker(ahead + world_right)  # to the right of the rig, seen from behind it
        right = [MARKER(im) for im in rough.render_images().values()]
    finally:
        rough.set_marker(None)
    assert all(b.valid and b.v < -50 for b in above), above
    assert all(b.valid and b.u > 10 for b in right), right  # 0.1 m right at 0.5 m: u_l ~ 95, u_r ~ 25
    assert right[0].u - right[1].u > 50  # positive disparity: "l" is the left camera


def test_frames_are_consistent(rough):
    o = rough.reset(0)
    T = o.world_T
    np.testing.assert_allclose(T["l"], T["e"] @ rough.rig.e_T_l, atol=1e-9)
    np.testing.assert_allclose(T["r"], T["e"] @ rough.rig.e_T_r, atol=1e-9)
    flange_T_e = translation(0, 0, RIG_OFFSET) @ make_transform(so3_exp(np.array([0, 0, np.pi])))
    np.testing.assert_allclose(T["e"], T["flange"] @ flange_T_e, atol=1e-9)
    np.testing.assert_allclose(o.p_e_true, transform_points(invert(T["e"]), T["object"][:3, 3]), atol=1e-12)


def test_object_blob_at_start_is_near_the_projection_of_the_true_point(rough):
    o = rough.reset(0)
    sc = rough.scenario
    np.testing.assert_allclose(o.p_e_true, sc.object_in_e, atol=1e-9)
    assert o.valid, o.blobs
    err = o.s - sc.true.project(o.p_e_true)
    assert np.abs(err).max() < 1.5, f"blob centroid - projection of p_e_true (px): {np.round(err, 3)}"
    for b in o.blobs:
        assert 500 < b.area < 3000 and 0.4 < b.aspect_ratio <= 1.0
    assert o.q.shape == (7,) and o.qdot.shape == (7,) and o.q_limits.shape == (7, 2)
    assert o.sim_time == 0.0 and np.all(o.v_meas == 0)


def test_twist_tracking_on_a_sinusoid(rough):
    rough.reset(0)
    amp = np.array([0.05, 0.04, 0.05, 0.15, 0.15, 0.2])
    cmd, meas = [], []
    for k in range(60):
        v = amp * np.sin(2 * np.pi * 0.5 * k * DT + np.arange(6))
        o = rough.step(v)
        cmd.append(v)
        meas.append(o.v_meas)
    cmd, meas = np.array(cmd), np.array(meas)
    err = meas - cmd
    lin = np.sqrt(np.mean(np.sum(err[:, :3] ** 2, 1)))
    ang = np.sqrt(np.mean(np.sum(err[:, 3:] ** 2, 1)))
    gain = np.sum(meas * cmd, 0) / np.sum(cmd * cmd, 0)
    assert lin < 0.004 and ang < 0.008, f"RMS twist error: {lin * 1e3:.2f} mm/s, {ang * 1e3:.2f} mrad/s"
    np.testing.assert_allclose(gain, 1.0, atol=0.05)
    assert o.sim_time == pytest.approx(60 * DT)


def test_runs_repeat_exactly(rough):
    def run(seed):
        o = rough.reset(seed)
        out = [o.s]
        for k in range(15):
            o = rough.step(np.array([0.02, -0.01, 0.05, 0.05, -0.03, 0.1]) * np.cos(k / 5))
            out += [o.s, o.q, o.v_meas]
        return np.concatenate(out)

    a = run(0)
    np.testing.assert_array_equal(a, run(0))
    np.testing.assert_array_equal(a, run(7))  # the seed jitters nothing


def test_logged_runs_repeat_bit_for_bit(rough, tmp_path):
    """Two closed-loop runs of a seed (concurrent cameras, MCAP log with JPEG frames) write the
    same ``/servo/step`` messages, byte for byte, read back with the plain ``mcap`` reader."""
    from mcap.reader import make_reader

    from vslog.log import McapSink
    from vslog_sim.experiment import ExperimentConfig, run_experiment

    cfg = ExperimentConfig(law="stacked_mono", positioning_steps=40, secondary_steps=20, seed=3)
    messages = []
    for name in ("a", "b"):
        run_experiment(rough, rough.scenario, cfg, [McapSink(tmp_path / f"{name}.mcap")])
        with open(tmp_path / f"{name}.mcap", "rb") as f:
            messages.append([m.data for _, _, m in make_reader(f).iter_messages(topics=["/servo/step"])])
    assert len(messages[0]) == cfg.steps
    assert messages[0] == messages[1]


def test_its_log_names_the_backend_under_the_documented_key(rough, tmp_path, capsys):
    """``backend.name`` = "robosuite" in the metadata (docs/log-format.md), as the kinematic
    backend writes it: ``vslog info`` shows it, ``compare`` lines the two up key by key."""
    from vslog.cli import main
    from vslog.log import McapSink, read_run
    from vslog_sim.experiment import ExperimentConfig, run_experiment

    assert rough.describe()["name"] == "robosuite" and "backend" not in rough.describe()
    path = tmp_path / "r.mcap"
    run_experiment(rough, rough.scenario, ExperimentConfig(positioning_steps=2, secondary_steps=0), [McapSink(path)])
    assert read_run(path).metadata["backend"]["name"] == "robosuite"
    assert main(["info", str(path)]) == 0
    row = next(line for line in capsys.readouterr().out.splitlines() if line.strip().startswith("backend"))
    assert row.split()[:2] == ["backend", "robosuite"], row


def test_closed_loop_error_decreases(rough):
    from vslog.control import make_law

    law = make_law("real_stereo", rough.scenario.nominal, S_STAR)
    command = lambda s: law.command(s).v  # noqa: E731
    o = rough.reset(0)
    errs = [np.linalg.norm(o.s - S_STAR)]
    for _ in range(60):
        o = rough.step(command(o.s))
        assert o.valid, o.blobs
        errs.append(np.linalg.norm(o.s - S_STAR))
    errs = np.array(errs)
    assert errs[-1] < 0.4 * errs[0], f"error norm (px) every 10 steps: {np.round(errs[::10], 2)}"
    assert np.all(np.diff(errs) < 0.2), "the error must decrease (up to pixel noise)"


def test_without_rendering_features_are_projections():
    sc = load_scenario("rough")
    b = RobosuiteBackend(sc, render=False)
    try:
        o = b.reset(0)
        assert o.images is None and o.valid
        np.testing.assert_allclose(o.s, sc.true.project(o.p_e_true), atol=1e-12)
        o = b.step(np.array([0.0, 0.0, 0.05, 0.0, 0.0, 0.0]))
        np.testing.assert_allclose(o.s, sc.true.project(o.p_e_true), atol=1e-12)
        assert o.p_e_true[2] < sc.object_in_e[2]  # moved toward the object
        stages = {"twist", "physics", "cameras", "render_l", "render_r", "vision_l", "vision_r"}
        assert set(b.last_stage_ms) == stages
        assert b.last_stage_ms["physics"] > 0 and b.last_stage_ms["cameras"] == b.last_stage_ms["render_l"] == 0
        assert set(b.stage_medians()) == stages | {"total"}
    finally:
        b.close()


def test_image_size_must_match_the_cameras():
    with pytest.raises(ValueError, match="image_size"):
        RobosuiteBackend(load_scenario("rough"), image_size=(320, 240))


def test_zero_twist_holds_the_pose_against_gravity(rough):
    """The patched JOINT_VELOCITY controller adds the bias torques: without them the arm sags."""
    o0 = rough.reset(0)
    for _ in range(30):
        o = rough.step(np.zeros(6))
    np.testing.assert_allclose(o.q, o0.q, atol=1e-3)
    assert np.abs(o.v_meas).max() < 1e-3
    np.testing.assert_allclose(o.world_T["e"], o0.world_T["e"], atol=1e-3)


@pytest.fixture(scope="module")
def short_runs(rough):
    """Both laws on the rough rig, 200 positioning + 90 secondary iterations, one backend."""
    from vslog.step import steps_to_arrays
    from vslog_sim.experiment import ExperimentConfig, run_experiment

    out = {}
    for law in ("stacked_mono", "real_stereo"):
        r = run_experiment(rough, rough.scenario, ExperimentConfig(law=law, positioning_steps=200, secondary_steps=90))
        assert r.stopped_reason is None
        out[law] = steps_to_arrays(r.steps)
    return out


def test_the_arm_reproduces_the_persistent_roll_of_stacked_mono_only(short_runs):
    """Claim 2-3 on the PA-10: stacked mono keeps W_z, real stereo drives it to zero (commanded
    and measured twist alike)."""
    wz = {law: float(np.abs(a["v_cmd"][150:200, 5]).mean()) for law, a in short_runs.items()}
    wz_meas = {law: float(np.abs(a["v_meas"][150:200, 5]).mean()) for law, a in short_runs.items()}
    assert wz["stacked_mono"] > 0.02 and wz["real_stereo"] < 1e-9, f"mean |W_z| commanded, steps 150-200: {wz}"
    assert wz_meas["stacked_mono"] > 0.02 and wz_meas["real_stereo"] < 0.002, f"measured: {wz_meas}"
    sec = {law: float(np.abs(a["v_cmd"][200:, 5]).mean()) for law, a in short_runs.items()}
    assert sec["stacked_mono"] > 0.02 and sec["real_stereo"] < 1e-9, f"mean |W_z| in the secondary task: {sec}"


def test_the_arm_turns_around_the_object_keeping_it_centred(short_runs):
    a = short_runs["real_stereo"]
    err = a["s"][200:] - a["s_star"][200:]
    dist = np.linalg.norm(a["p_e_true"][200:], axis=1)
    assert np.abs(err).max() < 15.0, f"max feature error during the secondary task {np.abs(err).max():.1f} px"
    assert dist.max() - dist.min() < 0.02, f"distance to the object {dist.min():.3f}..{dist.max():.3f} m"
    v = a["v_cmd"][200:]
    assert np.corrcoef(v[:, 0], v[:, 4])[0, 1] < -0.95, "T_x must come with W_y (kernel vector v2)"
    depth_err = np.abs(a["z_hat"] - a["z_true"]) / a["z_true"]
    assert depth_err.max() < 0.05, f"disparity depth error up to {depth_err.max():.1%}"
