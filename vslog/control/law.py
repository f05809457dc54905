"""The control laws of section 3 as one hybrid task function (eq. 10-11), for rigs of N cameras.

    v = -lambda W+ e1 + gamma (I - W+ W) v_sec(t)

=================  ====================================  ==========================================
law                ``W``                                 ``e1``
=================  ====================================  ==========================================
``real_stereo``    ``L_3D(p*)``, 3x6 (N >= 2)            ``(L_3D^st*)+ (s - s*)``, metres (3D error)
``stacked_mono``   naive stack ``[L_i]`` at s*, 2Nx6     ``s - s*``, pixels
``ibvs``           proper stack ``[L_i i_M_e]``, 2Nx6    ``s - s*``, pixels (ViSP's and MVTB's IBVS)
=================  ====================================  ==========================================

All use the *nominal* rig. Features per point are the cameras' pixel pairs in rig order; with
several points (``s`` of length 2N n) the per-point blocks are stacked. ``lambda`` is a constant
or ViSP's adaptive gain at ``|W+ e1|_inf`` (:mod:`vslog.control.gain`).
"""

from __future__ import annotations

import enum
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .. import defaults
from ..errors import InvalidValue
from ..model import (
    RTOL,
    Rig,
    StereoRig,
    interaction_3d,
    kernel,
    naive_interaction,
    numerical_rank,
    pinv,
    rig_interaction,
    rig_point_jacobian,
    singular_values,
    triangulate,
)
from ..model._validate import as_float_array
from .gain import MAX_GAIN, AdaptiveGain, Gain
from .projector import Projector


class InteractionAt(str, enum.Enum):  # noqa: UP042 (str() and format() as before)
    """Where the interaction matrix is evaluated (ViSP's DESIRED / CURRENT / MEAN)."""

    DESIRED = "desired"
    CURRENT = "current"
    MEAN = "mean"


class DepthSource(str, enum.Enum):  # noqa: UP042
    """Depth used at the current features: estimated (triangulated from the rig's cameras, eq. 14
    on a parallel stereo rig), the ground truth, or, with one camera, the depth at the goal
    (``desired``); a constant in metres is a float instead (:func:`depth_option`).

    At the desired features the depth is always the one the goal implies (``p*``).
    """

    ESTIMATED = "estimated"
    TRUE = "true"
    DESIRED = "desired"


Depth = DepthSource | float


def depth_option(depth: DepthSource | str | float) -> Depth:
    """A :class:`DepthSource` by value, or a constant depth in metres (a number > 0, or its text)."""
    if isinstance(depth, DepthSource):
        return depth
    if isinstance(depth, str):
        try:
            return DepthSource(depth)
        except ValueError:
            pass
        try:
            depth = float(depth)
        except ValueError:
            known = ", ".join(m.value for m in DepthSource)
            raise InvalidValue("depth", f"must be one of {known} or a depth in metres, got {depth!r}") from None
    if isinstance(depth, bool) or not isinstance(depth, (int, float, np.integer, np.floating)):
        raise InvalidValue("depth", f"must be a DepthSource or a depth in metres, got {depth!r}")
    if not (np.isfinite(depth) and depth > 0):
        raise InvalidValue("depth", f"a constant depth must be a finite number of metres > 0, got {float(depth):g}")
    return float(depth)


def depth_value(depth: Depth) -> str | float:
    """What the log's metadata records: the source's name, or the constant in metres."""
    return depth.value if isinstance(depth, DepthSource) else depth


@dataclass(frozen=True)
class ServoCommand:
    """One evaluation of the law: the twist and everything it was made of."""

    v: np.ndarray  # (6,) commanded twist of F_e, in F_e
    e1: np.ndarray  # primary task error
    L: np.ndarray  # (4n, 6) the law's interaction matrix (L_st or L_sm) at the evaluation point
    W: np.ndarray  # (m, 6)
    W_singular_values: np.ndarray
    W_rank: int
    W_kernel: np.ndarray  # (6, 6 - rank), orthonormal columns
    projector: np.ndarray  # (6, 6) I - W+ W
    v_sec: np.ndarray  # (6,) the secondary-task velocity before projection
    v_ker: np.ndarray  # (6,) component of v in ker W
    v_range: np.ndarray  # (6,) component of v in ker(W)^perp
    z_hat: float  # estimated depth of the first point (eq. 14 on s; with N cameras its z in F_e)
    gain: float = float("nan")  # the lambda used: the constant, or the adaptive gain at |W+ e1|_inf

_ZERO6 = np.zeros(6)
_ZERO6.setflags(write=False)
_EYE6 = np.eye(6)
_EYE6.setflags(write=False)


@dataclass(frozen=True)
class _Linearization:
    L: np.ndarray
    W: np.ndarray
    E: np.ndarray  # e1 = E (s - s*)
    W_pinv: np.ndarray
    P: np.ndarray  # I - W+ W
    sv: np.ndarray
    rank: int
    K: np.ndarray  # orthonormal basis of ker W

    @classmethod
    def of(cls, L: np.ndarray, W: np.ndarray, L3st: np.ndarray, law: ServoLaw) -> _Linearization:
        if not isinstance(law.rig, StereoRig):
            return cls.of_one_svd(L, W, L3st, law)
        # the stereo rig's, as vslog has always computed them (its logs stay bit for bit)
        W_pinv = pinv(W, law.rtol)
        rank = int(numerical_rank(W, law.rtol))
        return cls(L=L, W=W, E=law.compute_error_map(L3st), W_pinv=W_pinv, P=np.eye(6) - W_pinv @ W,
                   sv=singular_values(W), rank=rank, K=kernel(W, dim=6 - rank))

    @classmethod
    def of_one_svd(cls, L: np.ndarray, W: np.ndarray, L3st: np.ndarray, law: ServoLaw) -> _Linearization:
        """:meth:`of` from one SVD of ``W``: its singular values, rank, pseudo-inverse (singular
        values below ``rtol * sigma_max`` dropped) and kernel (a rig of N cameras evaluating at
        the current features pays one SVD a step, not four)."""
        U, sv, Vt = np.linalg.svd(W, full_matrices=True)
        rank = int((sv > law.rtol * sv[0]).sum()) if sv.size and sv[0] > 0 else 0  # the method: no np.sum dispatch
        W_pinv = (Vt[:rank].T / sv[:rank]) @ U[:, :rank].T
        return cls(L=L, W=W, E=law.compute_error_map(L3st), W_pinv=W_pinv, P=_EYE6 - W_pinv @ W,
                   sv=sv, rank=rank, K=Vt[rank:].T)


def _points(name: str, s: ArrayLike, per_point: int = 4) -> np.ndarray:
    s = as_float_array(name, s)
    if s.ndim != 1 or s.size == 0 or s.size % per_point:
        what = "u_l, v_l, u_r, v_r" if per_point == 4 else "u_0, v_0, ..., one pixel pair per camera"
        raise ValueError(f"{name} must be a flat vector of {per_point}n features ({what} per point), "
                         f"got shape {s.shape}")
    return s.reshape(-1, per_point)


class ServoLaw(ABC):
    """Hybrid task ``v = -lambda W+ e1 + gamma (I - W+ W) v_sec``; subclasses give ``W`` and ``e1``."""

    name: str = ""
    #: Fewest cameras the law works with (``real_stereo`` triangulates: 2).
    min_cameras: int = 1
    #: Whether :meth:`compute_error_map` reads the blocks ``L_3D^st`` (False: only their shape,
    #: the pixel laws' identity; they are then not computed at the current features).
    uses_point_jacobian: bool = True

    def __init__(self, rig: Rig, s_star: ArrayLike, *, lam: Gain = defaults.LAMBDA, gamma: float = defaults.GAMMA,
                 interaction: InteractionAt | str = InteractionAt.DESIRED,
                 depth: DepthSource | str | float = DepthSource.ESTIMATED, rtol: float = RTOL,
                 p_star: ArrayLike | None = None, projector: Projector | str = "classic") -> None:
        """A law on a rig, servoing to ``s_star``.

        Args:
            rig: the nominal rig (1-4 cameras).
            s_star: the desired features, px, 2N per point (flat).
            lam: ``lambda``, a constant gain (1/s) or an :class:`~vslog.control.gain.AdaptiveGain`.
            gamma: the secondary task's gain ``gamma``, 1/s.
            interaction: where ``W`` is evaluated (:class:`InteractionAt`).
            depth: the depth at the current features (:class:`DepthSource` or a constant in
                metres): the triangulated ``estimated`` needs 2+ cameras, ``desired`` and a
                constant are for one camera.
            rtol: singular values of ``W`` below ``rtol * sigma_max`` count as 0 (rank,
                pseudo-inverse, kernel).
            p_star: the desired points in ``F_e`` (k, 3), m, needed with one camera (``s*`` gives
                no depth); with 2+ cameras ``p*`` is triangulated from ``s*`` and this must be None.
            projector: the secondary task's projection operator (:class:`~vslog.control.projector.Projector`,
                or its kind).

        Raises:
            InvalidValue: a gain, a depth or too few cameras for the law, naming the parameter.
            ValueError: ``s_star`` or ``p_star`` of the wrong shape, or a ``p_star`` given, missing
                or behind the camera.
        """
        self.gain = lam if isinstance(lam, AdaptiveGain) else None
        lam_value = lam.at_zero if isinstance(lam, AdaptiveGain) else lam
        self.check_gains(lam_value, gamma)
        n_cam = rig.n_cameras
        if n_cam < self.min_cameras:
            raise InvalidValue("law", f"{self.name or type(self).__name__} needs {self.min_cameras} or more cameras, "
                                      f"the rig has {n_cam}")
        self.rig = rig
        self.depth: Depth = depth_option(depth)
        if n_cam >= 2 and (self.depth is DepthSource.DESIRED or isinstance(self.depth, float)):
            raise InvalidValue("depth", f"{depth_value(self.depth)!r} is for one camera: with {n_cam} cameras the "
                                        "depth is triangulated (estimated) or true")
        if n_cam == 1 and self.depth is DepthSource.ESTIMATED:
            raise InvalidValue("depth", "estimated (triangulated) needs 2 or more cameras: with one camera use "
                                        "true, desired or a depth in metres")
        self._per_point = rig.features_per_point
        self.s_star = _points("s_star", s_star, self._per_point).reshape(-1)
        if n_cam >= 2:
            if p_star is not None:
                raise ValueError("p_star is triangulated from s_star with 2 or more cameras; give it only for one")
            self.p_star = triangulate(rig, self.s_star.reshape(-1, self._per_point))  # (n, 3), nominal rig
        else:
            if p_star is None:
                raise ValueError("p_star (the desired points in F_e) is needed with one camera: s_star gives no depth")
            self.p_star = as_float_array("p_star", p_star).reshape(-1, 3)
            if self.p_star.shape[0] * self._per_point != self.s_star.size:
                raise ValueError(f"p_star must hold one point per point of s_star ({self.s_star.size // 2}), "
                                 f"got {self.p_star.shape[0]}")
            if (rig.cameras[0].to_camera(self.p_star)[..., 2] <= 0).any():
                raise ValueError("p_star must lie in front of the camera")
        self.lam = float(lam_value)
        self.gamma, self.rtol = float(gamma), rtol
        self.interaction = InteractionAt(interaction)
        self.projector = Projector.of(projector)  # of the secondary task (vslog.control.projector)
        self._desired: _Linearization | None = None

    @staticmethod
    def check_gains(lam: float, gamma: float) -> None:
        """``0 < lambda <= MAX_GAIN`` and ``|gamma| <= MAX_GAIN`` (1/s).

        The bound keeps every twist finite: ``lambda dt`` beyond 2 already diverges at 30 Hz.

        Args:
            lam: ``lambda``, 1/s.
            gamma: ``gamma``, 1/s.

        Raises:
            InvalidValue: naming ``lam`` or ``gamma``, out of its interval.
        """
        for name, value in (("lam", lam), ("gamma", gamma)):
            number = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
            if name == "lam":
                ok, interval = number and 0 < value <= MAX_GAIN, f"(0, {MAX_GAIN:g}]"
            else:
                ok, interval = number and -MAX_GAIN <= value <= MAX_GAIN, f"[-{MAX_GAIN:g}, {MAX_GAIN:g}]"
            if not ok:  # NaN fails every comparison
                raise InvalidValue(name, f"must be a finite number in {interval}, got "
                                         f"{format(value, 'g') if number else repr(value)}")

    @property
    def n_points(self) -> int:
        return self.p_star.shape[0]

    # -- the two ingredients -----------------------------------------------------------------
    @abstractmethod
    def compute_jacobian(self, s: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(L, W)`` at the evaluation point.

        Args:
            s: the features, px, (n, 2N).
            p: the 3D points of ``F_e`` they imply, m, (n, 3).

        Returns:
            ``L`` (2Nn, 6), the law's interaction matrix, and ``W`` (m, 6), the Jacobian of ``e1``.
        """

    @abstractmethod
    def compute_error_map(self, L3st: np.ndarray) -> np.ndarray:
        """The linear map ``E`` with ``e1 = E (s - s*)``.

        Args:
            L3st: the per-point blocks ``L_3D^st`` of eq. 8-9 at the evaluation point, (n, 2N, 3).

        Returns:
            ``E``, (m, 2Nn).
        """

    # -- shared structure --------------------------------------------------------------------
    def _current_points(self, s: np.ndarray, p_e_true: np.ndarray | None) -> np.ndarray:
        """The points ``p`` (n, 3) the current features imply, by :attr:`depth`.

        Args:
            s: the current features, (n, 2N).
            p_e_true: the true points in ``F_e`` (read with ``depth="true"``, needed then).
        """
        if self.depth is DepthSource.TRUE:
            if p_e_true is None:
                raise ValueError("depth='true' needs p_e_true")
            return as_float_array("p_e_true", p_e_true).reshape(-1, 3)
        if self.depth is DepthSource.ESTIMATED:
            return triangulate(self.rig, s)
        cam = self.rig.cameras[0]  # one camera: back-projected at the desired or the constant depth
        z = cam.to_camera(self.p_star)[:, 2] if self.depth is DepthSource.DESIRED else self.depth
        return cam.back_project(s[:, 0:2], z)

    def _at(self, s: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        L, W = self.compute_jacobian(s, p)
        if not self.uses_point_jacobian:
            return L, W, np.zeros(s.shape + (3,))  # (..., n, 2N, 3): the shape is all the error map reads
        return L, W, rig_point_jacobian(self.rig, s, self.rig.depths(p))

    def _z_hat(self, s: np.ndarray, p_e_true: np.ndarray | None) -> float:
        """The estimated depth of the first point: eq. 14 on a parallel stereo rig, else the z in
        ``F_e`` of the point the law's depth gives (NaN where it gives none)."""
        if isinstance(self.rig, StereoRig):
            d = s[0, 0] - s[0, 2]
            return self.rig.baseline * self.rig.fu / d if d > 0 else float("nan")
        try:
            first = None if p_e_true is None else np.asarray(p_e_true, dtype=float).reshape(-1, 3)[:1]
            return float(self._current_points(s[:1], first)[0, 2])
        except ValueError:  # degenerate rays, no ground truth
            return float("nan")

    def _linearize(self, s: np.ndarray, p_e_true: np.ndarray | None) -> _Linearization:
        """Everything the law needs at its evaluation point; constant (computed once) at s*."""
        if self.interaction is InteractionAt.DESIRED:
            if self._desired is None:
                s_star = self.s_star.reshape(-1, self._per_point)
                self._desired = _Linearization.of(*self._at(s_star, self.p_star), self)
            return self._desired
        L, W, S = self._at(s, self._current_points(s, p_e_true))
        if self.interaction is InteractionAt.MEAN:
            Ld, Wd, Sd = self._at(self.s_star.reshape(-1, self._per_point), self.p_star)
            L, W, S = 0.5 * (L + Ld), 0.5 * (W + Wd), 0.5 * (S + Sd)
        return _Linearization.of(L, W, S, self)

    def command(self, s: ArrayLike, v_sec: np.ndarray | None = None,
                p_e_true: np.ndarray | None = None) -> ServoCommand:
        """Eq. 10-11 with a feed-forward secondary term: ``v = -lambda W+ e1 + gamma P v_sec``.

        Args:
            s: the current features, px, 2N per point (flat, as many points as ``s_star``).
            v_sec: the secondary task's twist before projection, (6,) (None: zero).
            p_e_true: the true points in ``F_e``, m, 3 per point (read with ``depth="true"``,
                needed then).
        """
        s_pts = _points("s", s, self._per_point)
        if s_pts.shape[0] != self.n_points:
            raise ValueError(f"s must have {self.s_star.size} features, got {s_pts.size}")
        v_sec = _ZERO6 if v_sec is None else as_float_array("v_sec", v_sec, tail=(6,))
        lin = self._linearize(s_pts, p_e_true)
        e1 = lin.E @ (s_pts.reshape(-1) - self.s_star)
        v_task = lin.W_pinv @ e1  # the primary task's twist before the gain
        lam = self.lam if self.gain is None else self.gain(float(np.abs(v_task).max()))
        P_sec = lin.P if self.projector.classic else self.projector.matrix(lin.W, e1, lin.P)
        v = -lam * v_task + self.gamma * (P_sec @ v_sec)
        v_ker = lin.P @ v
        return ServoCommand(v=v, e1=e1, L=lin.L, W=lin.W, W_singular_values=lin.sv, W_rank=lin.rank,
                            W_kernel=lin.K, projector=lin.P, v_sec=v_sec, v_ker=v_ker, v_range=v - v_ker,
                            z_hat=float(self._z_hat(s_pts, p_e_true)), gain=lam)

    def describe(self) -> dict:
        d = {"law": self.name, "lambda": self.lam, "gamma": self.gamma, "interaction": self.interaction.value,
             "depth": depth_value(self.depth), "rtol": self.rtol, "s_star": self.s_star.tolist(),
             "p_star": self.p_star.tolist()}
        if self.gain is not None:
            d["gain"] = self.gain.to_dict()
        if not self.projector.classic:  # a classic law's record as it was
            d["projector"] = self.projector.to_dict()
        return d


def _block_diagonal(blocks: np.ndarray) -> np.ndarray:
    """(n, a, b) -> the (n a, n b) block-diagonal matrix of the blocks, in order."""
    n, a, b = blocks.shape
    E = np.zeros((a * n, b * n))
    for k, block in enumerate(blocks):
        E[a * k:a * k + a, b * k:b * k + b] = block
    return E


class RealStereoLaw(ServoLaw):
    """Section 2.1: the screw transforms kept. ``W = L_3D(p*)``, ``e1 = (L_3D^st*)+ (s - s*)``;
    two or more cameras (the points are triangulated)."""

    name = "real_stereo"
    min_cameras = 2

    def compute_jacobian(self, s, p):
        L = rig_interaction(self.rig, s, self.rig.depths(p)).reshape(-1, 6)
        return L, interaction_3d(p).reshape(-1, 6)

    def compute_error_map(self, L3st):
        # per point: the 3D displacement that best explains the feature error (eq. 8-9)
        return _block_diagonal(np.linalg.pinv(L3st))


class _PixelErrorLaw(ServoLaw):
    """The laws on the pixel error: ``W = L``, ``e1 = s - s*`` (``E = I``); a subclass says how
    the cameras' blocks are stacked (:meth:`stack`)."""

    uses_point_jacobian = False

    @abstractmethod
    def stack(self, s: np.ndarray, z: tuple[np.ndarray, ...]) -> np.ndarray:
        """``L`` (n, 2N, 6) at the features ``s`` (n, 2N) and the depths ``z``, one (n,) per camera."""

    def compute_jacobian(self, s, p):
        L = self.stack(s, self.rig.depths(p)).reshape(-1, 6)
        return L, L

    def compute_error_map(self, L3st):
        return np.eye(L3st.shape[0] * L3st.shape[1])


class StackedMonoLaw(_PixelErrorLaw):
    """Section 2.2: the screw transforms neglected. ``W`` = the naive stack ``[L_i]`` (``L_sm`` at
    ``s*, z*`` for two cameras), ``e1 = s - s*``."""

    name = "stacked_mono"

    def stack(self, s, z):
        return naive_interaction(self.rig, s, z)


class IbvsLaw(_PixelErrorLaw):
    """Classic IBVS on the properly stacked interaction matrix: ``W = L = [L_i i_M_e]_i``,
    ``e1 = s - s*``. With one camera at ``F_e`` this is ViSP's ``vpServo`` (eye-in-hand) and MVTB's
    ``IBVS``; with two it is the real-stereo Jacobian of eq. 2 used directly."""

    name = "ibvs"

    def stack(self, s, z):
        return rig_interaction(self.rig, s, z)


#: The built-in laws by name; :mod:`vslog.control.registry` is where laws are looked up.
LAWS: dict[str, type[ServoLaw]] = {RealStereoLaw.name: RealStereoLaw, StackedMonoLaw.name: StackedMonoLaw,
                                   IbvsLaw.name: IbvsLaw}

