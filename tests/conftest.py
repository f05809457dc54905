"""What every test shares: the hypothesis profile, the fast default and ``--all``, one ``vslog``
subprocess helper, and the kinematic runs that tests only read.

``uv run pytest`` runs the fast default: every test but those marked ``slow`` (subprocess-heavy:
the doc commands, the sweep CLI, a full disk, the fuzzers, signals and servers) and ``robosuite``
(rendered simulation, slow too). ``uv run pytest --all`` runs everything, as CI does. Naming test
files or nodes on the command line, or a ``-m`` expression, runs what they select, slow or not.
"""

import os
import subprocess
import sys
from pathlib import Path

import pytest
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


# -- the float-sensitive tests -------------------------------------------------------------------
#: Modules whose tests compare floats made through numpy's BLAS and LAPACK across code paths (a
#: batch against one run, the controller against the analysis, a Jacobi SVD against LAPACK) or
#: against a stored report: the bits of such floats depend on the BLAS kernel OpenBLAS picks for
#: the CPU and on its thread count, so each comparison must hold at the precision of its method
#: on any of them. They are marked ``numerics``; CI runs them under every OpenBLAS kernel the CPU
#: can run, with 1 and 2 BLAS threads (scripts/ci_numerics.sh, run by .ci/run).
NUMERICS = {"test_log_compat", "test_analysis_many", "test_analysis_recompute", "test_analysis_fits",
            "test_analysis_agreement", "test_analysis_claims", "test_sweep_batch", "test_model_jacobi",
            "test_model_theory", "test_model_rigs", "test_points_theory", "test_control", "test_control_cameras",
            "test_check_paper", "test_kinematic_experiment", "test_sweep_report", "test_experiments",
            "test_replay", "test_task_options", "test_sweep_sensitivity"}


# -- the fast default ----------------------------------------------------------------------------
def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--all", action="store_true", dest="run_all",
                     help="run the slow and robosuite tests too (what CI runs); without it, and without file "
                          "arguments or -m, only the fast default runs")


def _everything_selected(config: pytest.Config) -> bool:
    """``--all``, a ``-m`` expression, or files and nodes named: run what that selects."""
    return bool(config.getoption("run_all") or config.option.markexpr
                or config.args_source != pytest.Config.ArgsSource.TESTPATHS)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if item.get_closest_marker("robosuite"):
            item.add_marker(pytest.mark.slow)
        if item.module is not None and item.module.__name__.rpartition(".")[2] in NUMERICS:
            item.add_marker(pytest.mark.numerics)
    if _everything_selected(config):
        return
    slow = [item for item in items if item.get_closest_marker("slow")]
    if slow:
        config.hook.pytest_deselected(items=slow)
        items[:] = [item for item in items if not item.get_closest_marker("slow")]


def pytest_report_header(config: pytest.Config) -> list[str]:
    from threadpoolctl import threadpool_info

    blas = [f"{i.get('internal_api')} {i.get('version')}, kernel {i.get('architecture')}, {i.get('num_threads')} "
            "threads" for i in threadpool_info() if i.get("user_api") == "blas"]
    which = ("vslog: every selected test (slow ones included)" if _everything_selected(config) else
             "vslog: the fast default (slow and robosuite tests deselected; `uv run pytest --all` runs them, "
             "as CI does)")
    return [which, f"numpy's BLAS: {'; '.join(blas) or 'unknown'}"]


# -- runs that tests only read -------------------------------------------------------------------
#: CI's length of a run (scripts/ci_paper_checks.sh): the paper's 300 positioning iterations, a
#: short secondary phase
CI_LENGTH = ("--positioning-steps", "300", "--secondary-steps", "60")


@pytest.fixture(scope="session")
def ci_runs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A directory with both laws' logs of one ``vslog run --backend kinematic`` (rough rig, CI
    length, seed 0), made once per session. Read them; never write into it."""
    out = tmp_path_factory.mktemp("ci_runs") / "runs"
    done = vslog("run", "--backend", "kinematic", "--law", "both", "--calibration", "rough", *CI_LENGTH,
                 "--no-progress", "--out", out)
    assert done.returncode == 0, done.stderr
    return out
