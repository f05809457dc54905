"""robosuite/MuJoCo backend of vslog: the PA-10-style arm, the stereo rig, the scene.

Importing this package registers the ``"PA10"`` robot with robosuite and patches robosuite
1.5.2's ``JOINT_VELOCITY`` controller (see :mod:`vslog_sim.robosuite.patches`). It selects EGL
rendering unless the caller chose a GL backend already: MuJoCo reads ``MUJOCO_GL`` when it is
first imported, so this must happen before ``import mujoco`` anywhere in the process (and
``LP_NUM_THREADS`` before the first GL context).
"""

from __future__ import annotations

import logging
import os
import sys
import types

# robosuite logs warnings at import that concern setups we do not use (private macro file,
# robosuite_models, mink's GR1 IK): keep its console to errors unless asked otherwise.
_level = logging.getLevelName(os.environ.get("VSLOG_ROBOSUITE_LOG_LEVEL", "ERROR").upper())
logging.getLogger("robosuite_logs").addFilter(lambda record: record.levelno >= _level)

from ._gl_environment import USER_LP_NUM_THREADS  # noqa: E402, F401  (first: before robosuite loads MuJoCo)


def _import_robosuite_without_numba() -> None:
    """Import robosuite with ``numba`` stubbed out, then restore it.

    robosuite imports numba (a large share of our start-up, `vslog bench`'s ``startup_s``) only to JIT a few
    transform helpers of its observables and controllers, which vslog's loop never calls
    (:mod:`~vslog_sim.robosuite.physics` runs the substeps). While robosuite is imported,
    ``numba`` is a stub whose ``jit`` returns the function unchanged; the real numba stays
    importable afterwards, for anyone else in the process.
    """
    if "robosuite" in sys.modules or "numba" in sys.modules:
        return
    stub = types.ModuleType("numba")
    stub.jit = lambda *args, **kwargs: (lambda func: func)  # type: ignore[attr-defined]
    sys.modules["numba"] = stub
    try:
        import robosuite  # noqa: F401
    finally:
        if sys.modules.get("numba") is stub:
            del sys.modules["numba"]


_import_robosuite_without_numba()

from . import patches  # noqa: E402  (after the GL environment variables)
from .pa10 import PA10  # noqa: E402

patches.apply()

__all__ = ["PA10", "RobosuiteBackend"]


def __getattr__(name: str):
    # The backend pulls in the whole env; load it only when asked for.
    if name == "RobosuiteBackend":
        from .backend import RobosuiteBackend

        return RobosuiteBackend
    raise AttributeError(name)
