"""The two control laws of section 3 as one hybrid task function (eq. 10-11).

    v = -lambda W+ e1 + gamma (I - W+ W) v_sec(t)

=================  ===========================  ==========================================
law                ``W``                        ``e1``
=================  ===========================  ==========================================
``real_stereo``    ``L_3D(p*)``, 3x6            ``(L_3D^st*)+ (s - s*)``, metres (3D error)
``stacked_mono``   ``L_sm(s*, z*)``, 4x6        ``s - s*``, pixels
=================  ===========================  ==========================================

Both use the *nominal* rig. With several points (``s`` of length 4n, per point
``(u_l, v_l, u_r, v_r)``) the per-point blocks are stacked.
"""

from __future__ import annotations

import enum
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from .. import defaults
from ..errors import InvalidValue
from ..model import (
    RTOL,
    StereoRig,
    interaction_3d,
    kernel,
    numerical_rank,
    pinv,
    singular_values,
    stacked_mono_interaction,
    stereo_interaction,
    stereo_point_jacobian,
    triangulate,
)
from ..model._validate import as_float_array
from .projector import Projector


class InteractionAt(str, enum.Enum):  # noqa: UP042 (str() and format() as before)
    """Where the interaction matrix is evaluated (ViSP's DESIRED / CURRENT / MEAN)."""

    DESIRED = "desired"
    CURRENT = "current"
    MEAN = "mean"


class DepthSource(str, enum.Enum):  # noqa: UP042
    """Depth used at the current features: estimated from disparity (eq. 14) or ground truth.

    At the desired features the depth is always the one ``s*`` implies (eq. 14 on ``s*``).
    """

    ESTIMATED = "estimated"
    TRUE = "true"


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
    z_hat: float  # estimated depth of the first point (eq. 14 on s)


#: Largest gain magnitude (1/s) a law accepts (:meth:`ServoLaw.check_gains`).
MAX_GAIN = 1000.0

_ZERO6 = np.zeros(6)
_ZERO6.setflags(write=False)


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
        W_pinv = pinv(W, law.rtol)
        rank = int(numerical_rank(W, law.rtol))
        return cls(L=L, W=W, E=law.compute_error_map(L3st), W_pinv=W_pinv, P=np.eye(6) - W_pinv @ W,
                   sv=singular_values(W), rank=rank, K=kernel(W, dim=6 - rank))


def _points(name: str, s) -> np.ndarray:
    s = as_float_array(name, s)
    if s.ndim != 1 or s.size == 0 or s.size % 4:
        raise ValueError(f"{name} must be a flat vector of 4n features (u_l, v_l, u_r, v_r per point), "
                         f"got shape {s.shape}")
    return s.reshape(-1, 4)


class ServoLaw(ABC):
    """Hybrid task ``v = -lambda W+ e1 + gamma (I - W+ W) v_sec``; subclasses give ``W`` and ``e1``."""

    name: str = ""

    def __init__(self, rig: StereoRig, s_star, *, lam: float = defaults.LAMBDA, gamma: float = defaults.GAMMA,
                 interaction: InteractionAt | str = InteractionAt.DESIRED,
                 depth: DepthSource | str = DepthSource.ESTIMATED, rtol: float = RTOL,
                 projector: Projector | str = "classic") -> None:
        self.check_gains(lam, gamma)
        self.rig = rig
        self.s_star = _points("s_star", s_star).reshape(-1)
        self.p_star = triangulate(rig, self.s_star.reshape(-1, 4))  # (n, 3), nominal rig
        self.lam, self.gamma, self.rtol = float(lam), float(gamma), rtol
        self.interaction = InteractionAt(interaction)
        self.depth = DepthSource(depth)
        self.projector = Projector.of(projector)  # of the secondary task (vslog.control.projector)
        self._desired: _Linearization | None = None

    @staticmethod
    def check_gains(lam: float, gamma: float) -> None:
        """``0 < lambda <= MAX_GAIN`` and ``|gamma| <= MAX_GAIN`` (1/s); else :class:`InvalidValue`.
        The bound keeps every twist finite: ``lambda dt`` beyond 2 already diverges at 30 Hz."""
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
        """``(L, W)`` at features ``s`` (n, 4) with the 3D points ``p`` (n, 3) they imply."""

    @abstractmethod
    def compute_error_map(self, L3st: np.ndarray) -> np.ndarray:
        """The linear map ``E`` with ``e1 = E (s - s*)``, from the blocks ``L_3D^st`` (n, 4, 3)."""

    # -- shared structure --------------------------------------------------------------------
    def _current_points(self, s: np.ndarray, p_e_true: np.ndarray | None) -> np.ndarray:
        if self.depth is DepthSource.TRUE:
            if p_e_true is None:
                raise ValueError("depth='true' needs p_e_true")
            return as_float_array("p_e_true", p_e_true).reshape(-1, 3)
        return triangulate(self.rig, s)

    def _at(self, s: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        z_l, z_r = self.rig.depths(p)
        L, W = self.compute_jacobian(s, p)
        return L, W, stereo_point_jacobian(self.rig, s, z_l, z_r)

    def _linearize(self, s: np.ndarray, p_e_true: np.ndarray | None) -> _Linearization:
        """Everything the law needs at its evaluation point; constant (computed once) at s*."""
        if self.interaction is InteractionAt.DESIRED:
            if self._desired is None:
                self._desired = _Linearization.of(*self._at(self.s_star.reshape(-1, 4), self.p_star), self)
            return self._desired
        L, W, S = self._at(s, self._current_points(s, p_e_true))
        if self.interaction is InteractionAt.MEAN:
            Ld, Wd, Sd = self._at(self.s_star.reshape(-1, 4), self.p_star)
            L, W, S = 0.5 * (L + Ld), 0.5 * (W + Wd), 0.5 * (S + Sd)
        return _Linearization.of(L, W, S, self)

    def command(self, s, v_sec: np.ndarray | None = None, p_e_true: np.ndarray | None = None) -> ServoCommand:
        """Eq. 10-11 with a feed-forward secondary term: ``v = -lambda W+ e1 + gamma P v_sec``."""
        s4 = _points("s", s)
        if s4.shape[0] != self.n_points:
            raise ValueError(f"s must have {self.s_star.size} features, got {s4.size}")
        v_sec = _ZERO6 if v_sec is None else as_float_array("v_sec", v_sec, tail=(6,))
        lin = self._linearize(s4, p_e_true)
        e1 = lin.E @ (s4.reshape(-1) - self.s_star)
        P_sec = lin.P if self.projector.classic else self.projector.matrix(lin.W, e1, lin.P)
        v = -self.lam * (lin.W_pinv @ e1) + self.gamma * (P_sec @ v_sec)
        v_ker = lin.P @ v
        d = s4[0, 0] - s4[0, 2]
        z_hat = self.rig.baseline * self.rig.fu / d if d > 0 else float("nan")
        return ServoCommand(v=v, e1=e1, L=lin.L, W=lin.W, W_singular_values=lin.sv, W_rank=lin.rank,
                            W_kernel=lin.K, projector=lin.P, v_sec=v_sec, v_ker=v_ker, v_range=v - v_ker,
                            z_hat=float(z_hat))

    def describe(self) -> dict:
        d = {"law": self.name, "lambda": self.lam, "gamma": self.gamma, "interaction": self.interaction.value,
             "depth": self.depth.value, "rtol": self.rtol, "s_star": self.s_star.tolist(),
             "p_star": self.p_star.tolist()}
        if not self.projector.classic:  # a classic law's record as it was
            d["projector"] = self.projector.to_dict()
        return d


class RealStereoLaw(ServoLaw):
    """Section 2.1: the screw transforms kept. ``W = L_3D(p*)``, ``e1 = (L_3D^st*)+ (s - s*)``."""

    name = "real_stereo"

    def compute_jacobian(self, s, p):
        z_l, z_r = self.rig.depths(p)
        L = stereo_interaction(self.rig, s, z_l, z_r).reshape(-1, 6)
        return L, interaction_3d(p).reshape(-1, 6)

    def compute_error_map(self, L3st):
        # per point: the 3D displacement that best explains the feature error (eq. 8-9)
        n = L3st.shape[0]
        E = np.zeros((3 * n, 4 * n))
        for k, block in enumerate(np.linalg.pinv(L3st)):
            E[3 * k:3 * k + 3, 4 * k:4 * k + 4] = block
        return E


class StackedMonoLaw(ServoLaw):
    """Section 2.2: the screw transforms neglected. ``W = L_sm(s*, z*)``, ``e1 = s - s*``."""

    name = "stacked_mono"

    def compute_jacobian(self, s, p):
        z_l, z_r = self.rig.depths(p)
        L = stacked_mono_interaction(self.rig, s, z_l, z_r).reshape(-1, 6)
        return L, L

    def compute_error_map(self, L3st):
        return np.eye(4 * L3st.shape[0])


#: The built-in laws by name; :mod:`vslog.control.registry` is where laws are looked up.
LAWS: dict[str, type[ServoLaw]] = {RealStereoLaw.name: RealStereoLaw, StackedMonoLaw.name: StackedMonoLaw}
