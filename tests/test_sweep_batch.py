"""The batched kinematic engine against the single-run loop (`vslog run --backend kinematic`):
the same step arrays and the same report numbers, run by run, noise and lost features included."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from vslog.keys import flatten
from vslog.scenario import load_scenario
from vslog.step import steps_to_arrays
from vslog_analysis import RunData, analyze
from vslog_sim.experiment import ExperimentConfig, run_experiment
from vslog_sim.kinematic import KinematicBackend
from vslog_sim.kinematic_batch import BatchRun, batch_key, run_batch
from vslog_sim.sweep_tasks import batch_run_data

RTOL = 1e-9
#: Absolute floor for report numbers that are zero in exact arithmetic: the principal angles
#: between kernels come out as up to ~1e-7 deg of rounding noise from step arrays equal to ~1e-13.
ATOL_REPORT = 1e-8
ATOL_ANGLE_DEG = 1e-6
#: The exponential fits minimise a sum of squares, flat at its minimum: inputs equal to 1e-13 move
#: the minimiser by ~sqrt(eps) and more on noisy runs (the fit's own reproducibility, whatever the engine).
FIT_KEYS = ("time_constant", "fit_r2", "offset_px", "offset_norm_px")
RTOL_FIT = 1e-4


def _close(a, b) -> bool:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape:
        return False
    scale = max(1.0, float(np.nanmax(np.abs(a))) if a.size and np.isfinite(a).any() else 1.0)
    return bool(np.array_equal(np.isnan(a), np.isnan(b))
                and np.all(np.abs(np.nan_to_num(a) - np.nan_to_num(b)) <= RTOL * scale))


def _perturbed(right_rot_x: float, right_dy: float):
    base = load_scenario("rough")
    from vslog.model import StereoRig

    true = StereoRig.perturbed(base.nominal, left_f=(306.0, 441.0), right_offset_m=(0.0, right_dy, 0.0),
                               right_rotation_deg=(right_rot_x, 0.0, 0.0), right_f=(297.0, 456.0))
    return replace(base, true=true)


CONFIGS = [
    dict(law="stacked_mono", interaction="desired"),
    dict(law="real_stereo", interaction="desired"),
    dict(law="stacked_mono", interaction="current"),
    dict(law="real_stereo", interaction="mean", depth="true"),
    dict(law="stacked_mono", interaction="desired", s_star=(300.0, 0.0, 200.0, 0.0)),  # features lost, stops
    dict(law="real_stereo", interaction="current", s_star=(300.0, 0.0, 200.0, 0.0)),
]


@pytest.mark.parametrize("options", CONFIGS, ids=lambda o: "-".join(str(v) for v in o.values()))
def test_each_run_of_a_batch_equals_the_single_run(options):
    cfg = ExperimentConfig(positioning_steps=80, secondary_steps=120, **options)
    worlds = [(load_scenario("rough"), 0.0), (_perturbed(-1.0, 0.01), 0.0), (load_scenario("rough"), 0.7),
              (_perturbed(0.3, -0.004), 3.0)]
    runs = [BatchRun(sc, replace(cfg, seed=11 + i), noise) for i, (sc, noise) in enumerate(worlds)]
    batch = run_batch(runs)
    for b, r in enumerate(runs):
        single = run_experiment(KinematicBackend(r.scenario, feature_noise_px=r.feature_noise_px), r.scenario, r.config)
        expected = steps_to_arrays(single.steps)
        got = batch.run_arrays(b)
        assert sorted(got) == sorted(expected)
        for name, a in expected.items():
            assert _close(got[name], a), f"run {b}: {name} differs"
        assert batch.stopped_reason[b] == single.stopped_reason
        # the report numbers: the same code on both (vslog_analysis.analyze)
        rep_single = flatten(analyze(RunData.from_result(single)).json)
        rep_batch = flatten(analyze(batch_run_data(batch, b)).json)
        assert rep_batch.keys() == rep_single.keys()
        for key, x in rep_single.items():
            y = rep_batch[key]
            if isinstance(x, float) and isinstance(y, float):
                rtol = RTOL_FIT if any(f in key for f in FIT_KEYS) else RTOL
                atol = ATOL_ANGLE_DEG if "angle" in key and key.endswith("]") else ATOL_REPORT
                atol = RTOL_FIT if any(f in key for f in FIT_KEYS) else atol
                assert math.isclose(x, y, rel_tol=rtol, abs_tol=atol), (b, key, x, y)
            else:
                assert x == y, (b, key, x, y)
    if options.get("s_star"):
        assert any(batch.stopped_reason) or any((~batch.arrays["valid"]).ravel()), "the lost-features case lost none"


def test_noise_is_each_runs_own_stream():
    cfg = ExperimentConfig(positioning_steps=30, secondary_steps=0)
    sc = load_scenario("rough")
    alone = run_batch([BatchRun(sc, replace(cfg, seed=5), 1.0)]).run_arrays(0)["s"]
    together = run_batch([BatchRun(sc, replace(cfg, seed=s), 1.0) for s in (3, 5, 7)])
    assert _close(together.run_arrays(1)["s"], alone)
    assert not _close(together.run_arrays(0)["s"], alone)


def test_a_batch_must_share_the_controller():
    sc = load_scenario("rough")
    a, b = ExperimentConfig(law="stacked_mono"), ExperimentConfig(law="real_stereo")
    assert batch_key(sc, a) != batch_key(sc, b)
    assert batch_key(sc, a) == batch_key(_perturbed(-1.0, 0.0), replace(a, seed=9))
    with pytest.raises(ValueError, match="share the controller"):
        run_batch([BatchRun(sc, a), BatchRun(sc, b)])


@given(st.lists(st.floats(-2.0, 2.0), min_size=6, max_size=6), st.floats(1e-9, 1.0),
       st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3))
def test_the_batched_motion_of_the_point_equals_the_se3_exponential(xi, scale, p):
    """p' = R^T (p - t) for (R, t) = se3_exp(xi): what the frame's motion does to a fixed point."""
    from vslog.model import se3_exp
    from vslog_sim.kinematic_batch import move_point_batch

    twists = np.array([xi, np.array(xi) * scale, [*xi[:3], 0.0, 0.0, 0.0], [0.0] * 6])  # incl. the series branch
    T = se3_exp(twists)
    expected = np.einsum("bji,bj->bi", T[:, :3, :3], np.array(p) - T[:, :3, 3])
    got = move_point_batch(np.tile(np.array(p, dtype=float)[:, None], (1, 4)), twists.T.copy())
    np.testing.assert_allclose(got.T, expected, rtol=1e-12, atol=1e-12)


def test_a_task_body_outside_ray_names_the_host_and_starts_no_ray():
    """Called outside a Ray worker (here), a kinematic task body runs and its rows name the host;
    it must not start a local Ray instance to ask for a node id."""
    import socket

    import ray

    from vslog.sweep import parse_sweep
    from vslog_sim.sweep_tasks import run_kinematic_batch

    spec = parse_sweep('[run]\nlaw = "stacked_mono"\npositioning_steps = 5\nsecondary_steps = 5\n')
    rows, logs = run_kinematic_batch(list(spec.runs()))
    assert [r["status"] for r in rows] == ["ok"] and not logs
    assert rows[0]["node"] == socket.gethostname()
    assert not ray.is_initialized()


def test_naming_the_node_never_imports_ray():
    """A local worker process is not a Ray worker: naming its node must not load Ray (seconds of
    imports per worker; and Ray reads its ``uv run`` switch once, when first imported)."""
    import subprocess
    import sys

    code = "import sys; from vslog_sim.sweep_tasks import _node_id; _node_id(); print('ray' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
