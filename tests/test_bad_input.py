"""Bad input is refused by the object that owns the value, and the CLI says so in one line naming
the option or key, exit 2, before any output exists (issue 11 item 9, issue 12 item 5)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from vslog import defaults
from vslog.cli import main
from vslog.cli.check_cmd import MAX_REPORT_JSON_BYTES
from vslog.errors import InvalidValue
from vslog.tomlfile import MAX_TEXT_BYTES

from .conftest import SUBPROCESS_TIMEOUT_S, one_line_exit_2, vslog

NESTED_TOML = "a = " + "[" * 100_000 + "]" * 100_000 + "\n"


def run_in_process(capsys, *argv: str) -> tuple[int, list[str], str]:
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.err.strip().splitlines(), out.out


def assert_refused(capsys, tmp_path: Path, argv: list[str], message: str) -> None:
    out_dir = tmp_path / "out"
    code, err, stdout = run_in_process(capsys, "run", "--backend", "kinematic", "--no-progress",
                                       "--out", str(out_dir), *argv)
    assert code == 2, (err, stdout)
    assert len(err) == 1 and message in err[0], err
    assert stdout == "" and not out_dir.exists()


@pytest.mark.parametrize("argv, message", [
    (["--seed", "-1"], "--seed must be >= 0, got -1"),
    (["--seed", str(2**32)], "--seed must be in 0..4294967295"),
    (["--lambda", "1e308"], "--lambda must be a finite number in (0, 1000], got 1e+308"),
    (["--gamma", "1e308"], "--gamma must be a finite number in [-1000, 1000], got 1e+308"),
    (["--gamma=-inf"], "--gamma must be a finite number in [-1000, 1000], got -inf"),
    (["--feature-noise", "nan"], "--feature-noise must be a finite number >= 0 (px), got nan"),
    (["--feature-noise", "inf"], "--feature-noise must be a finite number >= 0 (px), got inf"),
    (["--feature-noise=-1"], "--feature-noise must be a finite number >= 0 (px), got -1.0"),
    (["--positioning-steps", str(10**12)], f"must be at most {defaults.MAX_STEPS:_}"),
    (["--secondary-steps", str(defaults.MAX_STEPS)], "the step count (--positioning-steps + --secondary-steps)"),
    (["--positioning-steps", "0", "--secondary-steps", "0"], "a run needs at least one step"),
])
def test_bad_run_options(capsys, tmp_path, argv, message):
    assert_refused(capsys, tmp_path, argv, message)


@pytest.mark.parametrize("content, message", [
    (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe", "not a UTF-8 text file (byte 0"),
    ("name = 'caf\u00e9'\n".encode("latin-1"), "not a UTF-8 text file (byte 11"),
    (b"\x00\x01\x02\x03", "not valid TOML"),
    (NESTED_TOML.encode(), "not valid TOML (arrays or tables nested too deeply)"),
    (b"[nominal]\nwidth = inf\n", "nominal.width must be a whole number of pixels in 1..16384, got inf"),
    (b"[nominal]\nwidth = 1e12\n", "nominal.width must be a whole number of pixels in 1..16384, got 1000000000000.0"),
    (b"[nominal]\nheight = 0\n", "nominal.height must be a whole number of pixels in 1..16384, got 0"),
    (b"", "no key at all (an empty scenario)"),
    (b"# a comment, nothing else\n\n", "no key at all (an empty scenario)"),
    (b"[true.rigth]\nfocal_px = [300.0, 450.0]\n",
     "unknown key(s) ['rigth'] in [true]; the known ones are left, right"),
    (b"[start]\nobject = [0, 0, 1]\n", "unknown key(s) ['object'] in [start]; the known ones are object_in_e_m"),
    (b"[nomnal]\nfu = 1\n", "unknown key(s) ['nomnal']; the known ones are name, description, nominal, true, start"),
    (b"[true.left]\nfocal = [1, 2]\n",
     "in [true.left]; the known ones are position_offset_m, rotation_offset_deg, focal_px"),
])
def test_bad_calibration_files(capsys, tmp_path, content, message):
    path = tmp_path / "cal.toml"
    path.write_bytes(content)
    assert_refused(capsys, tmp_path, ["--calibration", str(path)], message)


def test_a_calibration_directory_is_bad_input(capsys, tmp_path):
    assert_refused(capsys, tmp_path, ["--calibration", str(tmp_path)], "is a directory")


@pytest.mark.parametrize("rules, message", [
    ('[[rule]]\nkey = "rank.L_st.max"\nop = ["=="]\nvalue = 3\n', "'op' must be one of < <= == >= >, got ['==']"),
    ('[[rule]]\nkey = "rank.L_st.max"\nop = {a = 1}\nvalue = 3\n', "'op' must be one of"),
    (NESTED_TOML, "not valid TOML (arrays or tables nested too deeply)"),
])
def test_bad_rules_files(capsys, tmp_path, rules, message):
    path = tmp_path / "rules.toml"
    path.write_text(rules)
    report = tmp_path / "r.json"
    report.write_text('{"law": "real_stereo"}')
    code, err, stdout = run_in_process(capsys, "check", str(report), "--rules", str(path))
    assert code == 2 and len(err) == 1 and message in err[0] and str(path) in err[0], err
    assert stdout == ""


def test_a_rules_file_that_is_not_utf8(capsys, tmp_path):
    path = tmp_path / "rules.toml"
    path.write_bytes(b"\xff\xfe[[rule]]")
    code, err, _ = run_in_process(capsys, "check", str(tmp_path / "r.json"), "--rules", str(path))
    assert code == 2 and len(err) == 1 and "not a UTF-8 text file" in err[0], err


def test_a_report_json_nested_100000_deep(capsys, tmp_path):
    path = tmp_path / "deep.json"
    path.write_text("[" * 100_000 + "]" * 100_000)
    junit = tmp_path / "out.xml"
    code, err, stdout = run_in_process(capsys, "check", str(path), "--junit", str(junit))
    assert code == 2 and err == [f"vslog check: {path}: not a report JSON (nested too deeply)"], err
    assert stdout == "" and not junit.exists()


def test_a_tolerance_file_nested_too_deeply(capsys, tmp_path):
    path = tmp_path / "tol.toml"
    path.write_text(NESTED_TOML)
    code, err, _ = run_in_process(capsys, "compare", "a.mcap", "b.mcap", "--tolerances", str(path))
    assert code == 2 and len(err) == 1 and "nested too deeply" in err[0] and str(path) in err[0], err


def test_bench_steps_beyond_the_maximum(capsys):
    code, err, stdout = run_in_process(capsys, "bench", "--backend", "kinematic", "--steps", str(10**12))
    assert code == 2 and len(err) == 1 and f"--steps must be at most {defaults.MAX_STEPS:_}" in err[0], err
    assert stdout == ""


def test_the_owners_raise_invalid_value_naming_the_field():
    """The config and the law check their own values (the CLI only renames them)."""
    from vslog.control import make_law
    from vslog.model import StereoRig
    from vslog_sim.experiment import ExperimentConfig
    from vslog_sim.kinematic import check_feature_noise

    for kwargs, name in (({"seed": -1}, "seed"), ({"lam": 1e308}, "lam"), ({"gamma": float("nan")}, "gamma"),
                         ({"positioning_steps": 10**12}, "steps"), ({"secondary_steps": 1.5}, "secondary_steps"),
                         ({"law": "mono"}, "law"), ({"interaction": "sideways"}, "interaction")):
        with pytest.raises(InvalidValue) as exc:
            ExperimentConfig(**kwargs)
        assert exc.value.name == name, kwargs
    with pytest.raises(InvalidValue, match="lam must be"):
        make_law("real_stereo", StereoRig(), defaults.S_STAR_PX, lam=2000.0)
    with pytest.raises(InvalidValue, match="feature_noise_px must be"):
        check_feature_noise(float("inf"))
    ExperimentConfig(seed=2**32 - 1, lam=1000.0, gamma=-1000.0)  # the bounds themselves are fine


def test_the_largest_gain_runs_without_a_traceback(tmp_path):
    """lambda = 1000 (the documented maximum) is absurd but finite: the run ends cleanly (the
    features leave the image, the run stops early: exit 1) and leaves a readable log."""
    out = subprocess.run([sys.executable, "-m", "vslog", "run", "--backend", "kinematic", "--law", "real_stereo",
                          "--lambda", "1000", "--positioning-steps", "60", "--secondary-steps", "0",
                          "--out", str(tmp_path)], capture_output=True, text=True, timeout=SUBPROCESS_TIMEOUT_S)
    assert out.returncode in (0, 1) and "Traceback" not in out.stderr, out.stderr
    info = subprocess.run([sys.executable, "-m", "vslog", "info", str(tmp_path / "real_stereo.mcap")],
                          capture_output=True, text=True, timeout=SUBPROCESS_TIMEOUT_S)
    assert info.returncode == 0, info.stderr


def test_bad_seed_through_a_real_subprocess(tmp_path):
    out = subprocess.run([sys.executable, "-m", "vslog", "run", "--backend", "kinematic", "--seed", "-1",
                          "--out", str(tmp_path / "o")], capture_output=True, text=True, timeout=SUBPROCESS_TIMEOUT_S)
    assert out.returncode == 2 and out.stderr == "vslog run: --seed must be >= 0, got -1\n"
    assert not (tmp_path / "o").exists()


# -- inputs that are not regular files (issue 22 item 4): one line, exit 2, no hang, no read until
# memory runs out. Real subprocesses with a timeout: a hang fails the test instead of blocking it.
NOT_FILE_MESSAGE = {"fifo": "a FIFO (named pipe), not a regular file",
                    "device": "a character device, not a regular file",
                    "too-large": "more than 1 MiB, the most vslog reads of such a file"}


def _not_a_file(path: Path, kind: str, max_bytes: int = MAX_TEXT_BYTES) -> Path:
    """``path`` made a FIFO, a link to ``/dev/zero`` (the name keeps its suffix) or a regular
    file one byte over ``max_bytes`` (sparse: nothing is written)."""
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "device":
        path.symlink_to("/dev/zero")
    else:
        with open(path, "wb") as f:
            f.truncate(max_bytes + 1)
    return path


#: the FIFO (a hang) for every reader in the default run, the other kinds with the slow tests
KINDS = ["fifo", pytest.param("device", marks=pytest.mark.slow), pytest.param("too-large", marks=pytest.mark.slow)]


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("argv, what", [
    (["check", "RUN.mcap", "--rules", "{}"], "rules file"),
    (["compare", "A.mcap", "B.mcap", "--tolerances", "{}"], "tolerance file"),
    (["import", "BAG", "--topics", "{}", "--out", "OUT"], "topics file"),
    (["sweep", "{}", "--out", "OUT"], "sweep file"),
    (["run", "--backend", "kinematic", "--calibration", "{}", "--out", "OUT"], "calibration"),
    (["run", "--backend", "kinematic", "--target", "{}", "--out", "OUT"], "target"),
], ids=["rules", "tolerances", "topics", "sweep", "calibration", "target"])
def test_a_toml_input_that_is_not_a_regular_file(tmp_path: Path, argv: list[str], what: str, kind: str) -> None:
    path = _not_a_file(tmp_path / "input.toml", kind)
    r = vslog(*[str(path) if a == "{}" else str(tmp_path / a) if a.isupper() or "." in a else a for a in argv],
              timeout=SUBPROCESS_TIMEOUT_S)
    one_line_exit_2(r, f"{what} {path}: {NOT_FILE_MESSAGE[kind]}", stdout_empty=True)
    assert not (tmp_path / "OUT").exists()


@pytest.mark.parametrize("kind", KINDS)
def test_a_report_json_that_is_not_a_regular_file(tmp_path: Path, kind: str) -> None:
    path = _not_a_file(tmp_path / "report.json", kind, MAX_REPORT_JSON_BYTES)
    message = NOT_FILE_MESSAGE[kind].replace("1 MiB", "64 MiB")
    one_line_exit_2(vslog("check", path, timeout=SUBPROCESS_TIMEOUT_S), f"report JSON {path}: {message}",
                    stdout_empty=True)


@pytest.mark.parametrize("kind", KINDS[:2])
@pytest.mark.parametrize("argv", [["info", "{}"], ["report", "{}"], ["check", "{}"], ["compare", "{}", "{}"],
                                  ["view", "{}", "--save", "OUT.rrd"], ["export", "{}", "--csv", "OUT.csv"],
                                  ["import", "{}", "--topics", "T.toml", "--out", "OUT"]],
                         ids=["info", "report", "check", "compare", "view", "export", "import"])
def test_a_run_log_or_bag_that_is_not_a_regular_file(tmp_path: Path, argv: list[str], kind: str) -> None:
    """The FIFO hung ``info``: every reader of logs and bags refuses it before opening it."""
    path = _not_a_file(tmp_path / "run.mcap", kind)
    (tmp_path / "T.toml").write_text('[left]\nimage = "/l"\ncamera_info = "/li"\n[right]\nimage = "/r"\n'
                                     'camera_info = "/ri"\n[robot]\ntwist = "/t"\n[experiment]\nlaw = "real_stereo"\n'
                                     's_star = [40.0, 0.0, -40.0, 0.0]\npositioning_s = 1.0\n')
    r = vslog(*[str(path) if a == "{}" else str(tmp_path / a) if a.isupper() or "." in a else a for a in argv],
              timeout=SUBPROCESS_TIMEOUT_S)
    what = "a FIFO (named pipe)" if kind == "fifo" else "a character device"
    one_line_exit_2(r, f"{what}, not a bag" if argv[0] == "import" else "not a regular file")
    assert not list(tmp_path.glob("OUT*"))


def test_empty_paths_are_refused_by_the_option(capsys) -> None:
    """``Path("")`` is the current directory: ``report ""`` and ``export --ros2 ""`` raised, and
    ``import --out ""`` wrote into the current directory."""
    for argv, option in ((["report", ""], "RUN"), (["export", "r.mcap", "--ros2", ""], "--ros2"),
                         (["export", "r.mcap", "--parquet", ""], "--parquet"), (["export", "", "--csv", "x"], "RUN"),
                         (["import", "b", "--topics", "t", "--out", ""], "--out"), (["info", ""], "RUN.mcap"),
                         (["compare", "a", "b", "--tolerances", ""], "--tolerances")):
        with pytest.raises(SystemExit) as exit_:
            main(argv)
        err = capsys.readouterr().err.strip().splitlines()
        assert exit_.value.code == 2 and len(err) == 1, (argv, err)
        assert f"argument {option}" in err[0] and "an empty path" in err[0], (argv, err)


@pytest.mark.parametrize("port", ["-1", "0", "65535", "70000", "http"])
def test_view_serve_takes_only_a_port_pair(capsys, port: str) -> None:
    """-1 was the option's internal "no PORT given": ``--serve -1`` served on the default ports."""
    with pytest.raises(SystemExit) as exit_:
        main(["view", "run.mcap", "--serve", port])
    err = capsys.readouterr().err.strip().splitlines()
    assert exit_.value.code == 2 and len(err) == 1 and "argument --serve" in err[0], err
