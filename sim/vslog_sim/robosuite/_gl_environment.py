"""The GL environment, set before MuJoCo or any GL context loads (MuJoCo reads ``MUJOCO_GL`` when
it is first imported, Mesa reads ``LP_NUM_THREADS`` when a context is created)."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")
if os.environ["MUJOCO_GL"] in ("egl", "osmesa"):  # PyOpenGL must use the same platform as MuJoCo
    os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
# Mesa's software rasterizer (llvmpipe, no GPU) gives every GL context as many threads as there
# are cores; our two cameras render at once, each in its own context: half the cores each.
#: The user's own LP_NUM_THREADS, if any (the floor of ``vslog bench`` renders with it).
USER_LP_NUM_THREADS = os.environ.get("LP_NUM_THREADS")
os.environ.setdefault("LP_NUM_THREADS", str(max(1, (os.cpu_count() or 2) // 2)))
