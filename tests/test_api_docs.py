"""The Python of docs/python-api.md and docs/laws.md runs as written and prints what the documents
say; the top-level API is what they list, and ``import vslog`` stays light."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

import vslog

ROOT = Path(__file__).resolve().parents[1]


def _python(doc: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", (ROOT / "docs" / doc).read_text(), re.S)


def test_the_top_level_names_import_and_are_documented():
    names = set(vslog.__all__) - {"__version__"}
    assert names == set(vslog._EXPORTS)
    doc = (ROOT / "docs" / "python-api.md").read_text()
    for name in names:
        assert getattr(vslog, name) is not None
        assert re.search(rf"\b{name}\b", doc), f"docs/python-api.md does not mention {name}"
    import vslog_sim

    assert {"ExperimentConfig", "run_experiment", "Backend", "KinematicBackend"} <= set(vslog_sim.__all__)
    for pkg in ("vslog", "sim/vslog_sim", "analysis/vslog_analysis"):
        assert (ROOT / pkg / "py.typed").is_file()


def test_import_vslog_loads_nothing_else():
    out = subprocess.run([sys.executable, "-c", "import sys, vslog; print(sorted(m for m in sys.modules "
                          "if m.split('.')[0] in ('vslog', 'numpy', 'vslog_sim', 'vslog_analysis')))"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and json.loads(out.stdout.replace("'", '"')) == ["vslog"], out


def test_the_simulated_run_example(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    exec(compile(_python("python-api.md")[0], "docs/python-api.md", "exec"), {})
    roll, rank = capsys.readouterr().out.splitlines()
    assert float(roll) > 0.01  # stacked mono's persistent roll
    assert "'min': 4, 'max': 4" in rank


def test_the_own_loop_example_logs_a_run_every_command_reads(tmp_path, monkeypatch):
    from vslog_analysis import analyze

    monkeypatch.chdir(tmp_path)
    exec(compile(_python("python-api.md")[1], "docs/python-api.md", "exec"), {"__name__": "__main__"})
    a = analyze(tmp_path / "own" / "real_stereo.mcap")
    assert a.agreement.ok and a.agreement.steps_compared == 300, a.agreement.summary_line()
    assert "law_source" not in a.json  # real_stereo: rebuilt from the paper
    assert a.json["phases"]["positioning"]["final_error_norm_px"] < 1.0  # from 36 px, exp(-5) after 5 s
    assert a.json["phases"]["secondary"]["roll_rate_rad_s_rms"] < 1e-12
    assert a.json["not_available"]["phases.positioning.measured_roll_rate_rad_s_last_100"] == \
        "no measured twist in the log"


def test_the_laws_python_example(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    law, example = _python("laws.md")
    (tmp_path / "feature_stereo.py").write_text(law)
    exec(compile(example, "docs/laws.md", "exec"), {})
    spec, err = capsys.readouterr().out.split(" ", 1)
    assert spec == "feature_stereo:FeatureStereoLaw"
    assert json.loads(err)[1] == pytest.approx(3.97, abs=0.01)  # rough's persistent vertical error, px
