"""The primary-task gain: a constant ``lambda``, or ViSP's adaptive gain (``vpAdaptiveGain``).

    lambda(x) = (lambda_0 - lambda_inf) exp(-lambda'_0 x / (lambda_0 - lambda_inf)) + lambda_inf

evaluated, as ViSP's ``vpServo::computeControlLaw`` does, at ``x = |W+ e1|_inf``: the infinity
norm of the task error mapped to a twist (not of ``e1`` itself). ``lambda(0) = lambda_0`` near
convergence, ``lambda_inf`` for large errors, ``lambda'_0`` the slope at 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import InvalidValue

#: Largest gain magnitude (1/s) a law accepts (:meth:`vslog.control.ServoLaw.check_gains`).
MAX_GAIN = 1000.0
#: How an adaptive gain is written on the command line and in files: ``adaptive:L0,LINF,SLOPE0``.
ADAPTIVE_PREFIX = "adaptive:"


@dataclass(frozen=True)
class AdaptiveGain:
    """ViSP's ``vpAdaptiveGain(at_zero, at_infinity, slope_at_zero)``.

    ``at_zero > at_infinity > 0``, ``slope_at_zero > 0``, ``at_zero <= MAX_GAIN``; else
    :class:`InvalidValue` naming ``gain``.

    Attributes:
        at_zero: ``lambda_0``, the gain near convergence, 1/s.
        at_infinity: ``lambda_inf``, the gain for large errors, 1/s.
        slope_at_zero: ``lambda'_0``, the slope at 0.
    """

    at_zero: float
    at_infinity: float
    slope_at_zero: float

    def __post_init__(self) -> None:
        values = (self.at_zero, self.at_infinity, self.slope_at_zero)
        if not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in values):
            raise InvalidValue("gain", f"adaptive needs three finite numbers L0, LINF, SLOPE0, got {values!r}")
        if not self.at_infinity > 0:
            raise InvalidValue("gain", f"adaptive LINF (the gain for large errors) must be > 0, "
                                       f"got {self.at_infinity:g}")
        if not self.at_zero > self.at_infinity:
            raise InvalidValue("gain", f"adaptive L0 must be > LINF (the gain grows as the error vanishes), got "
                                       f"L0 = {self.at_zero:g}, LINF = {self.at_infinity:g}")
        if not self.at_zero <= MAX_GAIN:
            raise InvalidValue("gain", f"adaptive L0 must be at most {MAX_GAIN:g} 1/s, got {self.at_zero:g}")
        if not self.slope_at_zero > 0:
            raise InvalidValue("gain", f"adaptive SLOPE0 must be > 0, got {self.slope_at_zero:g}")
        for name in ("at_zero", "at_infinity", "slope_at_zero"):
            object.__setattr__(self, name, float(getattr(self, name)))

    def __call__(self, x: float) -> float:
        """``lambda(x)``, ``x >= 0`` the infinity norm of ``W+ e1``."""
        a = self.at_zero - self.at_infinity
        return a * math.exp(-(self.slope_at_zero / a) * x) + self.at_infinity

    @property
    def text(self) -> str:
        """``adaptive:L0,LINF,SLOPE0``, as the option takes it."""
        return f"{ADAPTIVE_PREFIX}{self.at_zero:g},{self.at_infinity:g},{self.slope_at_zero:g}"

    def to_dict(self) -> dict:
        return {"kind": "adaptive", "at_zero": self.at_zero, "at_infinity": self.at_infinity,
                "slope_at_zero": self.slope_at_zero, "evaluated_at": "|W+ e1|_inf"}

    @classmethod
    def from_dict(cls, d: dict) -> AdaptiveGain:
        return cls(d["at_zero"], d["at_infinity"], d["slope_at_zero"])


Gain = float | AdaptiveGain


def parse_gain(text: str | float) -> Gain:
    """``"0.5"`` (or a number) -> 0.5; ``"adaptive:4,0.4,30"`` -> :class:`AdaptiveGain`.

    A constant is checked where it is used (:meth:`vslog.control.ServoLaw.check_gains`).

    Args:
        text: a number, its text, or ``adaptive:L0,LINF,SLOPE0``.

    Raises:
        InvalidValue: naming ``gain``, for bad text.
    """
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        return float(text)
    if not isinstance(text, str):
        raise InvalidValue("gain", f"must be a number or adaptive:L0,LINF,SLOPE0, got {text!r}")
    t = text.strip()
    if t.startswith(ADAPTIVE_PREFIX):
        parts = t[len(ADAPTIVE_PREFIX):].split(",")
        try:
            values = [float(p) for p in parts]
        except ValueError:
            values = []
        if len(values) != 3 or len(parts) != 3:
            raise InvalidValue("gain", f"adaptive takes three numbers L0,LINF,SLOPE0 (e.g. adaptive:4,0.4,30), "
                                       f"got {text!r}")
        return AdaptiveGain(*values)
    try:
        return float(t)
    except ValueError:
        raise InvalidValue("gain", f"must be a number or adaptive:L0,LINF,SLOPE0, got {text!r}") from None


def gain_from_config(lam: float, gain: dict | None) -> Gain:
    """The gain a run's config describes.

    Args:
        lam: the config's ``lambda``, 1/s: the gain unless ``gain`` is adaptive.
        gain: the config's ``gain`` table (:meth:`AdaptiveGain.to_dict`), or None.
    """
    if isinstance(gain, dict) and gain.get("kind") == "adaptive":
        return AdaptiveGain.from_dict(gain)
    return float(lam)
