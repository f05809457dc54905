"""The kinematic experiment for a whole batch of runs at once: one array operation per step.

The same loop as :func:`vslog_sim.experiment.run_experiment` on a
:class:`vslog_sim.kinematic.KinematicBackend`, vectorised over runs: the rig of each run moves
with the exact SE(3) exponential of its commanded twist, the object is projected through each
run's *true* cameras, with each run's own noise stream (``default_rng(seed)``, 4 normals per
observation, drawn in the single run's order), and the law (eq. 10-11) is evaluated on the
nominal rig. Every run of a batch shares the controller (law, gains, ``s*``, interaction, depth,
steps and the nominal rig: :func:`batch_key`); the world differs (true rig, start point, noise,
seed). Each run's step arrays equal the single run's to rounding (~1e-15).
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from vslog.control.law import RealStereoLaw, ServoLaw
from vslog.model import kernel, numerical_rank, pinv, singular_values, transform_points
from vslog.scenario import Scenario
from vslog.step import Phase

from .experiment import ExperimentConfig, run_metadata
from .kinematic import WORLD_T_E0, KinematicBackend


@dataclass(frozen=True)
class BatchRun:
    """One run of a batch: the world (scenario's true rig and start, noise) and the config."""

    scenario: Scenario
    config: ExperimentConfig
    feature_noise_px: float = 0.0


@dataclass
class BatchResult:
    """What a batch recorded, ``(steps, B, ...)`` (constant arrays as broadcast views), the
    number of steps each run really made and why it stopped early (None: ran to the end).
    Only what the loop computes is stored; :meth:`run_arrays` derives the rest per run."""

    runs: list[BatchRun]
    arrays: dict[str, np.ndarray]
    n_steps: np.ndarray  # (B,)
    stopped_reason: list[str | None]
    law: ServoLaw
    v_sec: np.ndarray  # (steps, 6), the same for every run
    positioning_steps: int
    dt: float

    def run_arrays(self, b: int) -> dict[str, np.ndarray]:
        """Run ``b``'s step arrays, as :func:`vslog.step.steps_to_arrays` gives them for the single run."""
        n = int(self.n_steps[b])
        A = {k: np.ascontiguousarray(v[:n, b]) for k, v in self.arrays.items()}
        zc, blob_ok = A.pop("z_cam"), A.pop("blob_valid")
        s, valid, v = A["s"], A["valid"], A["v_cmd"]
        it = np.arange(n, dtype=np.int64)
        A["iteration"] = it
        A["sim_time"] = it * self.dt
        A["phase"] = np.where(it < self.positioning_steps, int(Phase.POSITIONING),
                              int(Phase.SECONDARY)).astype(np.int32)
        A["s_star"] = np.broadcast_to(self.law.s_star, (n, 4)).copy()
        A["z_true"] = A["p_e_true"][:, 2].copy()
        d = s[:, 0] - s[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            A["z_hat"] = np.where(valid & (d > 0), self.law.rig.baseline * self.law.rig.fu / d, np.nan)
        A["v_meas"] = np.concatenate([np.zeros((1, 6)), v[:-1]])  # the twist applied over the previous step
        A["v_sec"] = self.v_sec[:n].copy()
        A["v_range"] = v - A["v_ker"]
        A["q"], A["qdot"] = np.zeros((n, 0)), np.zeros((n, 0))
        # blob statistics (KinematicBackend._observe): a disc of the blob radius at the camera depth
        r = self.runs[b]
        f = np.array([[c.fu, c.fv] for c in r.scenario.true.cameras])  # (2, 2)
        r_uv = _BLOB_RADIUS_M * f / zc[..., None]  # (n, 2, 2)
        uv = s.reshape(n, 2, 2)
        A["blob_valid"] = blob_ok
        for name, val, lost in (("u", uv[..., 0], np.nan), ("v", uv[..., 1], np.nan),
                                ("area", np.pi * r_uv[..., 0] * r_uv[..., 1], 0.0),
                                ("aspect_ratio", r_uv.min(-1) / r_uv.max(-1), np.nan),
                                ("orientation", np.where(r_uv[..., 0] >= r_uv[..., 1], 0.0, np.pi / 2), np.nan)):
            A[f"blob_{name}"] = np.where(blob_ok, val, lost)  # BlobStats.lost: area 0, the rest NaN
        return A

    def metadata(self, b: int, command_line: list[str] | None = None) -> dict:
        """Run ``b``'s ``vslog.run`` metadata record, as the single run writes it."""
        r = self.runs[b]
        backend = KinematicBackend(r.scenario, feature_noise_px=r.feature_noise_px)
        return run_metadata(r.config, r.scenario, backend, self.law, command_line)


_KW = KinematicBackend.__init__.__kwdefaults__ or {}
_BLOB_RADIUS_M: float = _KW["blob_radius_m"]  # the single backend's defaults
_BORDER_MARGIN_PX: float = _KW["border_margin_px"]


def batch_key(scenario: Scenario, config: ExperimentConfig) -> str:
    """Runs with equal keys share a controller and a step count: they can run in one batch."""
    d = {**config.to_dict(), "seed": None, "nominal": scenario.nominal.to_dict()}
    return json.dumps(d, sort_keys=True, default=list)


def run_batch(runs: list[BatchRun]) -> BatchResult:
    """Run every run of the batch (same :func:`batch_key`) to its end or its early stop."""
    if not runs:
        raise ValueError("a batch needs at least one run")
    cfg0, sc0 = runs[0].config, runs[0].scenario
    key = batch_key(sc0, cfg0)
    if any(batch_key(r.scenario, r.config) != key for r in runs[1:]):
        raise ValueError("the runs of a batch must share the controller (batch_key)")
    if any(r.feature_noise_px < 0 for r in runs):
        raise ValueError("feature_noise_px must be >= 0")
    B, steps = len(runs), cfg0.steps
    law = cfg0.make_law(sc0)
    if law.n_points != 1:
        raise ValueError("the batched engine simulates one point")
    dt = KinematicBackend.dt
    # the law at s* (p* for depth='true'): the desired law's constant, and what a lost step records
    desired = law._linearize(law.s_star.reshape(-1, 4), law.p_star.reshape(-1))
    m = desired.W.shape[0]
    ker_dim = desired.K.shape[1]

    # -- the worlds --------------------------------------------------------------------------
    cams = [r.scenario.true.cameras for r in runs]
    c_R_e = np.array([[c.c_T_e[:3, :3] for c in pair] for pair in cams])  # (B, 2, 3, 3)
    c_t_e = np.array([[c.c_T_e[:3, 3] for c in pair] for pair in cams])  # (B, 2, 3)
    f = np.array([[[c.fu, c.fv] for c in pair] for pair in cams])  # (B, 2, 2)
    half = np.array([[[c.width / 2, c.height / 2] for c in pair] for pair in cams])  # (B, 2, 2)
    f_max_r = _BLOB_RADIUS_M * f.max(-1)  # (B, 2): the larger blob radius times the depth
    world_p_obj = np.array([transform_points(WORLD_T_E0, r.scenario.object_in_e) for r in runs])  # (B, 3)
    sigma = np.array([float(r.feature_noise_px) for r in runs])
    noise = np.zeros((steps + 1, B, 2, 2))
    for b, r in enumerate(runs):  # each run's own stream, in the single backend's order
        if sigma[b]:
            noise[:, b] = np.random.default_rng(r.config.seed).normal(0.0, sigma[b], (steps + 1, 4)).reshape(-1, 2, 2)

    # -- the record (what the loop computes; the rest is derived in run_arrays) ---------------
    A: dict[str, np.ndarray] = {
        "valid": np.empty((steps, B), dtype=bool), "blob_valid": np.empty((steps, B, 2), dtype=bool),
        "s": np.empty((steps, B, 4)), "e1": np.empty((steps, B, m)), "v_cmd": np.empty((steps, B, 6)),
        "v_ker": np.empty((steps, B, 6)), "p_e_true": np.empty((steps, B, 3)), "z_cam": np.empty((steps, B, 2)),
    }
    current = law.interaction.value != "desired"
    if current:
        A.update({"L": np.empty((steps, B, 4, 6)), "W": np.empty((steps, B, m, 6)),
                  "W_singular_values": np.empty((steps, B, min(m, 6))), "W_rank": np.empty((steps, B), dtype=np.int64),
                  "W_kernel": np.empty((steps, B, 6, ker_dim))})
    else:
        A.update({"L": np.broadcast_to(desired.L, (steps, B, 4, 6)), "W": np.broadcast_to(desired.W, (steps, B, m, 6)),
                  "W_singular_values": np.broadcast_to(desired.sv, (steps, B, desired.sv.size)),
                  "W_rank": np.broadcast_to(np.int64(desired.rank), (steps, B)),
                  "W_kernel": np.broadcast_to(desired.K, (steps, B, 6, ker_dim))})
    secondary = cfg0.secondary_task()
    k_all = np.arange(steps)
    v_sec_all = np.array([secondary((k - cfg0.positioning_steps) * dt) if k >= cfg0.positioning_steps else np.zeros(6)
                          for k in k_all]).reshape(steps, 6)
    gPv_sec = np.einsum("ij,kj->ki", desired.P, v_sec_all) * law.gamma  # the desired law's secondary term

    # -- the loop ------------------------------------------------------------------------------
    world_T_e = np.broadcast_to(WORLD_T_E0, (B, 4, 4)).copy()
    active = np.ones(B, dtype=bool)
    n_steps = np.full(B, steps, dtype=np.int64)
    lost_run = np.zeros(B, dtype=np.int64)
    n_lost_max = int(round(cfg0.lost_timeout_s / dt))
    stopped: list[str | None] = [None] * B
    s_star = law.s_star
    neg_lam_Wp = -law.lam * desired.W_pinv
    with np.errstate(divide="ignore", invalid="ignore"):
        for k in range(steps):
            # observe (KinematicBackend._observe): the point in both true cameras
            R, t = world_T_e[:, :3, :3], world_T_e[:, :3, 3]
            p_e = np.einsum("bji,bj->bi", R, world_p_obj - t)
            P_c = np.einsum("bcij,bj->bci", c_R_e, p_e) + c_t_e  # (B, 2, 3)
            z = P_c[..., 2]
            uv = f * P_c[..., :2] / z[..., None] + noise[k]
            margin = _BORDER_MARGIN_PX + f_max_r / z
            blob_ok = (z > 0) & (np.abs(uv) <= half - margin[..., None]).all(-1)
            s = np.where(blob_ok[..., None], uv, np.nan).reshape(B, 4)
            valid = blob_ok.all(-1)  # the features are finite where the blobs are valid
            # the law (ServoLaw.command), on the nominal rig
            ds = np.where(valid[:, None], s - s_star, 0.0)
            if current:
                lin = _linearize_batch(law, np.where(valid[:, None], s, s_star), p_e, valid, desired)
                for name in ("L", "W", "W_singular_values", "W_rank", "W_kernel"):
                    A[name][k] = lin[name]
                e1 = np.einsum("...ij,...j->...i", lin["E"], ds)
                v = (-law.lam * np.einsum("...ij,...j->...i", lin["W_pinv"], e1)
                     + law.gamma * np.einsum("...ij,j->...i", lin["P"], v_sec_all[k]))
                P = lin["P"]
            else:
                e1 = ds @ desired.E.T
                v = e1 @ neg_lam_Wp.T + gPv_sec[k]
                P = desired.P
            v = np.where(valid[:, None], v, 0.0)
            v_ker = np.einsum("...ij,...j->...i", P, v) if current else v @ P.T
            A["valid"][k] = valid
            A["blob_valid"][k] = blob_ok
            A["s"][k] = s
            A["e1"][k] = np.where(valid[:, None], e1, np.nan)
            A["v_cmd"][k] = v
            A["v_ker"][k] = v_ker
            A["p_e_true"][k] = p_e
            A["z_cam"][k] = z
            # lost features: held still; lost too long, the run stops after this step
            lost_run = np.where(valid, 0, lost_run + 1)
            if (lost_run > n_lost_max).any():
                stop = active & (lost_run > n_lost_max)
                for i in np.flatnonzero(stop).tolist():
                    n_steps[i] = k + 1
                    stopped[i] = f"features lost for more than {cfg0.lost_timeout_s:g} s"
                active &= ~stop
                v = np.where(active[:, None], v, 0.0)
            # apply (KinematicBackend.step): exact motion under the constant twist
            world_T_e = world_T_e @ se3_exp_batch(v * dt)
    return BatchResult(runs=list(runs), arrays=A, n_steps=n_steps, stopped_reason=stopped, law=law,
                       v_sec=v_sec_all, positioning_steps=cfg0.positioning_steps, dt=dt)


def se3_exp_batch(xi: np.ndarray) -> np.ndarray:
    """:func:`vslog.model.se3_exp` of a batch of twists (B, 6), entry by entry on (B,) arrays (the
    batch's hot path, as ``kinematic._se3_exp_one`` is the single run's): ``R = I + a K + b K^2``,
    ``t = (I + b K + c K^2) rho`` with ``K = [w]x`` and ``K^2 = w w^T - |w|^2 I``."""
    rx, ry, rz, wx, wy, wz = xi.T
    th2 = wx * wx + wy * wy + wz * wz
    small = th2 < 1e-16
    th2s = np.where(small, 1.0, th2)
    th = np.sqrt(th2s)
    sin, cos = np.sin(th), np.cos(th)
    a = np.where(small, 1.0 - th2 / 6.0, sin / th)
    b = np.where(small, 0.5 - th2 / 24.0, (1.0 - cos) / th2s)
    c = np.where(small, 1.0 / 6.0 - th2 / 120.0, (th - sin) / (th2s * th))
    xx, yy, zz, xy, xz, yz = wx * wx - th2, wy * wy - th2, wz * wz - th2, wx * wy, wx * wz, wy * wz
    T = np.zeros((xi.shape[0], 4, 4))
    T[:, 0, 0], T[:, 0, 1], T[:, 0, 2] = 1.0 + b * xx, -a * wz + b * xy, a * wy + b * xz
    T[:, 1, 0], T[:, 1, 1], T[:, 1, 2] = a * wz + b * xy, 1.0 + b * yy, -a * wx + b * yz
    T[:, 2, 0], T[:, 2, 1], T[:, 2, 2] = -a * wy + b * xz, a * wx + b * yz, 1.0 + b * zz
    T[:, 0, 3] = (1.0 + c * xx) * rx + (-b * wz + c * xy) * ry + (b * wy + c * xz) * rz
    T[:, 1, 3] = (b * wz + c * xy) * rx + (1.0 + c * yy) * ry + (-b * wx + c * yz) * rz
    T[:, 2, 3] = (-b * wy + c * xz) * rx + (b * wx + c * yz) * ry + (1.0 + c * zz) * rz
    T[:, 3, 3] = 1.0
    return T


def _linearize_batch(law: ServoLaw, s: np.ndarray, p_e_true: np.ndarray, valid: np.ndarray, desired) -> dict:
    """``ServoLaw._linearize`` for a batch of features (B, 4): current or mean interaction.
    Lost runs get the law at s* (what the loop records for them)."""
    B = s.shape[0]
    s4 = s.reshape(B, 1, 4)
    p_true = np.where(valid[:, None], p_e_true, law.p_star.reshape(3)) if law.depth.value == "true" else None
    p = law._current_points(s4, p_true).reshape(B, 1, 3)
    L, W, S = law._at(s4, p)
    L, W, S = L.reshape(B, 4, 6), W.reshape(B, -1, 6), S.reshape(B, 4, 3)
    if law.interaction.value == "mean":
        Ld, Wd, Sd = law._at(law.s_star.reshape(-1, 4), law.p_star)
        L, W, S = 0.5 * (L + Ld), 0.5 * (W + Wd.reshape(-1, 6)), 0.5 * (S + Sd.reshape(4, 3))
    W_pinv = pinv(W, law.rtol)
    E = np.linalg.pinv(S) if isinstance(law, RealStereoLaw) else np.broadcast_to(np.eye(4), (B, 4, 4))
    out = {"L": L, "W": W, "E": E, "W_pinv": W_pinv, "P": np.eye(6) - W_pinv @ W,
           "W_singular_values": singular_values(W), "W_rank": numerical_rank(W, law.rtol),
           "W_kernel": kernel(W, dim=desired.K.shape[1])}
    for name, const in (("L", desired.L), ("W", desired.W), ("E", desired.E), ("W_pinv", desired.W_pinv),
                        ("P", desired.P), ("W_singular_values", desired.sv), ("W_rank", desired.rank),
                        ("W_kernel", desired.K)):
        a = np.asarray(out[name])
        out[name] = np.where(valid.reshape(B, *([1] * (a.ndim - 1))), a, const)
    return out

