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
from dataclasses import dataclass, fields

import numpy as np

from vslog.control import AdaptiveGain
from vslog.control.law import RealStereoLaw, ServoLaw
from vslog.model import StereoRig, kernel, numerical_rank, pinv, singular_values, transform_points
from vslog.run_metadata import RunMetadata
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


@dataclass(frozen=True)
class _Worlds:
    """The batch's true rigs and noise, runs last: what the loop observes with and
    :meth:`BatchResult.run_arrays` re-observes one run with (the same arithmetic, entry by entry)."""

    c_R_e: np.ndarray  # (2, 3, 3, B) the true cameras' rotations from F_e
    c_t_e: np.ndarray  # (2, 3, B)
    f: np.ndarray  # (2, 2, B) the true focal lengths (Fu, Fv) per camera
    lim: np.ndarray  # (2, 2, B) half the image size less the border margin
    noise: np.ndarray | None  # (steps + 1, 2, 2, B) each run's pixel noise; None: no noise anywhere

    @classmethod
    def of(cls, runs: list[BatchRun], steps: int) -> _Worlds:
        """The runs' true cameras, runs last, and each run's pixel noise over ``steps``."""
        cams = [r.scenario.true.cameras for r in runs]
        return cls(c_R_e=_runs_last([[c.c_T_e[:3, :3] for c in pair] for pair in cams]),
                   c_t_e=_runs_last([[c.c_T_e[:3, 3] for c in pair] for pair in cams]),
                   f=_runs_last([[[c.fu, c.fv] for c in pair] for pair in cams]),
                   lim=_runs_last([[[c.width / 2 - _BORDER_MARGIN_PX, c.height / 2 - _BORDER_MARGIN_PX]
                                    for c in pair] for pair in cams]), noise=_noise(runs, steps))

    def run(self, b: int) -> _Worlds:
        """Run ``b``'s world with a trailing axis of one (it then broadcasts over steps)."""
        cut = slice(b, b + 1)
        return _Worlds(self.c_R_e[..., cut], self.c_t_e[..., cut], self.f[..., cut], self.lim[..., cut], None)

    def observe(self, p: np.ndarray, noise: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """KinematicBackend._observe of the point ``p`` (3, N) in ``F_e``: its depths ``z`` (2, N)
        in both true cameras, its noisy pixels ``uv`` (2, 2, N) and whether each blob is seen (2, N):
        in front of the camera and the blob's disc (radius at depth ``z``) inside the image border."""
        R = self.c_R_e
        P_c = (R[:, :, 0] * p[0] + R[:, :, 1] * p[1]) + R[:, :, 2] * p[2] + self.c_t_e  # (2, 3, N)
        z = P_c[:, 2]
        uv = self.f * P_c[:, :2] / z[:, None] + noise
        r_uv = (_BLOB_RADIUS_M * self.f) / z[:, None]
        inside = np.abs(uv) <= self.lim - np.maximum(r_uv[:, 0], r_uv[:, 1])[:, None]
        return z, uv, inside[:, 0] & inside[:, 1] & (z > 0)

    def features(self, p: np.ndarray, k: int, valid: np.ndarray) -> np.ndarray:
        """The features ``s`` (4, B) of step ``k`` at the object points ``p`` (3, B), NaN where a
        blob is lost; which runs see both blobs goes to ``valid`` (B,)."""
        _, uv, blob_ok = self.observe(p, 0.0 if self.noise is None else self.noise[k])
        np.logical_and(blob_ok[0], blob_ok[1], out=valid)  # the features are finite where the blobs are
        if valid.all():
            return uv.reshape(4, -1)
        return np.where(blob_ok[:, None], uv, np.nan).reshape(4, -1)


@dataclass(frozen=True)
class _DesiredLaw:
    """The law with its matrices at ``s*`` (interaction='desired'): constant over the run."""

    s_star: np.ndarray  # (4, 1)
    E: np.ndarray  # (m, 4): e1 = E (s - s*)
    neg_lam_W_pinv: np.ndarray  # (6, m)
    P: np.ndarray  # (6, 6) I - W+ W
    gamma_P_v_sec: np.ndarray  # (steps, 6, 1) gamma (I - W+ W) v_sec(t_k)

    @classmethod
    def of(cls, law: ServoLaw, desired, v_sec: np.ndarray) -> _DesiredLaw:
        """The law's constants from its linearisation ``desired`` at ``s*`` and the secondary
        task's twists ``v_sec`` (steps, 6)."""
        return cls(s_star=law.s_star[:, None], E=desired.E, neg_lam_W_pinv=-law.lam * desired.W_pinv,
                   P=desired.P, gamma_P_v_sec=(v_sec @ desired.P.T * law.gamma)[:, :, None])

    def command(self, s: np.ndarray, valid: np.ndarray, k) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(e1, v, v_ker)`` of eq. 10-11 at features ``s`` (4, N) of steps ``k`` (an index or a
        slice of N steps): zero twist and NaN error where the features are not ``valid``."""
        ds = np.where(valid, s - self.s_star, 0.0)
        e1 = self.E @ ds
        v = self.neg_lam_W_pinv @ e1
        g = self.gamma_P_v_sec[k]
        v += g if g.ndim == 2 else g[:, :, 0].T
        v *= valid
        return np.where(valid, e1, np.nan), v, self.P @ v


@dataclass
class BatchResult:
    """What a batch recorded, ``(steps, ..., B)`` (constant arrays as broadcast views), the
    number of steps each run really made and why it stopped early (None: ran to the end).
    Only the state is stored (the object point in ``F_e`` and which features were seen; the law's
    outputs too when they vary per step): the first touch of fresh memory costs more than
    recomputing, so :meth:`run_arrays` re-observes and re-evaluates one run at a time."""

    runs: list[BatchRun]
    arrays: dict[str, np.ndarray]
    n_steps: np.ndarray  # (B,)
    stopped_reason: list[str | None]
    law: ServoLaw
    v_sec: np.ndarray  # (steps, 6), the same for every run
    positioning_steps: int
    dt: float
    worlds: _Worlds
    desired: _DesiredLaw | None  # None: the law's matrices vary per step (recorded in ``arrays``)

    def run_arrays(self, b: int) -> dict[str, np.ndarray]:
        """Run ``b``'s step arrays, as :func:`vslog.step.steps_to_arrays` gives them for the single run."""
        n = int(self.n_steps[b])
        rec = {k: v[:n, ..., b] for k, v in self.arrays.items()}  # runs last
        p_t, valid = rec.pop("p_e_true").T, rec.pop("valid")  # (3, n)
        noise = 0.0 if self.worlds.noise is None else self.worlds.noise[:n, ..., b].transpose(1, 2, 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            zc, uv, blob_ok = self.worlds.run(b).observe(p_t, noise)
        s_t = np.where(blob_ok[:, None], uv, np.nan).reshape(4, n)
        # the law's outputs as views of the batch's record (strided; broadcast, read-only, where
        # constant): only compared with the recomputation, entry by entry, never reduced in an order
        A = dict(rec)
        if self.desired is not None:
            e1, v_t, v_ker = self.desired.command(s_t, valid, slice(0, n))
            A.update(e1=e1.T, v_cmd=v_t.T, v_ker=v_ker.T)
        A.update(s=np.ascontiguousarray(s_t.T), valid=np.ascontiguousarray(valid),
                 p_e_true=np.ascontiguousarray(p_t.T))
        s, v = A["s"], A["v_cmd"]
        it = np.arange(n, dtype=np.int64)
        A["iteration"] = it
        A["sim_time"] = it * self.dt
        A["phase"] = np.where(it < self.positioning_steps, int(Phase.POSITIONING),
                              int(Phase.SECONDARY)).astype(np.int32)
        A["s_star"] = np.broadcast_to(self.law.s_star, (n, 4))  # constant: a read-only view
        A["z_true"] = A["p_e_true"][:, 2].copy()
        d = s[:, 0] - s[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            rig = self.law.rig
            assert isinstance(rig, StereoRig)  # run_batch refuses other rigs
            A["z_hat"] = np.where(valid & (d > 0), rig.baseline * rig.fu / d, np.nan)
        A["v_meas"] = np.concatenate([np.zeros((1, 6)), v[:-1]])  # the twist applied over the previous step
        A["v_sec"] = self.v_sec[:n].copy()
        A["v_range"] = v - A["v_ker"]
        A["q"], A["qdot"] = np.zeros((n, 0)), np.zeros((n, 0))
        # blob statistics (KinematicBackend._observe): a disc of the blob radius at the camera depth
        r = self.runs[b]
        f = np.array([[c.fu, c.fv] for c in r.scenario.true.cameras])  # (2, 2)
        r_uv = _BLOB_RADIUS_M * f / zc.T[..., None]  # (n, 2, 2)
        uv_n = s.reshape(n, 2, 2)
        blob_n = np.ascontiguousarray(blob_ok.T)
        A["blob_valid"] = blob_n
        ru, rv = r_uv[..., 0], r_uv[..., 1]  # (min, max of a 2-axis: elementwise, a reduction over 2 is slow)
        for name, val, lost in (("u", uv_n[..., 0], np.nan), ("v", uv_n[..., 1], np.nan),
                                ("area", np.pi * ru * rv, 0.0),
                                ("aspect_ratio", np.minimum(ru, rv) / np.maximum(ru, rv), np.nan),
                                ("orientation", np.where(ru >= rv, 0.0, np.pi / 2), np.nan)):
            A[f"blob_{name}"] = np.where(blob_n, val, lost)  # BlobStats.lost: area 0, the rest NaN
        return A

    def metadata(self, b: int, command_line: list[str] | None = None) -> RunMetadata:
        """Run ``b``'s ``vslog.run`` metadata record, as the single run writes it."""
        r = self.runs[b]
        backend = KinematicBackend(r.scenario, feature_noise_px=r.feature_noise_px)
        return run_metadata(r.config, r.scenario, backend, self.law, command_line)


_KW = KinematicBackend.__init__.__kwdefaults__ or {}
_BLOB_RADIUS_M: float = _KW["blob_radius_m"]  # the single backend's defaults
_BORDER_MARGIN_PX: float = _KW["border_margin_px"]


def _check_shared_controller(runs: list[BatchRun]) -> None:
    """Every run's :func:`batch_key` must equal the first's (cheap for the common case: the same
    nominal rig object and configs equal but for the seed)."""
    cfg0, sc0 = runs[0].config, runs[0].scenario
    names = [f.name for f in fields(cfg0) if f.name != "seed"]
    same = [getattr(cfg0, k) for k in names]
    key = None
    for r in runs[1:]:
        if r.scenario.nominal is sc0.nominal and [getattr(r.config, k) for k in names] == same:
            continue
        key = key or batch_key(sc0, cfg0)
        if batch_key(r.scenario, r.config) != key:
            raise ValueError("the runs of a batch must share the controller (batch_key)")


def batchable(scenario: Scenario, config: ExperimentConfig) -> bool:
    """Whether the batched engine can run this: the paper's two laws on a stereo rig, a constant
    gain, estimated or true depth, no stop rule, the classic projector of the secondary task, no
    joint-limit avoidance (other runs, plug-in laws among them, go through the ordinary loop)."""
    return (isinstance(scenario.nominal, StereoRig) and config.law in ("real_stereo", "stacked_mono")
            and not isinstance(config.lam, AdaptiveGain) and config.depth in ("estimated", "true")
            and config.stop_rule is None and config.p_star is None and config.projector == "classic"
            and config.joint_limit_avoidance is None)


def batch_key(scenario: Scenario, config: ExperimentConfig) -> str:
    """Runs with equal keys share a controller and a step count: they can run in one batch."""
    d = {**config.to_dict(), "seed": None, "nominal": scenario.nominal.to_dict()}
    return json.dumps(d, sort_keys=True, default=list)


def run_batch(runs: list[BatchRun]) -> BatchResult:
    """Run every run of the batch (same :func:`batch_key`) to its end or its early stop.

    The loop works on ``(component, B)`` arrays, runs last: every operation is one contiguous
    elementwise pass over the batch (numpy's cost per call, not per run), and the rig's state is
    the object point in ``F_e`` alone (``p' = R^T (p - t)`` for the step's exact motion ``(R, t)``)."""
    law = _batch_law(runs)
    cfg0, steps, dt = runs[0].config, runs[0].config.steps, KinematicBackend.dt
    # the law at s* (p* for depth='true'): the desired law's constant, and what a lost step records
    desired = law._linearize(law.s_star.reshape(-1, 4), law.p_star.reshape(-1))
    current = law.interaction.value != "desired"
    worlds = _Worlds.of(runs, steps)
    p = _start_points(runs)
    A = _record(steps, len(runs), desired, current)
    v_sec_all = _secondary_twists(cfg0, steps, dt)
    fixed = _DesiredLaw.of(law, desired, v_sec_all)
    stops = _Stops.of(len(runs), steps, int(round(cfg0.lost_timeout_s / dt)),
                      f"features lost for more than {cfg0.lost_timeout_s:g} s")
    with np.errstate(divide="ignore", invalid="ignore"):
        for k in range(steps):
            A["p_e_true"][k] = p
            valid = A["valid"][k]
            s = worlds.features(p, k, valid)  # KinematicBackend._observe: the point in both true cameras
            # the law (ServoLaw.command), on the nominal rig
            v = (_current_command(law, desired, s, valid, p, v_sec_all[k], A, k) if current
                 else fixed.command(s, valid, k)[1])
            if stops.count_lost(valid, k):  # lost too long: those runs stop after this step
                v = v * stops.active
            # apply (KinematicBackend.step): exact motion under the constant twist
            p = move_point_batch(p, v * dt)
    return BatchResult(runs=list(runs), arrays=A, n_steps=stops.n_steps, stopped_reason=stops.reason, law=law,
                       v_sec=v_sec_all, positioning_steps=cfg0.positioning_steps, dt=dt, worlds=worlds,
                       desired=None if current else fixed)


def _batch_law(runs: list[BatchRun]) -> ServoLaw:
    """The law the runs share, once they are checked to be one batch the engine runs
    (ValueError otherwise: :func:`batchable`, one point, no negative noise)."""
    if not runs:
        raise ValueError("a batch needs at least one run")
    cfg0, sc0 = runs[0].config, runs[0].scenario
    _check_shared_controller(runs)
    if any(r.feature_noise_px < 0 for r in runs):
        raise ValueError("feature_noise_px must be >= 0")
    if not batchable(sc0, cfg0):
        raise ValueError("the batched engine simulates the paper's stereo laws on one point of a stereo rig "
                         "(constant gain, no stop rule)")
    law = cfg0.make_law(sc0)
    if law.n_points != 1:
        raise ValueError("the batched engine simulates one point")
    return law


def _runs_last(x) -> np.ndarray:
    """``x`` (one entry per run) as a float array with the runs on its last axis."""
    return np.ascontiguousarray(np.moveaxis(np.array(x, dtype=float), 0, -1))


def _noise(runs: list[BatchRun], steps: int) -> np.ndarray | None:
    """Each run's pixel noise over ``steps + 1`` observations, ``(steps + 1, 2, 2, B)``: its own
    stream, drawn in the single backend's order; None when no run has noise."""
    sigma = [float(r.feature_noise_px) for r in runs]
    if not any(sigma):
        return None
    noise = np.zeros((steps + 1, 2, 2, len(runs)))
    for b, r in enumerate(runs):
        if sigma[b]:
            noise[..., b] = np.random.default_rng(r.config.seed).normal(0.0, sigma[b], (steps + 1, 2, 2))
    return noise


def _start_points(runs: list[BatchRun]) -> np.ndarray:
    """The object point in ``F_e`` at the start, (3, B), as the single backend's reset computes
    it: ``R^T (p_w - t)``."""
    world_p = np.array([transform_points(WORLD_T_E0, r.scenario.object_in_e) for r in runs])  # (B, 3)
    return np.ascontiguousarray(((world_p - WORLD_T_E0[:3, 3]) @ WORLD_T_E0[:3, :3]).T)


def _record(steps: int, B: int, desired, current: bool) -> dict[str, np.ndarray]:
    """The batch's record, ``(steps, ..., B)``: the state (the object point, which runs see the
    features); the law's outputs too with ``current`` (they vary per step), else its constant
    matrices as broadcast views."""
    m, ker_dim = desired.W.shape[0], desired.K.shape[1]
    A: dict[str, np.ndarray] = {"valid": np.empty((steps, B), dtype=bool), "p_e_true": np.empty((steps, 3, B))}
    if current:
        A.update({"e1": np.empty((steps, m, B)), "v_cmd": np.empty((steps, 6, B)), "v_ker": np.empty((steps, 6, B)),
                  "L": np.empty((steps, 4, 6, B)), "W": np.empty((steps, m, 6, B)),
                  "W_singular_values": np.empty((steps, min(m, 6), B)), "W_rank": np.empty((steps, B), dtype=np.int64),
                  "W_kernel": np.empty((steps, 6, ker_dim, B))})
    else:
        A.update({"L": np.broadcast_to(desired.L[..., None], (steps, 4, 6, B)),
                  "W": np.broadcast_to(desired.W[..., None], (steps, m, 6, B)),
                  "W_singular_values": np.broadcast_to(desired.sv[:, None], (steps, desired.sv.size, B)),
                  "W_rank": np.broadcast_to(np.int64(desired.rank), (steps, B)),
                  "W_kernel": np.broadcast_to(desired.K[..., None], (steps, 6, ker_dim, B))})
    return A


def _secondary_twists(config: ExperimentConfig, steps: int, dt: float) -> np.ndarray:
    """``v_sec`` of every step, (steps, 6): the orbit from the first secondary step, zero before."""
    secondary = config.secondary_task()
    return np.array([secondary((k - config.positioning_steps) * dt) if k >= config.positioning_steps
                     else np.zeros(6) for k in range(steps)]).reshape(steps, 6)


def _current_command(law: ServoLaw, desired, s: np.ndarray, valid: np.ndarray, p: np.ndarray,
                     v_sec: np.ndarray, A: dict[str, np.ndarray], k: int) -> np.ndarray:
    """The twists (6, B) of eq. 10-11 with the law's matrices at each run's current (or mean)
    features ``s`` (4, B), zero where the features are not ``valid``; the law's outputs of step
    ``k`` go to the record ``A``."""
    s_star = law.s_star[:, None]
    ds = np.where(valid, s - s_star, 0.0)
    lin = _linearize_batch(law, np.where(valid, s, s_star).T, p.T, valid, desired)
    for name in ("L", "W", "W_singular_values", "W_rank", "W_kernel"):
        A[name][k] = np.moveaxis(lin[name], 0, -1)
    e1 = np.einsum("bij,jb->ib", lin["E"], ds)
    v = (-law.lam * np.einsum("bij,jb->ib", lin["W_pinv"], e1)
         + law.gamma * np.einsum("bij,j->ib", lin["P"], v_sec))
    v = np.where(valid, v, 0.0)
    A["e1"][k] = np.where(valid, e1, np.nan)
    A["v_cmd"][k] = v
    A["v_ker"][k] = np.einsum("bij,jb->ib", lin["P"], v)
    return v


@dataclass
class _Stops:
    """Which runs of the batch still move, the steps each made, and why it stopped early."""

    active: np.ndarray  # (B,) bool
    n_steps: np.ndarray  # (B,) int64: steps made (all of them unless stopped)
    lost_run: np.ndarray  # (B,) int64: steps the features have been lost, up to now
    n_lost_max: int  # lost longer than this, a run stops
    why_lost: str
    reason: list[str | None]  # None: ran to the end

    @classmethod
    def of(cls, B: int, steps: int, n_lost_max: int, why_lost: str) -> _Stops:
        return cls(active=np.ones(B, dtype=bool), n_steps=np.full(B, steps, dtype=np.int64),
                   lost_run=np.zeros(B, dtype=np.int64), n_lost_max=n_lost_max, why_lost=why_lost,
                   reason=[None] * B)

    def count_lost(self, valid: np.ndarray, k: int) -> bool:
        """Count step ``k``'s lost features; the runs lost too long stop after it. True when some
        run has stopped (by now): the step's twist is then masked with :attr:`active`."""
        lost_run = self.lost_run
        lost_run += 1
        lost_run *= ~valid
        if lost_run.max() <= self.n_lost_max:
            return False
        stop = self.active & (lost_run > self.n_lost_max)
        for i in np.flatnonzero(stop).tolist():
            self.n_steps[i] = k + 1
            self.reason[i] = self.why_lost
        self.active &= ~stop
        return True


def move_point_batch(p: np.ndarray, xi: np.ndarray) -> np.ndarray:
    """A fixed point's coordinates after the frame moves by :func:`vslog.model.se3_exp` of the
    twists ``xi`` (6, B): ``p' = R^T (p - t)`` for ``(R, t) = exp(xi)``, ``p`` (3, B), entry by
    entry on (B,) arrays (the batch's hot path, as ``kinematic._se3_exp_one`` is the single
    run's). With ``K = [w]x``, ``K^2 = w w^T - |w|^2 I``: ``t = (I + b K + c K^2) rho`` and
    ``R^T = I - a K + b K^2``, ``a = sin th / th``, ``b = (1 - cos th) / th^2``,
    ``c = (th - sin th) / th^3`` (their series below th^2 = 1e-16, as the single run)."""
    rx, ry, rz, wx, wy, wz = xi
    th2 = wx * wx + wy * wy + wz * wz
    th = np.sqrt(th2)
    sin, cos = np.sin(th), np.cos(th)
    with np.errstate(divide="ignore", invalid="ignore"):  # th = 0: the series below
        a, b, c = sin / th, (1.0 - cos) / th2, (th - sin) / (th2 * th)
    small = th2 < 1e-16
    if small.any():
        a = np.where(small, 1.0 - th2 / 6.0, a)
        b = np.where(small, 0.5 - th2 / 24.0, b)
        c = np.where(small, 1.0 / 6.0 - th2 / 120.0, c)
    g, cd = 1.0 - c * th2, c * (wx * rx + wy * ry + wz * rz)
    qx = p[0] - (g * rx + b * (wy * rz - wz * ry) + cd * wx)
    qy = p[1] - (g * ry + b * (wz * rx - wx * rz) + cd * wy)
    qz = p[2] - (g * rz + b * (wx * ry - wy * rx) + cd * wz)
    h, bd = 1.0 - b * th2, b * (wx * qx + wy * qy + wz * qz)
    out = np.empty_like(p)
    out[0] = h * qx - a * (wy * qz - wz * qy) + bd * wx
    out[1] = h * qy - a * (wz * qx - wx * qz) + bd * wy
    out[2] = h * qz - a * (wx * qy - wy * qx) + bd * wz
    return out


def _linearize_batch(law: ServoLaw, s: np.ndarray, p_e_true: np.ndarray, valid: np.ndarray, desired) -> dict:
    """``ServoLaw._linearize`` for a batch of features (B, 4): current or mean interaction.
    Lost runs get the law at s* (what the loop records for them)."""
    B = s.shape[0]
    s4 = s.reshape(B, 1, 4)
    p_true = np.where(valid[:, None], p_e_true, law.p_star.reshape(3)) if law.depth == "true" else None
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

