"""vslog export --ros2, read back with rosbags (an independent reader), and imported again: the
report's numbers agree with the original run.

The run: a short kinematic run (the kinematic backend renders nothing) whose frames are painted
from the true projection of each step (``rosbag_fixtures.PaintingBackend``), logged as JPEG.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

from vslog.log import McapSink, read_run
from vslog.log.synthetic import synthetic_metadata, synthetic_run
from vslog.ros import EXPORT_TOPICS, messages

from .conftest import vslog
from .rosbag_fixtures import painted_run

pytestmark = pytest.mark.slow  # subprocess-heavy: `uv run pytest --all` (CI) runs it


@pytest.fixture(scope="module")
def trip(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("trip")
    run = painted_run(d, law="stacked_mono", positioning=40, secondary=30)
    bag = d / "bag"
    r = vslog("export", str(run), "--ros2", str(bag))
    assert r.returncode == 0, r.stderr
    r = vslog("import", str(bag), "--topics", str(bag / "topics.toml"), "--out", str(d / "imported"))
    assert r.returncode == 0, r.stderr
    return {"run": run, "bag": bag, "imported": d / "imported" / "stacked_mono.mcap"}


def test_exported_bag_reads_with_rosbags(trip) -> None:
    from rosbags.rosbag2 import Reader

    run = read_run(trip["run"])
    n = run.n_steps
    with Reader(trip["bag"]) as reader:
        types = {t: i.msgtype for t, i in reader.topics.items()}
        counts = {t: i.msgcount for t, i in reader.topics.items()}
        assert types[EXPORT_TOPICS["left_image"]] == "sensor_msgs/msg/CompressedImage"
        assert types[EXPORT_TOPICS["right_camera_info"]] == "sensor_msgs/msg/CameraInfo"
        assert types[EXPORT_TOPICS["twist"]] == "geometry_msgs/msg/TwistStamped"
        assert types[EXPORT_TOPICS["twist_measured"]] == "geometry_msgs/msg/TwistStamped"
        assert types["/tf"] == "tf2_msgs/msg/TFMessage"
        assert all(counts[t] == n for t in types)
        twists, frames = [], set()
        for conn, t, raw in reader.messages():
            msg = messages.deserialize(raw, conn.msgtype)
            if conn.topic == EXPORT_TOPICS["twist"]:
                twists.append((messages.stamp_ns(msg.header), messages.twist_vector(msg)))
                assert msg.header.frame_id == "e" and t == messages.stamp_ns(msg.header)
            elif conn.topic == "/tf":
                frames |= {(x.header.frame_id, x.child_frame_id) for x in msg.transforms}
            elif conn.topic == EXPORT_TOPICS["right_camera_info"]:
                # ROS pixel convention: the centre of pixel 0 is at x = 0
                assert msg.k[2] == 319.5 and msg.p[3] == pytest.approx(-msg.k[0] * 0.118)
            elif conn.topic == EXPORT_TOPICS["left_image"]:
                assert messages.image_rgb(msg, conn.msgtype).shape == (480, 640, 3)
    twists.sort(key=lambda x: x[0])
    assert np.array_equal(np.array([v for _, v in twists]), run.arrays["v_cmd"])
    assert [t for t, _ in twists] == [round(t * 1e9) for t in run.arrays["sim_time"]]
    assert {("world", "e"), ("e", "l"), ("e", "r"), ("world", "object"), ("e", "l_nominal")} <= frames


def test_round_trip_report_agrees(trip) -> None:
    from vslog_analysis.summary import analyze

    a, b = analyze(trip["run"]), analyze(trip["imported"])
    ra, rb = a.run.arrays, b.run.arrays
    assert b.run.n_steps == a.run.n_steps
    assert np.max(np.abs(rb["s"] - ra["s"])) < 0.5  # features within 0.5 px
    assert np.array_equal(rb["phase"], ra["phase"])
    for phase in ("positioning", "secondary"):
        pa, pb = a.json["phases"][phase], b.json["phases"][phase]
        for key in ("roll_rate_rad_s_last_100", "roll_rate_rad_s_rms", "roll_rate_rad_s_max_abs",
                    "measured_roll_rate_rad_s_last_100"):
            assert abs(pa[key] - pb[key]) < 1e-6, (phase, key)
        assert pb["roll_rate_rad_s_last_100"] > 0.03  # stacked mono really rolls: the numbers are not zeros
    assert a.json["rank"]["L_st"] == b.json["rank"]["L_st"] and a.json["rank"]["L_sm"] == b.json["rank"]["L_sm"]
    assert a.json["rank"]["W"] == b.json["rank"]["W"]
    assert b.json["agreement"]["ok"]
    assert a.json["depth"]["rmse_m"] is not None and b.json["depth"]["rmse_m"] is None
    assert b.json["imported"]["frames"]["pairs_used"] == a.run.n_steps
    # the nominal rig came back from the camera infos
    assert np.allclose(b.run.nominal_rig.e_T_r, a.run.nominal_rig.e_T_r)


def test_viewer_replays_an_imported_run(trip, tmp_path: Path) -> None:
    r = vslog("view", str(trip["imported"]), "--save", str(tmp_path / "x.rrd"))
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "x.rrd").stat().st_size > 0


def test_export_joint_states_and_raw_images(tmp_path: Path) -> None:
    from rosbags.rosbag2 import Reader

    run = tmp_path / "syn.mcap"
    with McapSink(run, image_every=2, image_format="raw") as sink:
        sink.begin(synthetic_metadata())
        for step, obs in synthetic_run(6, with_images=True, width=64, height=48):
            sink.write_step(step, obs)
        sink.end({})
    bag = tmp_path / "bag"
    assert vslog("export", str(run), "--ros2", str(bag)).returncode == 0
    log = read_run(run)
    with Reader(bag) as reader:
        topics = {t: (i.msgtype, i.msgcount) for t, i in reader.topics.items()}
        assert topics["/vslog/joint_states"] == ("sensor_msgs/msg/JointState", 6)
        assert topics["/vslog/left/image_raw"] == ("sensor_msgs/msg/Image", 3)
        for conn, _t, raw in reader.messages():
            msg = messages.deserialize(raw, conn.msgtype)
            if conn.topic == "/vslog/joint_states" and messages.stamp_ns(msg.header) == 0:
                assert np.array_equal(msg.position, log.arrays["q"][0])
            if conn.topic == "/vslog/left/image_raw" and messages.stamp_ns(msg.header) == 0:
                assert np.array_equal(messages.image_rgb(msg, conn.msgtype), log.image("l", 0))
    assert 'image = "/vslog/left/image_raw"' in (bag / "topics.toml").read_text()


def test_export_bad_input(trip, tmp_path: Path) -> None:
    def bad(r: subprocess.CompletedProcess, word: str) -> None:
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and word in r.stderr, r.stderr

    out = tmp_path / "bag"
    assert vslog("export", str(trip["run"]), "--ros2", str(out)).returncode == 0
    stamp = (out / "metadata.yaml").stat().st_mtime_ns
    bad(vslog("export", str(trip["run"]), "--ros2", str(out)), "--force")
    assert (out / "metadata.yaml").stat().st_mtime_ns == stamp
    assert vslog("export", str(trip["run"]), "--ros2", str(out), "--force").returncode == 0
    blocker = tmp_path / "file"
    blocker.write_text("x")
    bad(vslog("export", str(trip["run"]), "--ros2", str(blocker / "bag")), "cannot create")
    bad(vslog("export", str(blocker), "--ros2", str(tmp_path / "b2")), "not an MCAP")
    assert not (tmp_path / "b2").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag", "file"]  # no partial leftovers


def test_export_reports_its_progress_over_frames_and_steps(tmp_path: Path) -> None:
    """``export_bag(progress=...)``: from 0 to frames + steps, never backwards, ending at the total;
    the CLI's bar is on stderr (here not a terminal: no bar) and ``--no-progress`` is accepted."""
    from vslog.ros import bag_export, export_bag

    run = tmp_path / "syn.mcap"
    n_steps = 2 * bag_export.PROGRESS_EVERY + 7
    with McapSink(run, image_every=50, image_format="raw") as sink:
        sink.begin(synthetic_metadata())
        for step, obs in synthetic_run(n_steps, with_images=True, width=32, height=24):
            sink.write_step(step, obs)
        sink.end({})
    log = read_run(run)
    total = log.n_images("l") + log.n_images("r") + n_steps
    calls: list[tuple[int, int]] = []
    export_bag(run, tmp_path / "bag", progress=lambda k, n: calls.append((k, n)))
    assert calls[0] == (0, total) and calls[-1] == (total, total)
    assert {n for _, n in calls} == {total} and all(a[0] < b[0] for a, b in zip(calls[:-1], calls[1:], strict=True))
    assert len(calls) == 2 + total // bag_export.PROGRESS_EVERY
    r = vslog("export", str(run), "--ros2", str(tmp_path / "bag2"), "--no-progress")
    assert r.returncode == 0 and r.stderr == "", r.stderr
