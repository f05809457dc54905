"""What a law must give back, checked where a plug-in first runs.

A law (:class:`vslog.control.ServoLaw`) gives ``compute_jacobian(s, p) -> (L, W)`` with ``s``
(n, 2N) features (N cameras; a stereo pair's (n, 4)) and ``p`` (n, 3) points, ``L`` (2Nn, 6) and
``W`` (m, 6), and ``compute_error_map(L3st) -> E`` (m, 2Nn) from the per-point blocks ``L_3D^st``
(n, 2N, 3), so that
``e1 = E (s - s*)`` and ``v = -lambda W+ e1 + gamma (I - W+ W) v_sec`` (eq. 10-11). A law that
raises, or returns other shapes or non-finite values, fails here with one line naming it.
"""

from __future__ import annotations

import numpy as np

from ..errors import InvalidValue
from ..model import rig_point_jacobian
from .law import ServoCommand, ServoLaw


class LawFailed(InvalidValue):
    """A law raised, or gave back something of the wrong shape, when evaluated. ``name`` is
    "law"; ``problem`` names the law and what went wrong."""


class _Contract(ValueError):
    """Something a law gave back is not what the contract says."""


def _shape(what: str, a: object, expected: tuple[int | None, ...]) -> np.ndarray:
    arr = np.asarray(a, dtype=float)
    if arr.ndim != len(expected) or any(e is not None and d != e for d, e in zip(arr.shape, expected, strict=True)):
        want = "x".join("m" if e is None else str(e) for e in expected)
        raise _Contract(f"{what} must be {want}, got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise _Contract(f"{what} is not finite")
    return arr


def probe_law(law: ServoLaw) -> None:
    """Evaluate a law at its desired features and check the shapes of the contract.

    Its two methods are evaluated, then a whole command.

    Args:
        law: the law.

    Raises:
        LawFailed: naming the law, when it raises or breaks the contract.
    """
    per = law.rig.features_per_point
    nf = per * law.n_points
    s_pts = law.s_star.reshape(-1, per)
    try:
        L, W = law.compute_jacobian(s_pts, law.p_star)
        _shape("compute_jacobian's L", L, (nf, 6))
        W = _shape("compute_jacobian's W", W, (None, 6))
        if W.shape[0] == 0:
            raise _Contract("compute_jacobian's W has no rows")
        E = law.compute_error_map(rig_point_jacobian(law.rig, s_pts, law.rig.depths(law.p_star)))
        _shape("compute_error_map's E", E, (W.shape[0], nf))
        check_command(law, law.command(law.s_star, np.zeros(6), law.p_star.reshape(-1)))
    except LawFailed:
        raise
    except Exception as exc:
        raise failure(law, exc, "at the desired features s*") from None


def check_command(law: ServoLaw, cmd: ServoCommand) -> None:
    """The command's twist and matrices have the contract's shapes and are finite (a ValueError
    saying which is not)."""
    _shape("the twist v", cmd.v, (6,))
    _shape("L", cmd.L, (law.rig.features_per_point * law.n_points, 6))
    W = _shape("W", cmd.W, (None, 6))
    _shape("e1", cmd.e1, (W.shape[0],))


def failure(law: ServoLaw, exc: BaseException, where: str) -> LawFailed:
    """The :class:`LawFailed` of a law's failure.

    Args:
        law: the law.
        exc: what it raised, or the breach found in what it returned.
        where: where it was evaluated, for the message ("at the desired features s*", ...).
    """
    what = str(exc) if isinstance(exc, _Contract) else f"raised {type(exc).__name__}: {exc}"
    return LawFailed("law", f"{law.name}: {what} ({where})")
