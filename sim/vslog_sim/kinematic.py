"""Kinematic simulator: no physics, no rendering. The fast path for tests and CPU-only users.

The rig is a free-flying frame (ViSP's ``vpSimulatorCamera``): it moves exactly with the
commanded twist, constant over the control period ``dt`` (``world_T_e <- world_T_e exp(v dt)``,
in closed form on SE(3)); the target's markers are projected through every *true* camera of the
scenario (1 to 4); the controller, elsewhere, only knows the nominal rig.

There is no image: the projected marker centre serves as every point feature (``--feature
centroid`` and ``bbox_center`` alike; :meth:`KinematicBackend.describe` says so).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from vslog.errors import InvalidValue
from vslog.model import make_transform, transform_points
from vslog.scenario import Scenario
from vslog.step import BlobStats, Observation
from vslog.target import Target

from .backend import DT, FEATURES

#: World pose of the rig at start: F_e's z (optical axes) along world +x, its y down (world -z),
#: 1 m above the floor. World is z-up like MuJoCo's; the object frame is world-aligned, so this
#: is the transpose of :data:`vslog.target.E_R_O_START` (tested).
WORLD_R_E0 = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
WORLD_T_E0 = make_transform(WORLD_R_E0, np.array([0.0, 0.0, 1.0]))
#: Longest control period the kinematic backend takes, s (MVTB's examples use a unit step of 1 s).
MAX_PERIOD_S = 10.0
#: How the commanded twist moves the rig over a period: the exact exponential (ViSP's
#: ``vpExponentialMap::direct``), or MVTB's first-order ``SE3.Delta`` (``I + [v dt]^``, the rotation
#: re-orthonormalised by spatialmath's ``trnorm``), to compare with that toolbox's runs.
INTEGRATIONS = ("exact", "first_order")


def check_period(dt: float) -> None:
    """The control period must be a finite number of seconds in (0, 10] (:class:`InvalidValue` otherwise)."""
    if isinstance(dt, bool) or not (isinstance(dt, (int, float)) and math.isfinite(dt) and 0 < dt <= MAX_PERIOD_S):
        raise InvalidValue("dt", f"must be a finite number of seconds in (0, {MAX_PERIOD_S:g}], got {dt!r}")


def check_feature_noise(feature_noise_px: float) -> None:
    """The pixel noise must be a finite standard deviation >= 0 (:class:`InvalidValue` otherwise)."""
    if not (isinstance(feature_noise_px, (int, float)) and math.isfinite(feature_noise_px) and feature_noise_px >= 0):
        raise InvalidValue("feature_noise_px", f"must be a finite number >= 0 (px), got {feature_noise_px!r}")


class KinematicBackend:
    """The rig as a free-flying frame; the target's markers seen through the true cameras."""

    name = "kinematic"
    dt: float = DT  # the default; an instance's own period is set in __init__
    releases_gil = False  # pure Python and numpy: the log is written on the loop's thread

    def __init__(self, scenario: Scenario, *, feature_noise_px: float = 0.0, blob_radius_m: float = 0.02,
                 border_margin_px: float = 2.0, target: Target | None = None, feature: str = "centroid",
                 dt: float = DT, e_T_object: np.ndarray | None = None, integration: str = "exact") -> None:
        """The backend of a scenario (its true rig sees the markers).

        Args:
            scenario: the scenario.
            feature_noise_px: the standard deviation of Gaussian pixel noise on every feature
                (seeded), px.
            blob_radius_m: the radius of the disc each marker's blob area is computed from (for
                the blob record), m.
            border_margin_px: a blob closer than this to the image border (beyond its radius),
                px, touches it (lost).
            target: the markers (None: one point at the object origin).
            feature: the point feature asked for (``centroid`` or ``bbox_center``): both are the
                projected marker centre here.
            dt: the control period, s (default the paper's 1/30).
            e_T_object: the object's pose in ``F_e`` at the start, 4x4 (an experiment's start
                pose; None: at ``scenario.object_in_e`` with the world-aligned axes of
                :data:`WORLD_R_E0`).
            integration: one of :data:`INTEGRATIONS`.

        Raises:
            InvalidValue: a bad noise, period, feature or integration, naming it.
        """
        check_feature_noise(feature_noise_px)
        check_period(dt)
        if integration not in INTEGRATIONS:
            raise InvalidValue("integration", f"must be one of {', '.join(INTEGRATIONS)}, got {integration!r}")
        self.integration = integration
        self._step = _se3_exp_one if integration == "exact" else _first_order_step
        if feature not in FEATURES:
            raise InvalidValue("feature", f"must be one of {', '.join(FEATURES)}, got {feature!r}")
        self.dt = float(dt)
        self.target = target
        self.feature = feature
        self.scenario = scenario
        self.feature_noise_px = float(feature_noise_px)
        self.blob_radius_m = float(blob_radius_m)
        self.border_margin_px = float(border_margin_px)
        self._e_T_object = None if e_T_object is None else np.asarray(e_T_object, dtype=float)
        if e_T_object is None:
            self.world_T_object = make_transform(t=transform_points(WORLD_T_E0, scenario.object_in_e))
            # markers in the world (the object frame is world-aligned); None: the object point alone
            self._world_markers = (None if target is None or (target.k == 1 and not target.points_o().any())
                                   else self.world_T_object[:3, 3] + target.points_o())
        else:
            self.world_T_object = WORLD_T_E0 @ np.asarray(e_T_object, dtype=float)
            points_o = np.zeros((1, 3)) if target is None else target.points_o()
            self._world_markers = transform_points(self.world_T_object, points_o)
        self._rng = np.random.default_rng(0)
        true = scenario.true
        self._n_cameras = true.n_cameras
        self._c_R_e = np.stack([c.c_T_e[:3, :3] for c in true.cameras])  # (N, 3, 3)
        self._c_t_e = np.stack([c.c_T_e[:3, 3] for c in true.cameras])  # (N, 3)
        # per camera: fu, fv, the blob radius times each (r fu / z is (r fu) / z: the same bits),
        # and the image bounds about the principal point: u in [-left, right], v in [-top, bottom]
        self._optics = [(c.fu, c.fv, self.blob_radius_m * c.fu, self.blob_radius_m * c.fv,
                         float(c.cx), c.width - float(c.cx), float(c.cy), c.height - float(c.cy))  # type: ignore[arg-type]
                        for c in true.cameras]
        self._frames = [(f, c.e_T_c) for f, c in zip(true.frame_ids, true.cameras, strict=True)]
        self.world_T_e = WORLD_T_E0.copy()
        self.sim_time = 0.0
        self._k = 0

    def reset(self, seed: int) -> Observation:
        self._rng = np.random.default_rng(seed)
        self.world_T_e = WORLD_T_E0.copy()
        self._k = 0
        self.sim_time = 0.0
        return self._observe(np.zeros(6))

    def step(self, v_e: np.ndarray) -> Observation:
        v_e = np.asarray(v_e, dtype=float)
        xs = v_e.tolist() if v_e.shape == (6,) else None
        if xs is None or not all(map(math.isfinite, xs)):
            raise ValueError(f"v_e must be 6 finite numbers, got {v_e!r}")
        dt = self.dt  # v dt on floats: numpy's elementwise products, the same bits
        # a new array each step (never mutated in place), so observations may keep references
        self.world_T_e = self.world_T_e @ self._step([x * dt for x in xs])
        self._k += 1
        self.sim_time = self._k * self.dt  # integer steps: no accumulated float drift
        return self._observe(v_e.copy())

    def _observe(self, v_meas: np.ndarray) -> Observation:
        R, t = self.world_T_e[:3, :3], self.world_T_e[:3, 3]
        if self._world_markers is None:
            p_e = R.T @ (self.world_T_object[:3, 3] - t)
            points = [(self._c_R_e @ p_e + self._c_t_e).tolist()]
        elif len(self._world_markers) == 1:
            p_e = (self._world_markers[0] - t) @ R
            points = [(self._c_R_e @ p_e + self._c_t_e).tolist()]
        else:
            p_all = (self._world_markers - t) @ R  # (k, 3): R^T (p_w - t) per marker
            points = in_cameras(self._c_R_e, self._c_t_e, p_all).tolist()
            p_e = p_all.reshape(-1)
        blobs, s = self._project(points)
        world_T = {"e": self.world_T_e}
        for frame, e_T_c in self._frames:
            world_T[frame] = self.world_T_e @ e_T_c
        world_T["object"] = self.world_T_object
        return Observation(sim_time=self.sim_time, s=np.array(s), blobs=blobs[0], p_e_true=p_e,
                           v_meas=v_meas, world_T=world_T, extra_blobs=tuple(blobs[1:]))

    def _project(self, points: list[list[list[float]]]) -> tuple[list[tuple[BlobStats, ...]], list[float]]:
        """The markers through every true camera: each marker's blobs and the 2N k features
        (marker-major; NaN where lost).

        Args:
            points: per marker, per camera, the marker in the camera's frame ``(x, y, z)``, m.
        """
        n = self._n_cameras
        if self.feature_noise_px:  # one draw for every marker: the stream of a draw per marker
            noise = self._rng.normal(0.0, self.feature_noise_px, 2 * n * len(points)).tolist()
        out, s = [], [math.nan] * (2 * n * len(points))
        for m, per_camera in enumerate(points):
            blobs = []
            for i, ((x, y, z), (fu, fv, r_fu, r_fv, left, right, top, bottom)) in enumerate(
                    zip(per_camera, self._optics, strict=True)):
                if z <= 0:
                    blobs.append(BlobStats.lost("behind the camera"))
                    continue
                u, v = fu * x / z, fv * y / z
                k = 2 * (n * m + i)
                if self.feature_noise_px:
                    u, v = u + noise[k], v + noise[k + 1]
                r_u, r_v = r_fu / z, r_fv / z
                margin = self.border_margin_px + max(r_u, r_v)
                # with the principal point at the centre: |u| > W/2 - margin, as a stereo rig always had it
                if u > right - margin or -u > left - margin or v > bottom - margin or -v > top - margin:
                    blobs.append(BlobStats.lost("touches border"))
                    continue
                blobs.append(BlobStats(True, u, v, math.pi * r_u * r_v, min(r_u, r_v) / max(r_u, r_v),
                                       0.0 if r_u >= r_v else math.pi / 2))
                s[k], s[k + 1] = u, v
            out.append(tuple(blobs))
        return out, s

    def describe(self) -> dict:
        d = {"name": self.name, "dt": self.dt, "feature_noise_px": self.feature_noise_px,
             "integration": ("exact SE(3) exponential of the constant commanded twist" if self.integration == "exact"
                             else "first order: I + [v dt]^, rotation re-orthonormalised (MVTB's SE3.Delta)")}
        if self._e_T_object is not None:
            d["e_T_object_start"] = self._e_T_object.tolist()
        if self.feature != "centroid" or self._world_markers is not None:  # the one-point default is logged as before
            d["feature"] = self.feature
            d["feature_note"] = ("no image: the projected marker centre is the point feature "
                                 "(centroid and bbox_center alike)")
        return d

    def close(self) -> None:
        pass


def in_cameras(c_R_e: np.ndarray, c_t_e: np.ndarray, p_e: np.ndarray) -> np.ndarray:
    """Points of ``F_e`` in each camera's frame, ``c_R_e p + c_t_e``; (N, 3, 3), (N, 3), (k, 3) ->
    (k, N, 3): one matmul for every marker, each (3, 3) by (3, 1) product the one
    ``c_R_e @ p`` makes for a single point (the same bits, tested)."""
    return np.matmul(c_R_e, p_e[:, None, :, None])[..., 0] + c_t_e


def _se3_exp_one(xi: Sequence[float]) -> np.ndarray:
    """:func:`vslog.model.se3_exp` for one twist ``xi`` (6 floats), in scalar arithmetic (the
    loop's hot path): ``R = I + a K + b K^2``, ``t = (I + b K + c K^2) rho`` with ``K = [w]x``."""
    rx, ry, rz, wx, wy, wz = xi
    th2 = wx * wx + wy * wy + wz * wz
    if th2 < 1e-16:
        a, b, c = 1.0 - th2 / 6.0, 0.5 - th2 / 24.0, 1.0 / 6.0 - th2 / 120.0
    else:
        th = math.sqrt(th2)
        a, b, c = math.sin(th) / th, (1.0 - math.cos(th)) / th2, (th - math.sin(th)) / (th2 * th)
    # K^2 = w w^T - th2 I
    xx, yy, zz, xy, xz, yz = wx * wx - th2, wy * wy - th2, wz * wz - th2, wx * wy, wx * wz, wy * wz
    R = ((1.0 + b * xx, -a * wz + b * xy, a * wy + b * xz),
         (a * wz + b * xy, 1.0 + b * yy, -a * wx + b * yz),
         (-a * wy + b * xz, a * wx + b * yz, 1.0 + b * zz))
    V = ((1.0 + c * xx, -b * wz + c * xy, b * wy + c * xz),
         (b * wz + c * xy, 1.0 + c * yy, -b * wx + c * yz),
         (-b * wy + c * xz, b * wx + c * yz, 1.0 + c * zz))
    t = [V[i][0] * rx + V[i][1] * ry + V[i][2] * rz for i in range(3)]
    return np.array([*R[0], t[0], *R[1], t[1], *R[2], t[2], 0.0, 0.0, 0.0, 1.0]).reshape(4, 4)


def _first_order_step(xi: Sequence[float]) -> np.ndarray:
    """MVTB's ``SE3.Delta(xi)`` of a twist ``xi`` (6 floats): ``trnorm(I + [xi]^)``,
    spatialmath's normalisation (``a`` kept, ``n = o x a``, ``o = a x n``, each column made a
    unit vector)."""
    rx, ry, rz, wx, wy, wz = xi
    o = np.array([-wz, 1.0, wx])
    a = np.array([wy, -wx, 1.0])
    n = np.cross(o, a)
    o = np.cross(a, n)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2] = n / np.linalg.norm(n), o / np.linalg.norm(o), a / np.linalg.norm(a)
    T[:3, 3] = (rx, ry, rz)
    return T
