"""The layers of docs/architecture.md hold: the light packages import with the heavy optional ones
made unimportable, and nothing in ``vslog/`` but the CLI imports ``vslog_sim`` or
``vslog_analysis`` at module level."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: A meta-path finder that makes the named top-level packages unimportable in a fresh interpreter.
BLOCKER = """
import importlib.abc, json, sys
BLOCKED = set(json.loads(sys.argv[1]))
class Blocker(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ImportError(f"blocked by the layering test: {name}")
        return None
sys.meta_path.insert(0, Blocker())
import importlib
for module in json.loads(sys.argv[2]):
    importlib.import_module(module)
print(json.dumps(sorted(m for m in BLOCKED if m in sys.modules)))
"""

HEAVY = ["robosuite", "mujoco", "rerun", "matplotlib", "ray", "pandas"]


def _import_with_blocked(modules: list[str], blocked: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", BLOCKER, json.dumps(blocked), json.dumps(modules)],
                          capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("modules, blocked", [
    # the model, the laws, the log reader and writer, the records, the rules: numpy and the MCAP stack only
    (["vslog.model", "vslog.control", "vslog.log", "vslog.step", "vslog.sink", "vslog.scenario",
      "vslog.defaults", "vslog.errors", "vslog.checks", "vslog.json_numbers", "vslog.tomlfile"], HEAVY),
    # the experiment loop and the kinematic backend: no simulator, no viewer
    (["vslog_sim.experiment", "vslog_sim.kinematic", "vslog_sim.backend"], HEAVY),
    # the analysis: matplotlib only when a figure is drawn
    (["vslog_analysis", "vslog_analysis.render"], HEAVY),
    # the sweep's local workers start in vslog_sim.sweep_pool: never Ray, nor anything else heavy
    (["vslog_sim.sweep_pool"], HEAVY),
    # the command line: every command's arguments, with nothing heavy
    (["vslog.cli", "vslog.cli.run_cmd", "vslog.cli.view_cmd", "vslog.cli.bench_cmd", "vslog.viewer"], HEAVY),
])
def test_light_layers_import_without_the_heavy_packages(modules, blocked):
    out = _import_with_blocked(modules, blocked)
    assert out.returncode == 0, out.stderr.strip().splitlines()[-1]
    assert json.loads(out.stdout) == []


def test_the_blocker_does_block():
    """The test above can fail: importing the robosuite backend with robosuite blocked fails."""
    out = _import_with_blocked(["vslog_sim.robosuite.backend"], ["robosuite", "mujoco"])
    assert out.returncode != 0 and "blocked by the layering test" in out.stderr


def _package_of(path: Path) -> list[str]:
    rel = path.relative_to(ROOT)
    parts = list(rel.parts[1:] if rel.parts[0] in ("sim", "analysis") else rel.parts)
    return parts[:-1]  # the package holding the module (for __init__.py: the package itself)


def _module_level_imports(path: Path) -> list[str]:
    """Absolute names of the modules imported when ``path`` is imported: top-level statements
    (also inside a top-level ``try`` or ``if``, but not under ``if TYPE_CHECKING``), not inside
    functions or classes; relative imports resolved."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found: list[str] = []
    package = _package_of(path)

    def visit(body: list[ast.stmt]) -> None:
        for node in body:
            if isinstance(node, ast.Import):
                found.extend(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = package[:len(package) - node.level + 1] if node.level else []
                if node.module:
                    found.append(".".join([*base, node.module]))
                else:  # from .. import defaults
                    found.extend(".".join([*base, a.name]) for a in node.names)
            elif isinstance(node, ast.If):
                if not (isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING"):
                    visit(node.body)
                visit(node.orelse)
            elif isinstance(node, ast.Try):
                visit(node.body)
                for h in node.handlers:
                    visit(h.body)
                visit(node.orelse)
                visit(node.finalbody)

    visit(tree.body)
    return found


def test_the_vslog_package_does_not_import_sim_or_analysis_at_module_level():
    offenders = []
    for path in sorted((ROOT / "vslog").rglob("*.py")):
        if path.relative_to(ROOT / "vslog").parts[0] == "cli":
            continue
        for module in _module_level_imports(path):
            if module.split(".")[0] in ("vslog_sim", "vslog_analysis"):
                offenders.append(f"{path.relative_to(ROOT)}: {module}")
    assert offenders == []


#: What the bottom layers may import (besides the standard library), docs/architecture.md.
BOTTOM_LAYERS = {
    "model": ("numpy", "vslog.model"),
    "control": ("numpy", "vslog.model", "vslog.control", "vslog.defaults", "vslog.errors"),
}


def _allowed(module: str, prefixes: tuple[str, ...]) -> bool:
    return module.split(".")[0] in sys.stdlib_module_names or any(
        module == p or module.startswith(p + ".") for p in prefixes)


def test_the_model_and_the_laws_import_nothing_above_them():
    bad = []
    for pkg, ok in BOTTOM_LAYERS.items():
        for path in sorted((ROOT / "vslog" / pkg).rglob("*.py")):
            bad += [f"{path.relative_to(ROOT)}: {m}" for m in _module_level_imports(path) if not _allowed(m, ok)]
    assert bad == []


def test_the_module_level_scan_sees_imports():
    """The scans above can fail: they find (and resolve) the imports of modules that have them."""
    found = _module_level_imports(ROOT / "sim" / "vslog_sim" / "experiment.py")
    assert {"vslog.control", "numpy", "vslog_sim.backend"} <= set(found)
    law = _module_level_imports(ROOT / "vslog" / "control" / "law.py")
    assert {"vslog.defaults", "vslog.model", "vslog.model._validate"} <= set(law)
    assert not _allowed("vslog.log", BOTTOM_LAYERS["control"]) and _allowed("math", BOTTOM_LAYERS["model"])


def _all_imports(path: Path) -> list[str]:
    """Every module ``path`` imports, at module level or inside functions (relative ones resolved)."""
    package = _package_of(path)
    found: list[str] = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found.extend(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = package[:len(package) - node.level + 1] if node.level else []
            found.extend([".".join([*base, node.module])] if node.module else
                         [".".join([*base, a.name]) for a in node.names])
    return found


def test_commands_never_import_each_other():
    """What two commands share lives in a ``vslog/cli/_*.py`` module (docs/architecture.md)."""
    commands = {p.stem for p in (ROOT / "vslog" / "cli").glob("*_cmd.py")}
    assert {"run_cmd", "bench_cmd"} <= commands
    bad = [f"{p.relative_to(ROOT)}: {m}" for p in sorted((ROOT / "vslog" / "cli").glob("*.py"))
           for m in _all_imports(p) if m.startswith("vslog.cli.") and m.rpartition(".")[2] in commands - {p.stem}]
    assert bad == []
