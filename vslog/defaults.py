"""The experiment's names and defaults, in one place (the paper's values, section 4).

Everything that falls back to a default reads it from here: the control laws, the experiment
config, the CLI options, the analysis and the viewer (the laws themselves are named by
:mod:`vslog.control.registry`). This module imports nothing, so the lightest parts of vslog (the
CLI's argument parsing, the rules engine) can use it for free.
"""

from __future__ import annotations

import math

#: ``--law both``: the order the laws run in, are logged, tabulated and shown (the wrong law
#: first, then the right one, as the paper's figures read).
BOTH_LAWS: tuple[str, ...] = ("stacked_mono", "real_stereo")

#: Primary-task gain ``lambda`` (eq. 10), 1/s.
LAMBDA = 1.0
#: Secondary-task gain ``gamma`` (eq. 10), dimensionless.
GAMMA = 0.2
#: Iterations of phase 1 (positioning) and phase 2 (the secondary task), at 30 Hz.
POSITIONING_STEPS = 300
SECONDARY_STEPS = 600
#: Desired features ``s* = (u_l, v_l, u_r, v_r)``, px from the principal point.
S_STAR_PX: tuple[float, float, float, float] = (40.0, 0.0, -40.0, 0.0)
#: The secondary task (section 4.1): amplitudes (m) and angular frequencies (rad/s) of
#: ``v_sec(t) = (A_x w_x cos(w_x t), -A_y w_y sin(w_y t), 0, 0, 0, 0)``.
ORBIT_AMPLITUDE_M: tuple[float, float] = (0.6, 0.6)
ORBIT_OMEGA_RAD_S: tuple[float, float] = (0.2 * math.pi, 0.2 * math.pi)

#: Iterations at the end of a phase over which the persistent roll rate is averaged
#: (``roll_rate_rad_s_last_100`` in the run summary and the report).
LAST_N_STEPS = 100

#: Largest number of iterations of one run (both phases): 10^7 steps are 3.9 days of simulated
#: time at 30 Hz and a log of some GB; more is a typo, refused before anything is written.
MAX_STEPS = 10_000_000

#: ViSP's task options (vslog.control.projector, vslog.control.joint_limits): the switch of the
#: large projection operator between |e1| = e0 and e1 (ViSP's, vslog.model.projection.E0, E1),
#: the pseudo-inverse threshold (vslog.model.RTOL), and the joint-limit avoidance's rho, rho1,
#: lambda_tune (ViSP's example values).
PROJECTOR_SWITCH: tuple[float, float] = (0.1, 0.7)
PINV_THRESHOLD = 1e-9
JOINT_LIMIT_AVOIDANCE: tuple[float, float, float] = (0.1, 0.3, 0.7)
