"""The viewer of many runs (vslog view RUN... | DIR [--where] [--overlay FIELD]): one recording, the
runs named by what differs, a chosen field overlaid in one colour per run, what a run lacks left
out and said; read back with Rerun's own reader."""

from __future__ import annotations

import numpy as np
import pytest
import rerun.blueprint as rrb

import vslog
from vslog.log import read_run
from vslog.viewer.blueprint import RunView, make_blueprint
from vslog.viewer.overlay import Overlay, label_roots
from vslog.viewer.palette import run_colors
from vslog.viewer.rrd import read_rrd

from .conftest import one_line_exit_2
from .conftest import vslog as vslog_cmd
from .sweep_fixtures import make_sweep_dir, tilt_sweep

SWEEP = tilt_sweep((0.0, -0.5, -1.0), 40, 20)


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory):
    return make_sweep_dir(SWEEP, tmp_path_factory.mktemp("view_many") / "sweep", keep_logs=True)


def rgb(packed: int) -> tuple[int, int, int]:
    return (packed >> 24) & 255, (packed >> 16) & 255, (packed >> 8) & 255


@pytest.mark.slow
def test_many_runs_in_one_recording_overlaid_in_one_colour_each(sweep_dir, tmp_path):
    pair = tmp_path / "pair"
    p = vslog_cmd("run", "--backend", "kinematic", "--law", "stacked_mono", "--target", "pair",
                  "--positioning-steps", "40", "--secondary-steps", "20", "--out", pair)
    assert p.returncode in (0, 1), p.stderr
    out = tmp_path / "many.rrd"
    p = vslog_cmd("view", sweep_dir, pair, "--where", "law == 'stacked_mono'", "--overlay", "v_cmd.5",
                  "--overlay", "s.5", "--save", out)
    assert p.returncode == 0, p.stderr
    runs = vslog.read_runs([sweep_dir, pair], where="law == 'stacked_mono'")
    assert len(runs) == 4
    from vslog.log.runs import order

    by = order(runs.configurations)  # the viewer's order: what differs, as the report's
    labels = [runs.labels[i] for i in by]
    paths = [runs.paths[i] for i in by]
    roots = label_roots(labels)
    rrd = read_rrd(out)
    assert {e.split("/")[1] for e in rrd.entities} == set(roots)
    colors = run_colors(4)
    for root, label, color, path in zip(roots, labels, colors, paths, strict=True):
        wz = rrd[f"/{root}/series/overlay/v_cmd_5"]
        assert wz.static["SeriesLines:names"] == [label] and rgb(wz.static["SeriesLines:colors"][0]) == color
        _, values = wz.values("Scalars:scalars")
        np.testing.assert_array_equal(np.array(values)[:, 0], read_run(path).arrays["v_cmd"][:, 5])
        assert rgb(rrd[f"/{root}/world/trajectory"].static["LineStrips3D:colors"][0]) == color
    # s.5 (v_l of the second point) only the pair run has: the others are left out, and it says so
    with_s5 = [r for r in roots if f"/{r}/series/overlay/s_5" in rrd.entities]
    assert len(with_s5) == 1 and "pair" in labels[roots.index(with_s5[0])]
    assert "overlay s.5: left out" in p.stderr and "(no such field)" in p.stderr


def test_the_overlay_tab_comes_first_and_plots_every_run(sweep_dir):
    views = [RunView(root=f"r{i}", law="stacked_mono") for i in range(3)]
    ov = Overlay(fields=["v_cmd.5", "z_hat"], roots={"v_cmd.5": ["r0", "r1", "r2"], "z_hat": ["r0", "r2"]},
                 y_ranges={"v_cmd.5": (-0.1, 0.1)}, trajectories=["r0", "r1", "r2"])
    bp = make_blueprint(views, overlay=ov)
    tabs = bp.root_container.contents
    assert [t.name for t in tabs][:2] == ["overlay", "r0"] and "compare" not in [t.name for t in tabs]
    plots = [v for v in tabs[0].contents[0].contents if isinstance(v, rrb.TimeSeriesView)]
    assert [str(v.name) for v in plots] == ["v_cmd.5, all runs", "z_hat, all runs"]
    assert [str(c) for c in plots[1].contents] == ["+ /r0/series/overlay/z_hat", "+ /r2/series/overlay/z_hat"]
    assert make_blueprint(views[:2]).root_container.contents[0].name == "compare"  # two runs: side by side


@pytest.mark.slow
@pytest.mark.parametrize("args, message", [
    (["--overlay", "nope"], "--overlay 'nope': no run has such a number"),
    (["--overlay", "phase"], "--overlay 'phase': no run has such a number"),
    (["--where", "law =="], "--where 'law ==' does not parse"),
    (["--where", "run.lambda > 5"], "selects none of the 6 runs"),
])
def test_bad_overlays_and_selections_are_one_line(sweep_dir, tmp_path, args, message):
    out = tmp_path / "x.rrd"
    one_line_exit_2(vslog_cmd("view", sweep_dir, *args, "--save", out), message)
    assert not out.exists() and not list(tmp_path.glob("*.rrd*"))
