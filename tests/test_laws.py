"""Plug-in laws (docs/laws.md): named every way the registry knows, run through the loop, logged
with their spec and source hash, reported with their own methods (or from the log when they
cannot be imported again), and refused in one line when they break the contract."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vslog import defaults
from vslog.control import LawFailed, probe_law, resolve_law
from vslog.control.registry import file_sha256, law_ref_of
from vslog.errors import InvalidValue
from vslog.log import McapSink, read_run
from vslog.scenario import load_scenario
from vslog_analysis import RunData, analyze
from vslog_sim import ExperimentConfig, KinematicBackend, run_experiment

from .conftest import one_line_exit_2, vslog, vslog_env

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "laws.md"


def doc_law_source() -> str:
    """The example law of docs/laws.md, as the reader saves it."""
    m = re.search(r"Save this as `feature_stereo.py`:\n\n```python\n(.*?)```", DOC.read_text(), re.S)
    assert m, "docs/laws.md lost its example law"
    return m.group(1)


@pytest.fixture(scope="module")
def law_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("laws") / "feature_stereo.py"
    path.write_text(doc_law_source())
    return path


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("rough")


def run(scenario, law=None, sinks=(), **config):
    return run_experiment(KinematicBackend(scenario), scenario, ExperimentConfig(**config), list(sinks), law=law)


def test_the_registry_resolves_every_form(law_file, monkeypatch):
    builtin = resolve_law("real_stereo")
    assert builtin.builtin and builtin.metadata() is None and builtin.spec == "real_stereo"
    assert resolve_law("vslog.control.law:StackedMonoLaw").spec == "stacked_mono"  # a built-in by import path
    ref = resolve_law(f"{law_file}:FeatureStereoLaw")
    assert (ref.name, ref.kind, ref.source, ref.sha256) == ("feature_stereo", "file", str(law_file.resolve()),
                                                            file_sha256(law_file))
    assert resolve_law(f"{law_file}:FeatureStereoLaw").cls is ref.cls  # imported once per content
    monkeypatch.syspath_prepend(str(law_file.parent))
    mod = resolve_law("feature_stereo:FeatureStereoLaw")
    assert mod.kind == "module" and mod.sha256 == ref.sha256
    assert mod.metadata()["spec"] == "feature_stereo:FeatureStereoLaw"
    assert law_ref_of(mod.cls).spec == "feature_stereo:FeatureStereoLaw"


@pytest.mark.parametrize("spec, message", [
    ("nosuch", "law nosuch: no such law (laws: real_stereo, stacked_mono"),
    ("nosuch_module:Law", "cannot import module 'nosuch_module' (ModuleNotFoundError"),
    ("tests.plugin_laws:Missing", "tests.plugin_laws has no 'Missing'"),
    ("tests.plugin_laws:NotALaw", "NotALaw is not a subclass of vslog.control.ServoLaw"),
    ("vslog.control.law:ServoLaw", "ServoLaw does not define compute_error_map, compute_jacobian"),
    ("/no/such/law.py:Law", "no such file '/no/such/law.py'"),
    (":Law", "write MODULE:CLASS or FILE.py:CLASS"),
])
def test_specs_that_name_no_law_say_why(spec, message):
    with pytest.raises(InvalidValue, match=re.escape(message)) as exc:
        resolve_law(spec)
    assert exc.value.name == "law"


def test_a_plugin_may_not_take_a_builtin_name(tmp_path):
    f = tmp_path / "impostor.py"
    f.write_text("from vslog.control import RealStereoLaw\nclass Impostor(RealStereoLaw):\n    name = 'real_stereo'\n")
    with pytest.raises(InvalidValue, match="'real_stereo' is a built-in law's name"):
        resolve_law(f"{f}:Impostor")


def test_the_contract_is_checked_at_s_star(scenario):
    from tests.plugin_laws import WrongShapeLaw

    law = WrongShapeLaw(scenario.nominal, defaults.S_STAR_PX)
    with pytest.raises(LawFailed, match=re.escape("wrong_shape: compute_jacobian's W must be mx6, got shape (4, 5) "
                                                  "(at the desired features s*)")):
        probe_law(law)


def test_the_doc_law_runs_and_commands_what_real_stereo_commands(law_file, scenario, tmp_path):
    """The remark under eq. 11: -lambda L_st*+ (s - s*) is real stereo's primary command, and
    ker L_st = ker L_3D: the feature-space law gives the same run, to rounding."""
    ref = resolve_law(f"{law_file}:FeatureStereoLaw")
    law = ref.cls(scenario.nominal, defaults.S_STAR_PX)
    with McapSink(tmp_path / "feature_stereo.mcap") as sink:
        mine = run(scenario, law, [sink])
    ours = run(scenario)  # the default config: real_stereo
    np.testing.assert_allclose(mine.array("v_cmd"), ours.array("v_cmd"), rtol=0, atol=1e-11)
    assert mine.config.law == ref.spec
    log = read_run(tmp_path / "feature_stereo.mcap")
    assert log.law == "feature_stereo" and log.metadata["law"] == "feature_stereo"
    assert log.metadata["law_plugin"] == ref.metadata() and log.metadata["config"]["law"] == ref.spec
    a = analyze(tmp_path / "feature_stereo.mcap")
    assert a.agreement.ok, a.agreement.summary_line()
    assert a.json["law_source"]["mode"] == "law" and a.json["law_source"]["sha256"] == ref.sha256
    assert any("the law's own compute_jacobian" in n for n in a.json["notes"])
    assert a.json["rank"]["W"] == {"min": 3, "max": 3}  # W = L_st: rank 3, its kernel eq. 6's
    b = analyze(RunData.from_result(ours))
    assert "law_source" not in b.json  # a built-in law's report is as it was
    for key in ("roll_rate_rad_s_last_100", "time_constant_s"):
        assert a.json["phases"]["positioning"][key] == pytest.approx(b.json["phases"]["positioning"][key], rel=1e-6)


@pytest.mark.parametrize("interaction", ["current", "mean"])
def test_a_plugin_at_the_current_features_is_reported_with_its_own_methods(law_file, scenario, interaction):
    law = resolve_law(f"{law_file}:FeatureStereoLaw").cls(scenario.nominal, defaults.S_STAR_PX,
                                                           interaction=interaction)
    a = analyze(RunData.from_result(run(scenario, law, positioning_steps=60, secondary_steps=30)))
    assert a.agreement.ok and a.agreement.steps_compared == 90, a.agreement.summary_line()
    assert a.json["law_source"]["mode"] == "law"


def test_a_changed_source_or_a_lost_spec_is_reported_from_the_log(law_file, scenario, tmp_path):
    f = tmp_path / "changing.py"
    f.write_text(law_file.read_text().replace('"feature_stereo"', '"changing"'))
    law = resolve_law(f"{f}:FeatureStereoLaw").cls(scenario.nominal, defaults.S_STAR_PX, interaction="current")
    with McapSink(tmp_path / "changing.mcap") as sink:
        run(scenario, law, [sink], positioning_steps=60, secondary_steps=30)
    before = analyze(tmp_path / "changing.mcap")
    assert before.json["law_source"]["mode"] == "law"
    f.write_text(f.read_text() + "\n# edited after the run\n")
    a = analyze(tmp_path / "changing.mcap")
    assert a.json["law_source"]["mode"] == "logged" and "changed since the run" in a.json["law_source"]["detail"]
    assert a.agreement.ok, a.agreement.summary_line()  # the command, recomputed from the logged W and e1
    assert {k for k, i in a.agreement.items.items() if not i.logged} == {"L", "W", "e1"}
    # L_st at the measured features of a miscalibrated rig: a small fourth singular value, rank 4
    assert a.json["rank"]["W"] == before.json["rank"]["W"] == {"min": 4, "max": 4}
    for name in ("positioning", "secondary"):
        for key, value in before.json["phases"][name].items():
            assert a.json["phases"][name][key] == (pytest.approx(value, rel=1e-9, abs=1e-12)
                                                   if isinstance(value, float) else value), key
    # a log without any record of how to import its law: the same, and the same numbers
    run_data = RunData.from_log(tmp_path / "changing.mcap")
    del run_data.metadata["law_plugin"]
    b = analyze(run_data)
    assert b.json["law_source"]["mode"] == "logged" and "no law_plugin record" in b.json["law_source"]["detail"]
    assert b.json["phases"] == a.json["phases"]


def test_the_analysis_of_a_builtin_run_does_not_import_the_controller(tmp_path):
    """The rebuild is independent of vslog.control (docs/architecture.md); a plug-in's needs it."""
    code = ("import sys\nfrom vslog.log import McapSink\nfrom vslog.scenario import load_scenario\n"
            "from vslog_sim import ExperimentConfig, KinematicBackend, run_experiment\n"
            "sc = load_scenario('rough')\n"
            f"with McapSink({str(tmp_path / 'r.mcap')!r}) as s:\n"
            "    run_experiment(KinematicBackend(sc), sc, ExperimentConfig(secondary_steps=30), [s])\n"
            "for m in [m for m in sys.modules if m.startswith('vslog.control')]:\n    del sys.modules[m]\n"
            "import vslog_analysis\n"
            f"vslog_analysis.analyze({str(tmp_path / 'r.mcap')!r})\n"
            "print(sorted(m for m in sys.modules if m.startswith('vslog.control')))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_a_law_failing_mid_run_stops_it_with_law_error(scenario, tmp_path):
    from tests.plugin_laws import TiredLaw

    TiredLaw.calls = 0
    law = TiredLaw(scenario.nominal, defaults.S_STAR_PX, interaction="current")
    with McapSink(tmp_path / "tired.mcap") as sink:
        result = run(scenario, law, [sink])
    assert result.stopped_reason == "law_error"
    # one evaluation per step at the current features: the 41st is iteration 40's
    assert result.summary["law_error"] == "tired at iteration 40: ArithmeticError: tired of servoing"
    log = read_run(tmp_path / "tired.mcap")
    assert log.n_steps == 40 and log.stopped_reason == "law_error" and log.completeness == "stopped_early"
    assert any("the law failed: tired at iteration 40" in e[2] for e in log.events)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_a_non_finite_twist_mid_run_stops_it_with_law_error(scenario, bad):
    """A law whose twist stops being finite (at its 11th command) ends the run there, the twist
    named in the error."""
    from tests.plugin_laws import DivergingLaw

    DivergingLaw.calls, DivergingLaw.bad = 0, bad
    result = run(scenario, DivergingLaw(scenario.nominal, defaults.S_STAR_PX))
    assert result.stopped_reason == "law_error"
    assert result.summary["law_error"] == (f"diverging at iteration 10: ValueError: the law commanded a non-finite "
                                           f"twist {[bad] * 6}")


def test_a_law_instance_must_be_a_law(scenario):
    with pytest.raises(InvalidValue, match="law must be a vslog.control.ServoLaw, got str"):
        run(scenario, "real_stereo")


def test_rules_apply_to_a_plugin_by_its_name():
    from vslog.checks.rules import evaluate, parse_rules

    rules = parse_rules('[[rule]]\nkey = "a"\nop = "<"\nvalue = 1\nlaw = "feature_stereo"\n')
    assert evaluate(rules, {"law": "feature_stereo", "a": 0.5})[0].status == "pass"
    assert evaluate(rules, {"law": "real_stereo", "a": 5})[0].status == "skip"


def test_a_sweep_names_plugins_with_paths_relative_to_it(tmp_path):
    from vslog.sweep import parse_sweep

    sweep = tmp_path / "mine.toml"
    text = '[run]\nlaw = "laws/x.py:X"\n\n[[grid]]\nkey = "run.gamma"\nvalues = [0.1, 0.2]\n'
    spec = parse_sweep(text, str(sweep))
    assert spec.law_specs() == [f"{(tmp_path / 'laws/x.py').resolve()}:X"]
    assert {r.law for r in spec.runs()} == {f"{(tmp_path / 'laws/x.py').resolve()}:X"}
    grid = parse_sweep('[[grid]]\nkey = "run.law"\nvalues = ["real_stereo", "m:L"]\n', str(sweep))
    assert grid.law_specs() == ["m:L", "real_stereo"]


# -- the command line --------------------------------------------------------------------------
@pytest.mark.parametrize("spec, args, message", [
    ("tests.plugin_laws:NotALaw", [], "--law tests.plugin_laws:NotALaw: NotALaw is not a subclass"),
    ("tests.plugin_laws:WrongShapeLaw", [], "--law wrong_shape: compute_jacobian's W must be mx6, got shape (4, 5)"),
    ("tests.plugin_laws:AwayFromGoalLaw", ["--interaction", "current"],
     "--law away_from_goal: raised RuntimeError: only knows the goal (at the first step)"),
])
def test_a_broken_law_is_one_line_and_nothing_is_written(tmp_path, spec, args, message):
    out = vslog("run", "--backend", "kinematic", "--law", spec, *args, "--out", tmp_path / "runs", "--no-progress",
                cwd=ROOT)
    one_line_exit_2(out, message)
    assert not list(tmp_path.rglob("*.mcap"))  # the run directory's lock file at most


@pytest.mark.slow
def test_cli_runs_a_mid_run_failure_to_exit_1(tmp_path):
    out = vslog("run", "--backend", "kinematic", "--law", "tests.plugin_laws:TiredLaw", "--interaction", "current",
                "--out", tmp_path, "--no-progress", cwd=ROOT)
    assert out.returncode == 1, out.stderr
    assert re.search(r"tired: stopped early: law_error \(tired at iteration \d+: ArithmeticError", out.stdout)
    log = read_run(tmp_path / "tired.mcap")
    assert log.stopped_reason == "law_error" and 0 < log.n_steps < 40


@pytest.mark.slow
def test_an_installed_plugin_runs_by_its_entry_point_name(law_file, tmp_path):
    """A distribution on the path with an entry point in the vslog.laws group."""
    site = tmp_path / "site"
    (site / "mylab").mkdir(parents=True)
    (site / "mylab" / "__init__.py").write_text("")
    (site / "mylab" / "laws.py").write_text(law_file.read_text())
    dist = site / "mylab-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: mylab\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[vslog.laws]\nmy_stereo = mylab.laws:FeatureStereoLaw\n")
    env = vslog_env(PYTHONPATH=str(site))
    out = vslog("run", "--backend", "kinematic", "--law", "my_stereo", "--secondary-steps", "30", "--out",
                tmp_path / "runs", "--no-progress", env=env)
    assert out.returncode == 0, out.stderr
    meta = read_run(tmp_path / "runs" / "feature_stereo.mcap").metadata["law_plugin"]
    assert (meta["kind"], meta["spec"], meta["class"]) == ("entry_point", "my_stereo", "mylab.laws.FeatureStereoLaw")
    out = vslog("report", tmp_path / "runs" / "feature_stereo.mcap", "--json", env=env)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["law_source"]["mode"] == "law"
    help_text = vslog("run", "--help", env=env).stdout
    assert "vslog.laws" in help_text
