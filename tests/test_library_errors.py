"""The library speaks Python, the command line speaks options: no error raised outside
``vslog/cli/`` names a command-line option (``--force``, ``--tol``): it names the parameter
(:class:`vslog.errors.InvalidValue`) or says ``force=True``, and the CLI translates
(``vslog/cli/_errors.py``)."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LIBRARY = [p for d in ("vslog", "sim/vslog_sim", "analysis/vslog_analysis") for p in sorted((ROOT / d).rglob("*.py"))
           if "cli" not in p.relative_to(ROOT).parts and "proto" not in p.parts]
OPTION = re.compile(r"(?<![\w-])--[a-z][a-z-]+")


def _texts(node: ast.AST) -> list[str]:
    """The string constants of an expression (f-strings' literal parts included)."""
    return [n.value for n in ast.walk(node) if isinstance(n, ast.Constant) and isinstance(n.value, str)]


def options_in_raises(path: Path) -> list[str]:
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Raise) and node.exc is not None:
            for text in _texts(node.exc):
                out += [f"{path.relative_to(ROOT)}:{node.lineno}: {m}" for m in OPTION.findall(text)]
    return out


def test_no_library_error_names_a_command_line_option() -> None:
    found = [hit for path in LIBRARY for hit in options_in_raises(path)]
    assert not found, "\n".join(found)


def test_the_check_finds_an_option_in_a_raise(tmp_path: Path) -> None:
    probe = ROOT / "vslog" / "_probe_for_test.py"
    probe.write_text('def f(x):\n    raise ValueError(f"{x} exists (use --force)")\n')
    try:
        assert options_in_raises(probe) == ["vslog/_probe_for_test.py:2: --force"]
    finally:
        probe.unlink()


def test_the_command_line_names_the_option(tmp_path: Path) -> None:
    """What the library says with ``force=True`` and a parameter's name, the CLI says with the option."""
    from .conftest import one_line_exit_2, vslog

    table = tmp_path / "t.parquet"
    table.write_bytes(b"keep")
    run = Path(__file__).parent / "data" / "v1_real_stereo.mcap"
    one_line_exit_2(vslog("export", run, "--parquet", table), f"{table} exists; not overwriting it (use --force)")
    one_line_exit_2(vslog("compare", run, run, "--tol", "v_cmd=x"), "--tol 'v_cmd=x': ABS and REL must be")
