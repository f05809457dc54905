"""What a newcomer meets at the command line: a closed pipe, no command, output off a terminal,
help texts, JUnit names, output paths (real subprocesses where the terminal or pipe matters)."""

from __future__ import annotations

import json
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from vslog.cli import build_parser, main
from vslog.errors import BadInput
from vslog.log.synthetic import synthetic_metadata, write_synthetic_log

from .conftest import SUBPROCESS_TIMEOUT_S
from .conftest import one_line_exit_2 as _one_line_exit_2
from .conftest import vslog as _vslog


def vslog(*args, cwd=None):
    return _vslog(*args, cwd=cwd, columns=None)  # rich's own width off a terminal


def one_line_exit_2(out, message):
    _one_line_exit_2(out, message, stdout_empty=True)


@pytest.fixture(scope="module")
def run_path(tmp_path_factory) -> Path:
    """A short log in a directory whose path is longer than the 80 columns rich assumes off a terminal."""
    d = tmp_path_factory.mktemp("polish") / ("a_directory_name_long_enough_to_pass_eighty_columns_" * 2)
    path = d / "stacked_mono.mcap"
    meta = synthetic_metadata(law="stacked_mono")
    meta["backend"] = {"name": "kinematic", "dt": 1 / 30, "feature_noise_px": 0.0}
    return write_synthetic_log(path, 20, metadata=meta, law="real_stereo")


def test_a_closed_pipe_is_quiet(run_path: Path) -> None:
    # many copies: more JSON than a pipe buffers, so the writer really meets the closed pipe
    args = " ".join([str(run_path)] * 200)
    assert len(json.dumps(main_json(run_path))) * 200 > 1 << 17
    out = subprocess.run(["bash", "-c", f"set -o pipefail; {sys.executable} -m vslog info --json {args} | head -n 2"],
                         capture_output=True, text=True, timeout=SUBPROCESS_TIMEOUT_S)
    assert out.stdout.splitlines() == ["[", "  {"]
    assert "Traceback" not in out.stderr and "BrokenPipe" not in out.stderr, out.stderr
    assert out.stderr == ""
    assert out.returncode == 141  # 128 + SIGPIPE, as a shell reports it


def main_json(path: Path) -> dict:
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["info", "--json", str(path)]) == 0
    return json.loads(buf.getvalue())


def test_no_command_prints_help_on_stderr_and_says_a_command_is_needed() -> None:
    out = vslog()
    assert out.returncode == 2 and out.stdout == ""
    assert out.stderr.startswith("usage: vslog")
    assert out.stderr.strip().splitlines()[-1] == (
        "vslog: error: a command is needed (see the list above; vslog COMMAND --help)")


def test_an_unknown_command_names_the_program_once() -> None:
    out = vslog("bogus")
    assert out.returncode == 2 and out.stderr.startswith("vslog: error: argument COMMAND: invalid choice: 'bogus'")


def test_info_off_a_terminal_cuts_nothing(run_path: Path) -> None:
    out = vslog("info", run_path)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0].startswith(str(run_path) + "  ")  # the whole path, on one line
    assert all(line == line.rstrip() for line in lines), "lines padded to the console width"
    fields = {line.split()[0]: line.split(None, 1)[1] for line in lines[2:] if line and line[0].isalpha()}
    assert fields["backend"] == "kinematic (dt=0.0333333, feature_noise_px=0)"
    cfg = json.loads(json.dumps(synthetic_metadata()["config"]))
    assert fields["config"].count("=") >= len(cfg) and "..." not in fields["config"]
    for key in cfg:
        assert f"{key}=" in fields["config"]


def test_every_option_of_every_command_has_help() -> None:
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    for name, p in sub.choices.items():
        for action in p._actions:
            assert action.help, f"vslog {name} {'/'.join(action.option_strings) or action.dest}: no help"


def test_view_help_names_both_ports_plainly() -> None:
    out = vslog("view", "--help")
    text = " ".join(out.stdout.split())
    assert "9090 (the page) and 9876 (the data stream, gRPC); with PORT, PORT and PORT+1" in text


def test_check_help_names_the_shipped_rules() -> None:
    out = vslog("check", "--help")
    assert "vslog/data/rules/paper.toml" in "".join(out.stdout.split())
    from vslog.data.rules import __file__ as rules_init

    assert (Path(rules_init).parent / "paper.toml").is_file()


def test_junit_classnames_do_not_repeat_the_law(tmp_path: Path) -> None:
    from vslog.checks.junit import RunVerdicts, junit_xml
    from vslog.checks.rules import evaluate, load_rules

    from .test_check_rules import REPORT

    results = evaluate(load_rules(None), REPORT, "stacked_mono")
    doc = junit_xml([RunVerdicts("runs/stacked_mono.mcap", "stacked_mono", results),
                     RunVerdicts("runs/seed_7.mcap", "stacked_mono", results)])
    names = [{c.get("classname") for c in s.iter("testcase")} for s in ET.fromstring(doc).iter("testsuite")]
    assert names == [{"vslog.check.stacked_mono"}, {"vslog.check.seed_7_stacked_mono"}]


def test_report_json_with_an_existing_out_fails_before_printing(run_path: Path, tmp_path: Path) -> None:
    out_dir = tmp_path / "rep"
    out_dir.mkdir()
    (out_dir / "report.json").write_text("{}")
    out = vslog("report", run_path, "--json", "--out", out_dir)
    one_line_exit_2(out, "already holds a report")
    assert (out_dir / "report.json").read_text() == "{}"


@pytest.mark.parametrize("args", [
    ["run", "--backend", "kinematic", "--out", ""],
    ["report", "RUN", "--out", ""],
    ["view", "RUN", "--save", ""],
    ["check", "RUN", "--junit", ""],
])
def test_an_empty_output_path_is_bad_input(args, run_path: Path, tmp_path: Path) -> None:
    out = vslog(*[str(run_path) if a == "RUN" else a for a in args], cwd=tmp_path)
    one_line_exit_2(out, "an empty path")
    assert list(tmp_path.iterdir()) == []  # nothing written into the current directory


def test_rerun_save_takes_an_rrd_file_or_a_directory(tmp_path: Path) -> None:
    from vslog.cli._rerun_option import parse_rerun

    laws = ["stacked_mono", "real_stereo"]
    for bad in ("x.txt", str(tmp_path / "notes.md")):
        with pytest.raises(BadInput, match="neither FILE.rrd nor a directory"):
            parse_rerun(["save", bad], tmp_path, laws)
    (tmp_path / "plain").write_text("a file without a suffix")
    with pytest.raises(BadInput, match="neither FILE.rrd nor a directory"):
        parse_rerun(["save", str(tmp_path / "plain")], tmp_path, laws)
    (tmp_path / "runs.v2").mkdir()  # an existing directory may have a dot in its name
    _, paths, _ = parse_rerun(["save", str(tmp_path / "runs.v2")], tmp_path, laws)
    assert paths == {law: tmp_path / "runs.v2" / f"{law}.rrd" for law in laws}
    _, paths, _ = parse_rerun(["save", "live"], tmp_path, laws)  # a new directory, created by the run
    assert paths == {law: Path("live") / f"{law}.rrd" for law in laws}
    _, paths, _ = parse_rerun(["save", "one.rrd"], tmp_path, ["real_stereo"])
    assert paths == {"real_stereo": Path("one.rrd")}


def test_run_with_rerun_save_to_a_text_file_creates_nothing(tmp_path: Path) -> None:
    out = vslog("run", "--backend", "kinematic", "--out", "runs", "--rerun", "save", "x.txt", cwd=tmp_path)
    one_line_exit_2(out, "--rerun save x.txt: neither FILE.rrd nor a directory")
    assert list(tmp_path.iterdir()) == []


def test_several_existing_runs_already_exist(tmp_path: Path) -> None:
    for law in ("stacked_mono", "real_stereo"):
        (tmp_path / f"{law}.mcap").write_bytes(b"precious")
    out = vslog("run", "--backend", "kinematic", "--out", tmp_path)
    both = f"{tmp_path / 'stacked_mono.mcap'}, {tmp_path / 'real_stereo.mcap'}"
    one_line_exit_2(out, f"{both} already exist (use --force")
    assert {p.read_bytes() for p in tmp_path.iterdir()} == {b"precious"}
