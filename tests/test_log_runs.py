"""Many runs as one table (vslog.read_runs, vslog export RUN... --parquet): configurations, what
differs, labels, --where, the long table read back by pyarrow and joined to a sweep's results."""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import vslog
from vslog.errors import BadInput, InvalidValue
from vslog.log import read_run
from vslog.log.runs import configuration, differing, labels, run_paths
from vslog.log.where import parse_where

from .conftest import one_line_exit_2
from .conftest import vslog as vslog_cmd
from .sweep_fixtures import TILT, make_sweep_dir, tilt_sweep

SWEEP = tilt_sweep((0.0, -0.5, -1.0), 40, 20)


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory):
    return make_sweep_dir(SWEEP, tmp_path_factory.mktemp("runs") / "sweep", keep_logs=True)


def test_a_sweeps_kept_logs_are_runs_named_by_their_run_id(sweep_dir):
    runs = vslog.read_runs(sweep_dir)
    results = pq.read_table(sweep_dir / "results.parquet").to_pandas()
    assert len(runs) == 6 and sorted(runs.run_ids) == sorted(results.run_id)
    assert runs.differing == ["law", "run.seed", TILT]
    by_id = results.set_index("run_id")
    for rid, cfg in zip(runs.run_ids, runs.configurations, strict=True):
        assert cfg["law"] == by_id.loc[rid, "law"] and cfg[TILT] == by_id.loc[rid, TILT]
        assert cfg["run.seed"] == by_id.loc[rid, "seed"]
    assert set(runs.labels) == {f"{law}, rotation_offset_deg[0]={t:g}" for law in ("stacked_mono", "real_stereo")
                                for t in (0.0, -0.5, -1.0)}


def test_the_long_table_holds_every_step_of_every_run_and_joins_the_results(sweep_dir, tmp_path):
    runs = vslog.read_runs([sweep_dir])
    table = runs.to_arrow()
    names = table.column_names
    assert names[:4] == ["run_id", "law", "run.seed", TILT] and names[4] == "step"
    assert names[5:10] == ["iteration", "sim_time", "phase", "phase_id", "valid"]
    assert table.num_rows == 6 * 60
    out = tmp_path / "all.parquet"
    p = vslog_cmd("export", sweep_dir, "--parquet", out)
    assert p.returncode == 0 and "360 rows" in p.stdout and "from 6 runs" in p.stdout, p.stderr
    df = pq.read_table(out).to_pandas()  # read back by pyarrow's reader
    for path, rid in zip(runs.paths, runs.run_ids, strict=True):
        log = read_run(path)  # each run's steps, as the one-run reader gives them
        rows = df[df.run_id == rid]
        assert list(rows.step) == list(range(log.n_steps))
        np.testing.assert_array_equal(rows["v_cmd.5"].to_numpy(), log.arrays["v_cmd"][:, 5])
        np.testing.assert_array_equal(rows["s.1"].to_numpy(), log.arrays["s"][:, 1])
    results = pq.read_table(sweep_dir / "results.parquet").to_pandas()
    roll = "phases.positioning.roll_rate_rad_s_last_100"
    joined = df.merge(results[["run_id", roll]], on="run_id", validate="many_to_one")
    assert len(joined) == len(df)
    # the logged W_z over the last 100 steps of the positioning (here all 40) against the report's
    pos = joined[joined.phase == "positioning"]
    mean_wz = pos.groupby("run_id").agg(logged=("v_cmd.5", lambda w: w.abs().mean()), report=(roll, "first"))
    np.testing.assert_allclose(mean_wz.logged, mean_wz.report, rtol=1e-9, atol=1e-15)
    assert pq.read_schema(out).metadata[b"vslog.runs"]


def test_where_picks_runs_by_their_configuration(sweep_dir):
    runs = vslog.read_runs(sweep_dir, where=f"law == 'stacked_mono' and {TILT} <= -0.5")
    assert len(runs) == 2 and {c[TILT] for c in runs.configurations} == {-0.5, -1.0}
    assert runs.differing == ["run.seed", TILT] and set(runs.labels) == {"rotation_offset_deg[0]=-0.5",
                                                                            "rotation_offset_deg[0]=-1"}
    assert len(vslog.read_runs(sweep_dir, where=f"{TILT} in (0, -1.0) or run.lambda > 2")) == 4
    assert len(vslog.read_runs(sweep_dir, where="not law == 'real_stereo' and target.k == 1")) == 3
    rid = runs.run_ids[0]
    assert vslog.read_runs(sweep_dir, where=f"run_id == '{rid}'").run_ids == [rid]
    for bad, message in [("law ==", "does not parse"), ("law = 'x'", "does not parse"),
                         ("scenario.true.right.tilt < 0", "unknown key 'scenario.true.right.tilt'"),
                         ("rotation_offset_deg[0] < 0", f"did you mean '{TILT}' or 'scenario.true.left"),
                         ("__import__('os').system('true')", "is not allowed"),
                         ("law == 'ibvs'", "selects none of the 6 runs")]:
        with pytest.raises(InvalidValue) as e:
            vslog.read_runs(sweep_dir, where=bad)
        assert e.value.name == "where" and message in e.value.problem, (bad, e.value.problem)


@pytest.mark.slow
def test_export_of_many_runs_says_bad_input_in_one_line(sweep_dir, tmp_path):
    out = tmp_path / "x.parquet"
    one_line_exit_2(vslog_cmd("export", sweep_dir, "--parquet", out, "--where", "law =="), "--where 'law ==' does not")
    one_line_exit_2(vslog_cmd("export", sweep_dir, "--parquet", out, "--where", "lam < 1"), "unknown key 'lam'")
    assert not out.exists()
    p = vslog_cmd("export", sweep_dir, "--csv", out.with_suffix(".csv"), "--where", "run.lambda == 1")
    assert p.returncode == 0 and "from 6 runs" in p.stdout
    one_line_exit_2(vslog_cmd("export", sweep_dir, "--csv", out.with_suffix(".csv")), "exists")
    one_line_exit_2(vslog_cmd("export", sweep_dir, "--ros2", tmp_path / "bag"), "--ros2 exports one run")


@settings(max_examples=40, deadline=None)
@given(values=st.lists(st.floats(-2, 2, allow_nan=False), min_size=1, max_size=8), t=st.floats(-2, 2),
       op=st.sampled_from(["<", "<=", ">", ">=", "==", "!="]))
def test_a_comparison_selects_exactly_the_runs_it_says(values, t, op):
    import operator

    py = {"<": operator.lt, "<=": operator.le, ">": operator.gt, ">=": operator.ge, "==": operator.eq,
          "!=": operator.ne}[op]
    w = parse_where(f"scenario.true.right.focal_px[1] {op} {t!r} and run.lambda == 1")
    configs = [{"scenario.true.right.focal_px[1]": v, "run.lambda": 1.0} for v in values]
    assert [w(c) for c in configs] == [py(v, t) for v in values]
    assert w.keys == ("scenario.true.right.focal_px[1]", "run.lambda")
    # a run without the key holds None there: an order comparison with it is no match
    assert w({"run.lambda": 1.0}) == (op == "!=")


def test_configuration_differing_and_labels_of_plain_runs(tmp_path):
    from vslog.log import McapSink
    from vslog.scenario import load_scenario
    from vslog_sim.experiment import ExperimentConfig, run_experiment
    from vslog_sim.kinematic import KinematicBackend

    for law, lam in (("stacked_mono", 1.0), ("stacked_mono", 0.5), ("real_stereo", 1.0)):
        sc = load_scenario("rough")
        with McapSink(tmp_path / f"l{lam}" / f"{law}.mcap") as sink:
            run_experiment(KinematicBackend(sc), sc, ExperimentConfig(law=law, lam=lam, positioning_steps=5,
                                                                      secondary_steps=0), [sink])
    found = run_paths([tmp_path])
    assert [p.relative_to(tmp_path).as_posix() for p in found] == ["l0.5/stacked_mono.mcap", "l1.0/real_stereo.mcap",
                                                                  "l1.0/stacked_mono.mcap"]
    runs = vslog.read_runs(found)
    assert runs.run_ids == [str(p.with_suffix("")) for p in found]
    assert runs.differing == ["law", "run.lambda"]
    assert runs.labels == ["stacked_mono, lambda=0.5", "real_stereo, lambda=1", "stacked_mono, lambda=1"]
    cfg = runs.configurations[0]
    assert cfg["scenario.name"] == "rough" and cfg["scenario.true.right.position_offset_m[1]"] == 0.004
    assert cfg["run.s_star[2]"] == -40.0 and cfg["run.backend"] == "kinematic" and cfg["target.name"] == "point"
    assert "scenario.description" not in cfg
    assert configuration(read_run(found[0]).metadata) == cfg
    # the same run twice: nothing differs, the labels are the file names, numbered
    assert labels([cfg, cfg], ["stacked_mono", "stacked_mono"]) == ["stacked_mono #1", "stacked_mono #2"]
    assert differing([cfg, {**cfg, "extra": 1}]) == ["extra"]
    # many differing keys (four ways to split three runs): the law and the run's number
    splits = ([0, 1, 2], [0, 0, 1], [0, 1, 1], [0, 1, 0])
    many = [{**cfg, **{f"k{j}": float(split[i]) for j, split in enumerate(splits)}} for i in range(3)]
    assert labels(many, ["a", "b", "c"]) == ["stacked_mono, #1", "stacked_mono, #2", "stacked_mono, #3"]
    # keys that split the runs alike count once: the first without an index
    alike = [{**cfg, "run.s_star[4]": float(i), "target.name": f"t{i}", "target.k": i} for i in range(3)]
    assert labels(alike, ["a", "b", "c"]) == ["target.name=t0", "target.name=t1", "target.name=t2"]
    with pytest.raises(BadInput, match="no such file or directory"):
        vslog.read_runs([tmp_path / "nope"])
    (tmp_path / "empty").mkdir()
    with pytest.raises(BadInput, match="a directory without run logs"):
        vslog.read_runs([tmp_path / "empty"])
    (tmp_path / "empty" / "bad.mcap").write_text("not mcap")
    with pytest.raises(BadInput, match="bad.mcap: not an MCAP file"):
        vslog.read_runs([tmp_path / "empty"])
