"""The wheel installs into a fresh environment without robosuite and MuJoCo, and the analysis
side works there: ``run --backend kinematic``, ``info``, ``report --json``, ``check``, ``compare``,
``view --save`` (docs/architecture.md, "One distribution"). ``run --backend robosuite`` says which extra it needs."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from .conftest import SUBPROCESS_TIMEOUT_S

ROOT = Path(__file__).resolve().parents[1]
UNREACHABLE = ("error sending request", "Failed to fetch", "dns error", "Connection refused", "timed out",
               "failed to lookup address", "Could not connect", "network")

pytestmark = pytest.mark.slow


def _uv(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(["uv", *args], capture_output=True, text=True, cwd=cwd, timeout=SUBPROCESS_TIMEOUT_S,
                          env={**os.environ, "UV_NO_PROGRESS": "1"})


@pytest.fixture(scope="module")
def base_env(tmp_path_factory) -> Path:
    """A venv holding the wheel and its base dependencies only; its ``bin`` directory."""
    if shutil.which("uv") is None:
        pytest.skip("uv is not installed: it builds the wheel and the fresh venv")
    tmp = tmp_path_factory.mktemp("wheel")
    build = _uv("build", "--wheel", "--out-dir", str(tmp / "dist"), cwd=ROOT)
    assert build.returncode == 0, build.stderr
    (wheel,) = (tmp / "dist").glob("vslog-*.whl")
    venv = tmp / "venv"
    made = _uv("venv", "--quiet", str(venv), "--python", sys.executable, cwd=tmp)
    assert made.returncode == 0, made.stderr
    python = venv / "bin" / "python"
    inst = _uv("pip", "install", "--quiet", "--python", str(python), str(wheel), cwd=tmp)
    if inst.returncode != 0 and any(s.lower() in inst.stderr.lower() for s in UNREACHABLE):
        pytest.skip(f"the package index is unreachable (and not in uv's cache): {inst.stderr.strip()[:200]}")
    assert inst.returncode == 0, inst.stderr
    return venv / "bin"


def _vslog(bin_dir: Path, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("VIRTUAL_ENV", "PYTHONPATH")}
    env["RERUN_ANALYTICS"] = "off"
    return subprocess.run([str(bin_dir / "vslog"), *args], capture_output=True, text=True, cwd=cwd,
                          timeout=SUBPROCESS_TIMEOUT_S, env=env)


def test_the_wheel_holds_three_vslog_packages_and_no_generic_names(base_env):
    code = ("import importlib.util as u, json, vslog, vslog_sim, vslog_analysis; "
            "print(json.dumps({m: u.find_spec(m) is not None for m in "
            "('robosuite', 'mujoco', 'sim', 'analysis', 'vslog_sim', 'vslog_analysis')} | "
            "{'vslog_file': vslog.__file__}))")
    out = subprocess.run([str(base_env / "python"), "-c", code], capture_output=True, text=True,
                         timeout=SUBPROCESS_TIMEOUT_S, cwd=base_env)
    assert out.returncode == 0, out.stderr
    found = json.loads(out.stdout)
    assert not found["robosuite"] and not found["mujoco"], "the base install must not pull the sim extra"
    assert not found["sim"] and not found["analysis"], "no top-level package with a generic name"
    assert found["vslog_sim"] and found["vslog_analysis"]
    assert "site-packages" in found["vslog_file"], "the test must run the installed wheel, not the checkout"


def test_the_analysis_side_works_without_robosuite(base_env, tmp_path):
    run = _vslog(base_env, "run", "--backend", "kinematic", "--out", "runs", "--secondary-steps", "60",
                 "--no-progress", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    logs = [tmp_path / "runs" / f"{law}.mcap" for law in ("stacked_mono", "real_stereo")]
    assert all(p.is_file() for p in logs)
    info = _vslog(base_env, "info", str(logs[1]), "--json", cwd=tmp_path)
    assert info.returncode == 0 and json.loads(info.stdout)["steps"] == 360, info.stderr
    report = _vslog(base_env, "report", str(logs[1]), "--json", cwd=tmp_path)
    assert report.returncode == 0, report.stderr
    doc = json.loads(report.stdout)
    assert doc["law"] == "real_stereo" and doc["rank"]["L_st"]["max"] == 3
    check = _vslog(base_env, "check", *map(str, logs), cwd=tmp_path)
    assert check.returncode == 0 and "passed: 2 run(s)" in check.stdout, check.stdout + check.stderr
    again = _vslog(base_env, "run", "--backend", "kinematic", "--law", "real_stereo", "--out", "again",
                   "--secondary-steps", "60", "--no-progress", cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    compare = _vslog(base_env, "compare", str(logs[1]), "again/real_stereo.mcap", "--exact", cwd=tmp_path)
    assert compare.returncode == 0 and "passed: identical" in compare.stdout, compare.stdout + compare.stderr
    view = _vslog(base_env, "view", *map(str, logs), "--save", "both.rrd", "--no-analysis", cwd=tmp_path)
    assert view.returncode == 0 and (tmp_path / "both.rrd").stat().st_size > 0, view.stderr


def test_the_robosuite_backend_names_the_extra_it_needs(base_env, tmp_path):
    out = _vslog(base_env, "run", "--backend", "robosuite", "--out", "r", cwd=tmp_path)
    assert out.returncode == 2
    assert out.stderr == "vslog run: --backend robosuite needs the sim extra: pip install 'vslog[sim]'\n"
    assert out.stdout == "" and not (tmp_path / "r").exists()
