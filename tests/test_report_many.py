"""The report of many runs (vslog report RUN... | DIR [--where EXPR]): one report, each figure
overlaid across the runs, labelled by what differs, the configurations and headline numbers;
what cannot be overlaid is left out and said; bad input in one line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from vslog.log.reader import read_metadata
from vslog.log.runs import configuration
from vslog_analysis import RunData, analyze, analyze_many
from vslog_analysis.overlay import left_out

from .conftest import one_line_exit_2, vslog
from .sweep_fixtures import TILT, make_sweep_dir, tilt_sweep

SWEEP = tilt_sweep((0.0, -0.25, -0.5, -1.0), 60, 30)


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory) -> Path:
    return make_sweep_dir(SWEEP, tmp_path_factory.mktemp("many") / "sweep", keep_logs=True)


@pytest.mark.slow
def test_a_sweeps_kept_logs_make_one_overlaid_report(sweep_dir, tmp_path):
    out = tmp_path / "rep"
    p = vslog("report", sweep_dir, "--where", "law == 'stacked_mono'", "--out", out)
    assert p.returncode == 0, p.stderr
    md = (out / "report.md").read_text()
    assert "## Runs" in md and "## Headline numbers" in md and "## Run stacked_mono" not in md
    # the law is the same: only the keys that differ
    assert f"labelled by what differs between the runs: `{TILT}`, `run.seed`." in md
    table = md[md.index("## Runs"):md.index("## Headline numbers")]
    rows = [line for line in table.splitlines() if line.startswith("| rotation_offset_deg[0]=")]
    # ordered by what differs (the tilt), not by file name
    assert [r.split("|")[1].strip() for r in rows] == [f"rotation_offset_deg[0]={t}" for t in ("-1", "-0.5", "-0.25",
                                                                                                 "0")]
    report = json.loads((out / "report.json").read_text())
    assert len(report) == 4 and all(r["law"] == "stacked_mono" for r in report)
    # each run's numbers are its own report's (the runs recomputed together give the same)
    for r in report:
        alone = analyze(r["source"]).json["phases"]["positioning"]
        for key in ("roll_rate_rad_s_last_100", "final_error_norm_px", "time_constant_s"):
            assert r["phases"]["positioning"][key] == alone[key]
    headline = md[md.index("## Headline numbers"):md.index("## Figures")]
    worst = next(line for line in headline.splitlines() if line.startswith("| rotation_offset_deg[0]=-1 |"))
    tilted = next(r for r in report if configuration(read_metadata(r["source"]))[TILT] == -1.0)
    assert f"| {tilted['phases']['positioning']['roll_rate_rad_s_last_100']:.4g} |" in worst
    for name in ("fig03_features", "fig04_image_trajectories", "fig07_positioning_rotation", "singular_values",
                 "twist_kernel", "depth"):
        png = out / "figures" / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f"figures/{name}.png" in md
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == len(list((out / "figures").glob("*.png")))
    # the whole directory: both laws, labelled by law and tilt
    p = vslog("report", sweep_dir / "logs", "--out", tmp_path / "all", "--no-figures", "--json")
    assert p.returncode == 0, p.stderr
    assert len(json.loads(p.stdout)) == 8
    md = (tmp_path / "all" / "report.md").read_text()
    assert "| stacked_mono, rotation_offset_deg[0]=-0.5 |" in md and "| real_stereo, rotation_offset_deg[0]=0 |" in md


@pytest.mark.slow
def test_runs_on_other_targets_are_overlaid_on_what_they_share(sweep_dir, tmp_path):
    p = vslog("run", "--backend", "kinematic", "--law", "stacked_mono", "--target", "pair", "--positioning-steps", "60",
              "--secondary-steps", "30", "--out", tmp_path / "pair")
    assert p.returncode in (0, 1), p.stderr
    logs = sorted((sweep_dir / "logs").glob("*/stacked_mono.mcap"))[:2]
    out = tmp_path / "rep"
    p = vslog("report", *logs, tmp_path / "pair" / "stacked_mono.mcap", "--out", out)
    assert p.returncode == 0, p.stderr
    md = (out / "report.md").read_text()
    assert "Runs with several points: " in md and "(k = 2)" in md and "per-marker figures are left out" in md
    assert not list((out / "figures").glob("points_*.png"))  # the k-point figures: with runs of one target
    header = next(line for line in md.splitlines() if line.startswith("| run | law |"))
    # the target is among what differs; target.k and s_star[4..7] split the runs alike: one column for them
    assert "| target.name |" in header and "target.k" not in header and "s_star" not in header
    assert "more keys differ along with these" in md


def test_runs_with_other_cameras_are_left_out_of_the_feature_figures(sweep_dir):
    paths = sorted((sweep_dir / "logs").glob("*/*.mcap"))[:3]
    analyses = analyze_many([RunData.from_log(p) for p in paths])
    labels = ["a", "b", "c"]
    ok, notes = left_out(analyses, labels)
    assert ok == [True, True, True] and notes == []
    analyses[2].run.metadata["nominal_rig"] = {**analyses[2].run.metadata["nominal_rig"],
                                               "cameras": [{}, {}, {}]}
    ok, notes = left_out(analyses, labels)
    assert ok == [True, True, False]
    assert notes[0].startswith("Left out of the feature figures (3, 4, 5, 8): c (3 cameras)")


@pytest.mark.slow
@pytest.mark.parametrize("args, message", [
    (["--where", "law =="], "--where 'law ==' does not parse"),
    (["--where", "tilt < 0"], "--where 'tilt < 0': unknown key 'tilt'"),
    (["--where", "law == 'ibvs'"], "selects none of the 8 runs"),
])
def test_bad_selections_are_one_line(sweep_dir, tmp_path, args, message):
    one_line_exit_2(vslog("report", sweep_dir, *args, "--out", tmp_path / "r"), message)
    assert not (tmp_path / "r").exists()


def test_a_directory_without_logs_is_one_line(tmp_path):
    (tmp_path / "empty").mkdir()
    one_line_exit_2(vslog("report", tmp_path / "empty", "--no-figures"), "a directory without run logs")


def test_the_legend_takes_the_keys_every_label_shares():
    from vslog_analysis.overlay import legend_entries

    assert legend_entries(["stacked_mono, tilt=-1", "real_stereo, tilt=0"]) == ("tilt", ["stacked_mono, -1",
                                                                                        "real_stereo, 0"])
    assert legend_entries(["a=1, b=2", "a=3, b=4"]) == ("a, b", ["1, 2", "3, 4"])
    assert legend_entries(["stacked_mono, #1", "stacked_mono, #2"]) == ("runs", ["stacked_mono, #1",
                                                                                 "stacked_mono, #2"])
    assert legend_entries(["a=1", "b=2, c=3"]) == ("runs", ["a=1", "b=2, c=3"])


@pytest.mark.slow
def test_a_run_of_three_cameras_is_overlaid_on_what_it_shares(sweep_dir, tmp_path):
    p = vslog("run", "--experiment", "three-cameras", "--law", "stacked_mono", "--backend", "kinematic",
              "--positioning-steps", "60", "--secondary-steps", "30", "--out", tmp_path / "three")
    assert p.returncode in (0, 1), p.stderr
    runs = [tmp_path / "three" / "stacked_mono.mcap", *sorted((sweep_dir / "logs").glob("*/stacked_mono.mcap"))[:2]]
    p = vslog("report", *runs, "--out", tmp_path / "rep")
    assert p.returncode == 0, p.stderr
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "Left out of the feature figures (3, 4, 5, 8): name=three-cameras" in md and "(3 cameras)" in md
    assert "| name=three-cameras, rotation_offset_deg[0]=- |" in md  # in the tables with the others
    for name in ("fig03_features", "fig07_positioning_rotation", "singular_values"):
        assert (tmp_path / "rep" / "figures" / f"{name}.png").is_file()
    p = vslog("view", *runs, "--save", tmp_path / "all.rrd")  # the viewer overlays W_z of all three
    assert p.returncode == 0, p.stderr
    from vslog.viewer.rrd import read_rrd

    overlaid = [e for e in read_rrd(tmp_path / "all.rrd").entities if e.endswith("/series/overlay/v_cmd_5")]
    assert len(overlaid) == 3
