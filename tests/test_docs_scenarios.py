"""docs/scenarios.md stays true: its example scenario loads, its example backend runs and writes a
log the reader accepts, and its key table lists every key the parser knows."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

from vslog import scenario as sc
from vslog.log import read_run

from .conftest import SUBPROCESS_TIMEOUT_S

DOC = (Path(__file__).resolve().parents[1] / "docs" / "scenarios.md").read_text(encoding="utf-8")


def _block(lang: str, index: int | None = None) -> str:
    blocks = re.findall(rf"```{lang}\n(.*?)```", DOC, re.S)
    if index is None:
        (block,) = blocks
        return block
    return blocks[index]


def test_the_example_scenario_loads(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text(_block("toml", -1))
    s = sc.load_scenario(path)
    assert s.name == "mine" and s.true.left.fu == 315.0 and s.object_in_e[2] == 0.7
    assert s.true.left.e_T_c[2, 3] == 0.002 and s.true.right.fu == s.nominal.fu


def test_the_table_lists_every_key_the_parser_knows():
    table = DOC[DOC.index("## The format"):DOC.index("## Writing your own")]
    keys = [*sc.TOP_KEYS, *sc.NOMINAL_KEYS, *sc.CAMERA_KEYS, *sc.START_KEYS]
    missing = [k for k in keys if f"`{k}`" not in table and f"[{k}]" not in table]
    assert missing == []
    for side in sc.TRUE_KEYS:
        assert f"`[true.{side}]`" in table
    listed = table[table.index("### A list of cameras"):]
    assert [k for k in sc.LIST_CAMERA_KEYS if k != "true" and f"`{k}`" not in listed] == []
    assert "`[camera.true]`" in listed


def test_the_camera_list_example_loads(tmp_path):
    path = tmp_path / "three.toml"
    path.write_text(_block("toml", 0))
    s = sc.load_scenario(path)
    assert s.nominal.names == ("left", "right", "top") and s.true.cameras[1].e_T_c[1, 3] == 0.004
    assert s.nominal.cameras[0].fu == 300.0 and s.nominal.cameras[0].fv == 450.0


def test_the_example_backend_runs_and_logs(tmp_path):
    out = subprocess.run([sys.executable, "-c", _block("python")], cwd=tmp_path, capture_output=True, text=True,
                         timeout=SUBPROCESS_TIMEOUT_S)
    assert out.returncode == 0, out.stderr
    log = read_run(tmp_path / "runs_drift" / "real_stereo.mcap")
    assert log.metadata["backend"]["name"] == "drifting" and len(log.arrays["iteration"]) == 360
