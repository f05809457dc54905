"""The batched recomputation equals the per-step vslog.model functions and the controller's laws,
over random rigs, points, laws and evaluation options (hypothesis)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vslog.control import make_law
from vslog.model import (
    StereoRig,
    interaction_3d,
    kernel,
    kernel_basis_eq6,
    numerical_rank,
    principal_angles,
    singular_values,
    stacked_mono_interaction,
    stereo_interaction,
    triangulate,
)
from vslog_analysis import RunData, recompute

from .strategies import finite, points_in_front, rigs_with_goal, twists

S_STAR = np.array([40.0, 0.0, -40.0, 0.0])


def synthetic_run(rig: StereoRig, s: np.ndarray, *, p_true: np.ndarray | None = None, law: str = "real_stereo",
                  interaction: str = "desired", depth: str = "estimated", s_star=S_STAR, lam: float = 1.0,
                  gamma: float = 0.2, positioning_steps: int | None = None) -> RunData:
    """A RunData over features ``s`` (n, 4) with the metadata the analysis reads; no logged L/W."""
    n = len(s)
    k = n // 2 if positioning_steps is None else positioning_steps
    arrays = {"iteration": np.arange(n), "sim_time": np.arange(n) / 30.0,
              "phase": np.where(np.arange(n) < k, 1, 2).astype(np.int32), "valid": np.ones(n, bool),
              "s": np.asarray(s, dtype=float),
              "p_e_true": np.asarray(p_true if p_true is not None else np.zeros((n, 3)), dtype=float)}
    meta = {"law": law, "nominal_rig": rig.to_dict(), "scenario": {"name": "synthetic"},
            "config": {"lambda": lam, "gamma": gamma, "dt": 1 / 30, "s_star": list(s_star), "interaction": interaction,
                       "depth": depth, "positioning_steps": k, "secondary_steps": n - k,
                       "secondary": {"amplitude_m": [0.6, 0.6], "omega_rad_s": [0.2 * np.pi, 0.2 * np.pi]}}}
    return RunData(arrays=arrays, metadata=meta, law=law).validated()


@st.composite
def rig_and_points(draw, n_max: int = 6):
    """A rig, a goal s* it sees, and 1..n_max points in front of both cameras."""
    rig, s_star = draw(rigs_with_goal())
    n = draw(st.integers(1, n_max))
    p = np.stack([draw(points_in_front()) for _ in range(n)])
    return rig, s_star, p


@settings(max_examples=40, deadline=None)
@given(rig_and_points())
def test_matrices_ranks_kernels_equal_the_model_functions(case) -> None:
    rig, s_star, p = case
    s = rig.project(p)
    rec = recompute(synthetic_run(rig, s, p_true=p, s_star=s_star), threads=1)
    assert rec.analysable.all()
    for i in range(len(p)):
        p_hat = triangulate(rig, s[i])
        np.testing.assert_allclose(rec.p_e_hat[i], p_hat, rtol=1e-9, atol=1e-12)
        z_l, z_r = rig.depths(p_hat)
        s_hat = rig.project(p_hat)
        L_st = stereo_interaction(rig, s_hat, z_l, z_r)
        L_sm = stacked_mono_interaction(rig, s_hat, z_l, z_r)
        scale = np.abs(L_st).max()
        np.testing.assert_allclose(rec.L_st[i], L_st, atol=1e-9 * scale)
        np.testing.assert_allclose(rec.L_sm[i], L_sm, atol=1e-9 * np.abs(L_sm).max())
        np.testing.assert_allclose(rec.L_3D[i], interaction_3d(p_hat), atol=1e-12)
        np.testing.assert_allclose(rec.sv_L_st[i], singular_values(L_st), atol=1e-9 * scale)
        assert rec.rank_L_st[i] == numerical_rank(L_st)
        assert rec.rank_L_sm[i] == numerical_rank(L_sm)
        ref = principal_angles(kernel(L_st, dim=3), kernel_basis_eq6(p_hat))
        np.testing.assert_allclose(rec.angles_st_eq6_rad[i], ref, atol=1e-7)
        ref = principal_angles(kernel(L_st, dim=3), kernel(L_sm, dim=2))
        np.testing.assert_allclose(rec.angles_sm_st_rad[i], np.sort(ref), atol=1e-7)
        # the recomputed kernels are orthonormal bases of the kernels
        K = rec.ker_L_st[i]
        np.testing.assert_allclose(K.T @ K, np.eye(3), atol=1e-10)
        assert np.abs(L_st @ K).max() <= 1e-9 * scale


@settings(max_examples=40, deadline=None)
@given(rig_and_points(n_max=4), st.sampled_from(["real_stereo", "stacked_mono"]),
       st.sampled_from(["desired", "current", "mean"]), st.sampled_from(["estimated", "true"]),
       st.floats(0.1, 3.0, **finite), st.floats(0.0, 1.0, **finite), twists)
def test_law_and_command_equal_the_controller(case, law, interaction, depth, lam, gamma, noise) -> None:
    """W, L, e1 and v = -lambda W+ e1 + gamma P v_sec as vslog.control computes them (the analysis
    re-implements them from the equations; this is the property that makes the agreement check mean
    something)."""
    rig, s_star, p = case
    s = rig.project(p) + 3.0 * noise[:4]  # measured features need not be consistent with the model
    ctl = make_law(law, rig, s_star, lam=lam, gamma=gamma, interaction=interaction, depth=depth)
    run = synthetic_run(rig, s, p_true=p, law=law, interaction=interaction, depth=depth, lam=lam, gamma=gamma,
                        s_star=s_star, positioning_steps=0)
    rec = recompute(run, threads=1)
    for i in np.flatnonzero(rec.analysable):
        cmd = ctl.command(s[i], rec.v_sec[i], p[i])  # the rows the analysis can use, the controller can too
        tol = lambda x: 1e-7 * max(1.0, np.abs(x).max())  # noqa: E731
        np.testing.assert_allclose(rec.W[i], cmd.W, atol=tol(cmd.W))
        np.testing.assert_allclose(rec.L_law[i], cmd.L, atol=tol(cmd.L))
        np.testing.assert_allclose(rec.e1[i], cmd.e1, atol=tol(cmd.e1))
        np.testing.assert_allclose(rec.v[i], cmd.v, atol=tol(cmd.v))
        np.testing.assert_allclose(rec.v_ker_W[i], cmd.v_ker, atol=tol(cmd.v))
        assert rec.W_rank[i] == cmd.W_rank


def test_twist_split_is_orthogonal_and_complete() -> None:
    rig = StereoRig()
    rng = np.random.default_rng(1)
    p = np.column_stack([rng.uniform(-0.1, 0.1, 50), rng.uniform(-0.1, 0.1, 50), rng.uniform(0.3, 1.0, 50)])
    rec = recompute(synthetic_run(rig, rig.project(p), p_true=p), threads=1)
    for ker, rng_ in ((rec.v_ker_L_st, rec.v_range_L_st), (rec.v_ker_L_sm, rec.v_range_L_sm),
                      (rec.v_ker_W, rec.v_range_W)):
        np.testing.assert_allclose(ker + rng_, rec.v, atol=1e-15)
        np.testing.assert_allclose(np.einsum("ni,ni->n", ker, rng_), 0.0, atol=1e-12)
    # ker L_st is the eq. 6 span: the eq. 6 coordinates rebuild the kernel part exactly
    K6 = kernel_basis_eq6(rec.p_e)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", K6, rec.v_eq6), rec.v_ker_L_st, atol=1e-12)


def test_threads_and_chunks_do_not_change_the_result(monkeypatch) -> None:
    import vslog_analysis.batched as R

    rig = StereoRig()
    rng = np.random.default_rng(2)
    p = np.column_stack([rng.uniform(-0.1, 0.1, 300), rng.uniform(-0.1, 0.1, 300), rng.uniform(0.3, 1.0, 300)])
    s = rig.project(p)
    s[[5, 6, 200]] = np.nan  # lost features split the rows into non-contiguous chunks
    run = synthetic_run(rig, s, p_true=p, interaction="current")
    run.arrays["valid"] = np.isfinite(s).all(1)
    one = recompute(run, threads=1)
    monkeypatch.setattr(R, "CHUNK", 64)
    many = recompute(run, threads=2)
    for name in one.field_names():
        a, b = getattr(one, name), getattr(many, name)
        if isinstance(a, np.ndarray):
            np.testing.assert_array_equal(a, b, err_msg=name)
    assert not one.analysable[[5, 6, 200]].any() and np.isnan(one.L_st[5]).all() and (one.v[5] == 0).all()


def test_recompute_refuses_true_depth_without_ground_truth() -> None:
    from vslog.errors import BadInput

    rig = StereoRig()
    run = synthetic_run(rig, np.tile(S_STAR, (3, 1)), depth="true")
    del run.arrays["p_e_true"]
    with pytest.raises(BadInput, match="p_e_true"):
        recompute(run)
