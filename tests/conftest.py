import os
import subprocess
import sys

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


#: What every ``vslog`` subprocess of the tests runs with: no analytics, no display (nothing opens a
#: window), matplotlib off-screen, and Ray's ``uv run`` hook and usage reports off.
SUBPROCESS_ENV = {"RERUN_ANALYTICS": "off", "MPLBACKEND": "Agg", "RAY_ENABLE_UV_RUN_RUNTIME_ENV": "0",
                  "RAY_USAGE_STATS_ENABLED": "0"}

#: A bound that only a hung command reaches (the slowest command of the suite, a robosuite run
#: at load 10, takes a few minutes).
SUBPROCESS_TIMEOUT_S = 1800.0


def vslog_env(columns: int | None = 200, **extra: str) -> dict[str, str]:
    """The environment of a ``vslog`` subprocess: ``columns`` sets ``COLUMNS`` (wide enough by
    default that no table wraps a key; None: unset, rich's own choice off a terminal)."""
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "COLUMNS")}
    env.update(SUBPROCESS_ENV)
    if columns is not None:
        env["COLUMNS"] = str(columns)
    env.update(extra)
    return env


def vslog(*args, cwd=None, timeout: float = SUBPROCESS_TIMEOUT_S, env: dict[str, str] | None = None,
          columns: int | None = 200, input: str | None = None) -> subprocess.CompletedProcess:
    """``python -m vslog ARGS`` in a subprocess (arguments may be paths), its output captured as text."""
    return subprocess.run([sys.executable, "-m", "vslog", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout, env=vslog_env(columns) if env is None else env, input=input)


def one_line_exit_2(out: subprocess.CompletedProcess, message: str = "", *, stdout_empty: bool = False) -> None:
    """Bad input: exit code 2, one line on stderr holding ``message``, no traceback."""
    assert out.returncode == 2, (out.returncode, out.stdout, out.stderr)
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], out.stderr
    assert "Traceback" not in out.stderr
    if stdout_empty:
        assert out.stdout == "", out.stdout
