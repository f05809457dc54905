"""Claims 1-2 of docs/theory.md section 5 (and 3-4 on the kinematic backend), on real runs of the loop."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vslog.experiment_file import load_experiment
from vslog.model import invert, so3_exp, so3_log
from vslog.scenario import load_scenario
from vslog.step import BlobStats, Observation, Phase, steps_to_arrays
from vslog.target import load_target
from vslog_sim.experiment import ExperimentConfig, run_experiment
from vslog_sim.kinematic import KinematicBackend, in_cameras


def run(calibration: str, law: str, **cfg):
    scenario = load_scenario(calibration)
    return run_experiment(KinematicBackend(scenario), scenario, ExperimentConfig(law=law, **cfg))


@pytest.fixture(scope="module")
def rough_runs():
    return {law: run("rough", law) for law in ("stacked_mono", "real_stereo")}


def mean_abs_wz_last_100(result, phase=Phase.POSITIONING):
    a = steps_to_arrays(result.steps)
    sel = a["phase"] == phase
    return float(np.abs(a["v_cmd"][sel, 5][-100:]).mean())


def test_rough_stacked_mono_keeps_rolling_and_real_stereo_does_not(rough_runs):
    wz_sm = mean_abs_wz_last_100(rough_runs["stacked_mono"])
    wz_rs = mean_abs_wz_last_100(rough_runs["real_stereo"])
    assert wz_sm > 0.02, f"stacked_mono mean |W_z| over the last 100 positioning steps = {wz_sm:.4f} rad/s"
    assert wz_rs < 1e-9, f"real_stereo mean |W_z| over the last 100 positioning steps = {wz_rs:.2e} rad/s"


def test_rough_leaves_a_persistent_error_offset(rough_runs):
    for law, r in rough_runs.items():
        a = steps_to_arrays(r.steps)
        last = (a["s"] - a["s_star"])[a["phase"] == Phase.POSITIONING][-1]
        # ~8 px vertical mismatch between the images, shared between v_l and v_r
        assert abs(last[1] - last[3]) > 5.0, f"{law}: final error {np.round(last, 2)} px"


def test_rough_stacked_mono_rolls_during_the_secondary_task_only_for_stacked_mono(rough_runs):
    wz = {law: float(np.abs(steps_to_arrays(r.steps)["v_cmd"][:, 5][300:]).mean()) for law, r in rough_runs.items()}
    assert wz["stacked_mono"] > 0.02 and wz["real_stereo"] < 1e-9, f"mean |W_z| in the secondary phase {wz}"


@pytest.mark.parametrize("law", ["real_stereo", "stacked_mono"])
def test_ideal_rig_converges_exponentially_to_s_star(law):
    r = run("ideal", law, secondary_steps=0)
    a = steps_to_arrays(r.steps)
    err = np.linalg.norm(a["s"] - a["s_star"], axis=1)
    assert err[-1] < 0.01, f"{law}: final |s - s*| = {err[-1]:.2e} px"
    # exponential decay with rate lambda = 1 once the linearisation at s* holds (2-9 s)
    t = a["sim_time"][60:270]
    slope = np.polyfit(t, np.log(err[60:270]), 1)[0]
    assert slope == pytest.approx(-1.0, rel=0.05), f"{law}: decay rate {-slope:.3f} /s, expected lambda = 1"
    assert np.abs(a["v_cmd"][-1]).max() < 1e-4


def test_secondary_task_turns_the_rig_around_the_object_at_the_desired_distance(rough_runs):
    r = rough_runs["real_stereo"]
    a = steps_to_arrays(r.steps)
    sec = a["phase"] == Phase.SECONDARY
    z_star = 0.118 * 300 / 80
    dist = np.linalg.norm(a["p_e_true"][sec], axis=1)
    assert np.abs(dist - z_star).max() < 0.01 * z_star, f"distance to the object {dist.min():.4f}..{dist.max():.4f} m"
    poses = [o.world_T["e"] for o in r.memory.observations]
    # P v_sec: only z^2 / (1 + z^2) ~ 16 % of T_x survives as translation (the rest becomes W_y),
    # so the orbit is small: ~5 deg across for the paper's gains (see docs/theory.md)
    turned = max(np.rad2deg(np.linalg.norm(so3_log((invert(poses[300]) @ T)[:3, :3]))) for T in poses[300:])
    assert turned > 3.0, f"the rig turned at most {turned:.1f} deg around the object"
    # kernel vectors v1, v2: T_x produces W_y (T_x = -z W_y), T_y produces W_x (T_y = z W_x)
    v = a["v_cmd"][sec]
    assert np.corrcoef(v[:, 0], v[:, 4])[0, 1] < -0.99 and np.corrcoef(v[:, 1], v[:, 3])[0, 1] > 0.99


def test_disparity_depth_is_close_to_the_true_depth(rough_runs):
    a = steps_to_arrays(rough_runs["real_stereo"].steps)
    rel = np.abs(a["z_hat"] - a["z_true"]) / a["z_true"]
    assert rel.max() < 0.05, f"max relative depth error {rel.max():.3%}"


def test_a_seed_repeats_a_run_exactly_and_noise_depends_on_it():
    a1 = steps_to_arrays(run("rough", "stacked_mono", secondary_steps=30).steps)
    a2 = steps_to_arrays(run("rough", "stacked_mono", secondary_steps=30).steps)
    for k in a1:
        np.testing.assert_array_equal(a1[k], a2[k], err_msg=k)
    scenario = load_scenario("rough")
    noisy = [steps_to_arrays(run_experiment(
        KinematicBackend(scenario, feature_noise_px=0.5), scenario,
        ExperimentConfig(law="real_stereo", seed=seed, secondary_steps=0)).steps)["s"] for seed in (1, 1, 2)]
    np.testing.assert_array_equal(noisy[0], noisy[1])
    assert not np.array_equal(noisy[0], noisy[2])


class BlindFor(KinematicBackend):
    """The kinematic backend with the blob hidden over a range of iterations (our own loop logic)."""

    def __init__(self, scenario, hidden: range):
        super().__init__(scenario)
        self.hidden = hidden

    def _observe(self, v_meas):
        obs = super()._observe(v_meas)
        if self._k in self.hidden:
            obs.blobs = (BlobStats.lost("missing"), obs.blobs[1])
            obs.s = obs.s.copy()
            obs.s[:2] = np.nan
        return obs


def test_lost_features_hold_the_rig_still_and_the_run_resumes():
    scenario = load_scenario("rough")
    r = run_experiment(BlindFor(scenario, range(50, 60)), scenario, ExperimentConfig(secondary_steps=0))
    a = steps_to_arrays(r.steps)
    assert r.stopped_reason is None and len(r.steps) == 300
    assert not a["valid"][50:60].any() and a["valid"][60:].all()
    np.testing.assert_array_equal(a["v_cmd"][50:60], 0.0)
    messages = [e.message for e in r.memory.events]
    assert any("features lost (l: missing)" in m for m in messages)
    assert any("features back after 10" in m for m in messages)


def test_features_lost_for_more_than_a_second_stop_the_run_cleanly():
    scenario = load_scenario("rough")
    r = run_experiment(BlindFor(scenario, range(100, 10_000)), scenario, ExperimentConfig())
    assert r.stopped_reason == "features lost for more than 1 s"
    assert len(r.steps) == 100 + 31  # 30 lost iterations (1 s) are tolerated, the 31st stops
    assert r.memory.events[-1].level == "error"


@pytest.mark.parametrize("interaction", ["desired", "current", "mean"])
@pytest.mark.parametrize("depth", ["estimated", "true"])
@pytest.mark.parametrize("law", ["real_stereo", "stacked_mono"])
def test_lost_features_are_handled_for_every_law_option(law, interaction, depth):
    scenario = load_scenario("rough")
    r = run_experiment(BlindFor(scenario, range(20, 23)), scenario,
                       ExperimentConfig(law=law, interaction=interaction, depth=depth, positioning_steps=60,
                                        secondary_steps=0))
    a = steps_to_arrays(r.steps)
    assert r.stopped_reason is None and not a["valid"][20:23].any() and a["valid"][23:].all()
    np.testing.assert_array_equal(a["v_cmd"][20:23], 0.0)


def test_the_metadata_describes_the_backend_after_its_reset():
    class Seeded(KinematicBackend):
        seed = None

        def reset(self, seed):
            self.seed = seed
            return super().reset(seed)

        def describe(self):
            return {**super().describe(), "seed": self.seed}

    scenario = load_scenario("rough")
    r = run_experiment(Seeded(scenario), scenario, ExperimentConfig(seed=5, positioning_steps=3, secondary_steps=0))
    assert r.memory.metadata["backend"]["seed"] == 5 and r.memory.metadata["seed"] == 5


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 4), st.integers(1, 8), st.integers(0, 2**32 - 1))
def test_the_markers_in_every_camera_at_once_are_each_markers_own_bits(n, k, seed):
    """``in_cameras``, one matmul for k markers, gives each marker's ``c_R_e @ p + c_t_e`` of the
    backend's one-marker path, bit for bit (under every BLAS kernel: a numerics module)."""
    rng = np.random.default_rng(seed)
    c_R_e = np.stack([so3_exp(rng.normal(size=3)) for _ in range(n)])
    c_t_e = rng.normal(scale=0.1, size=(n, 3))
    p_e = rng.normal(size=(k, 3)) * rng.choice([1e-3, 1.0, 1e3], size=(k, 1))
    one_by_one = np.stack([c_R_e @ p + c_t_e for p in p_e])
    np.testing.assert_array_equal(in_cameras(c_R_e, c_t_e, p_e), one_by_one, strict=True)


def _projected_one_by_one(backend: KinematicBackend, obs, rng: np.random.Generator) -> np.ndarray:
    """The features of ``obs``'s markers projected marker by marker, each with its own noise draw
    (how the backend once made them): NaN where a blob is lost."""
    cams = backend.scenario.true.cameras
    c_R_e, c_t_e = np.stack([c.c_T_e[:3, :3] for c in cams]), np.stack([c.c_T_e[:3, 3] for c in cams])
    s = []
    for p, blobs in zip(obs.p_e_true.reshape(-1, 3), obs.marker_blobs, strict=True):
        noise = rng.normal(0.0, backend.feature_noise_px, 2 * len(cams))
        for i, ((x, y, z), cam, blob) in enumerate(zip((c_R_e @ p + c_t_e).tolist(), cams, blobs, strict=True)):
            u, v = cam.fu * x / z + noise[2 * i], cam.fv * y / z + noise[2 * i + 1]
            s += [u, v] if blob.valid else [np.nan, np.nan]
            if blob.valid:
                assert (blob.u, blob.v) == (u, v)
    return np.array(s)


@pytest.mark.parametrize(("experiment", "target"), [("visp-4pts", None), ("three-cameras", "square"),
                                                    (None, "square")])
def test_every_marker_is_projected_and_noised_as_on_its_own(experiment, target):
    """A run of several markers through 1, 2 and 3 cameras, with pixel noise: every step's
    features are the bits of each marker projected on its own with its own draw of the noise,
    in marker order (the stream a draw per marker took)."""
    exp = None if experiment is None else load_experiment(experiment)
    scenario = load_scenario("rough") if exp is None or exp.scenario is None else exp.scenario
    backend = KinematicBackend(scenario, target=load_target(target) if target else exp.target, feature_noise_px=0.7)
    rng = np.random.default_rng(11)
    obs = backend.reset(11)
    assert len(obs.extra_blobs) == 3
    for k in range(25):
        np.testing.assert_array_equal(obs.s, _projected_one_by_one(backend, obs, rng), err_msg=f"step {k}")
        obs = backend.step(np.array([0.02, -0.01, 0.03, 0.05, -0.04, 0.1]))


@settings(max_examples=100, deadline=None)
@given(st.integers(1, 4), st.integers(1, 4), st.data())
def test_an_observation_is_valid_when_every_blob_is_seen_and_every_feature_finite(n, k, data):
    seen = st.booleans().map(lambda ok: BlobStats(True, 1.0, 2.0) if ok else BlobStats.lost("missing"))
    markers = [tuple(data.draw(seen) for _ in range(n)) for _ in range(k)]
    s = np.array(data.draw(st.lists(st.one_of(st.floats(-1e3, 1e3), st.sampled_from([np.nan, np.inf, -np.inf])),
                                    min_size=2 * n * k, max_size=2 * n * k)))
    obs = Observation(sim_time=0.0, s=s, blobs=markers[0], p_e_true=np.zeros(3 * k), extra_blobs=tuple(markers[1:]))
    assert obs.valid == (all(b.valid for m in markers for b in m) and bool(np.isfinite(s).all()))
