import os

from hypothesis import settings

os.environ.setdefault("RERUN_ANALYTICS", "off")
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

# CI (CI=true) draws the same examples every run and keeps no example database, so a red CI is a
# real defect that repeats; locally the examples are random (and failures replay from .hypothesis/).
# A test's own @settings(max_examples=...) still wins over the profile's.
settings.register_profile("ci", derandomize=True, database=None, print_blob=True, max_examples=100, deadline=None)
if os.environ.get("CI", "").lower() not in ("", "0", "false"):
    settings.load_profile("ci")
