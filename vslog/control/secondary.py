"""The secondary task of the paper's experiment (section 4.1): a sinusoidal translation."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import defaults


@dataclass(frozen=True)
class OrbitTask:
    """``v_sec(t) = (A_x w_x cos(w_x t), -A_y w_y sin(w_y t), 0, 0, 0, 0)`` for ``t >= 0``, zero before.

    Projected on the null space of ``W`` (which, for a point, holds the rotations about axes
    through the point) the translation is turned into a motion on a sphere around the object.

    Attributes:
        amplitude_x: ``A_x``, m.
        amplitude_y: ``A_y``, m.
        omega_x: ``w_x``, rad/s.
        omega_y: ``w_y``, rad/s.
    """

    amplitude_x: float = defaults.ORBIT_AMPLITUDE_M[0]
    amplitude_y: float = defaults.ORBIT_AMPLITUDE_M[1]
    omega_x: float = defaults.ORBIT_OMEGA_RAD_S[0]
    omega_y: float = defaults.ORBIT_OMEGA_RAD_S[1]

    def __call__(self, t: float) -> np.ndarray:
        v = np.zeros(6)
        if t >= 0:
            v[0] = self.amplitude_x * self.omega_x * np.cos(self.omega_x * t)
            v[1] = -self.amplitude_y * self.omega_y * np.sin(self.omega_y * t)
        return v

    def to_dict(self) -> dict:
        return {"amplitude_m": [self.amplitude_x, self.amplitude_y], "omega_rad_s": [self.omega_x, self.omega_y]}
