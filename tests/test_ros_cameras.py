"""ROS 2 bags of 1 to 4 cameras and k markers: bags written with the rosbags writer imported
(features, the rig of the camera infos at the topics file's poses, frames matched in sets), the
hostile ones refused in one line; and the round trip export -> import of a one-camera
four-point run (visp-4pts) and a three-camera run, the imported log and its report against the
original's."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from vslog.errors import BadInput
from vslog.log import read_run
from vslog.ros import import_bag, load_topics, match_frames, parse_topics

from .conftest import one_line_exit_2, vslog
from .rosbag_fixtures import (
    CAMERAS,
    FU,
    FV,
    MARKERS,
    PERIOD_NS,
    TOPICS,
    H,
    W,
    camera_rig,
    camera_topics_file,
    marker_points,
    painted_experiment,
    twist,
    write_camera_bag,
)

#: how far the centroid of a painted disc (radius 10 px, its pixels whole) may lie from its centre
PIXEL_DISC_PX = 0.25


def _expected_s(n: int, cameras=CAMERAS, markers=MARKERS) -> np.ndarray:
    """The painted projection of each frame: marker-major, cameras in rig order."""
    rig = camera_rig(cameras)
    return np.array([rig.project(marker_points(k, markers)).ravel() for k in range(n)])


@pytest.mark.parametrize("image_type", ["png", "raw"])
def test_three_cameras_two_markers(tmp_path: Path, image_type: str) -> None:
    bag = tmp_path / "bag"
    topics = camera_topics_file(tmp_path / "t.toml", write_camera_bag(bag, image_type=image_type))
    res = import_bag(bag, load_topics(topics), tmp_path / "out")
    run = read_run(res.path)
    assert run.n_steps == res.steps == 10
    # PNG and raw frames hold the painted pixels exactly; the centroid of a disc of whole pixels
    # around a centre between pixels is within a fraction of a pixel of it
    assert np.max(np.abs(run.arrays["s"] - _expected_s(10))) < PIXEL_DISC_PX
    assert np.allclose(run.arrays["v_cmd"], [twist(k) for k in range(10)])
    rig, painted = run.calibration_nominal, camera_rig()
    assert rig.names == painted.names and rig.n_cameras == 3
    for cam, want in zip(rig.cameras, painted.cameras, strict=True):
        assert (cam.fu, cam.fv, cam.width, cam.height, cam.cx, cam.cy) == (FU, FV, W, H, W / 2, H / 2)
        assert np.allclose(cam.e_T_c, want.e_T_c, rtol=0, atol=1e-15)
    imported = run.metadata["imported"]
    assert imported["frames"]["cameras"] == {name: {"frames": 10, "dropped": 0, "undecodable": 0}
                                             for name, _, _ in CAMERAS}
    assert imported["frames"]["sets_used"] == 10
    assert [box["h_lo"] for box in imported["markers_hsv"]] == [3, 50]  # orange, green
    assert run.n_images("c2") == 10


def test_a_dropped_frame_drops_its_set_and_is_counted(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    topics = camera_topics_file(tmp_path / "t.toml", write_camera_bag(bag, drop=((2, 4),)))
    r = vslog("import", bag, "--topics", topics, "--out", tmp_path / "out", "--no-images")
    assert r.returncode == 0, r.stderr
    assert "9 frame sets (1 front and 1 side and 0 top frames unmatched" in r.stdout
    run = read_run(tmp_path / "out" / "real_stereo.mcap")
    assert np.max(np.abs(run.arrays["s"] - np.delete(_expected_s(10), 4, axis=0))) < PIXEL_DISC_PX
    assert run.metadata["imported"]["frames"]["cameras"]["top"] == {"frames": 9, "dropped": 0, "undecodable": 0}


def test_one_camera_needs_the_goal_points(tmp_path: Path) -> None:
    """One camera gives no depth: ``p_star`` from the file (or the parameter) sets the goal."""
    cams, markers = CAMERAS[:1], MARKERS
    bag = tmp_path / "bag"
    s_star = camera_rig(cams).project(marker_points(0, markers)).ravel().tolist()
    body = f'law = "ibvs"\ns_star = {s_star}\npositioning_s = 0.2'
    topics = camera_topics_file(tmp_path / "t.toml", write_camera_bag(bag, cameras=cams), cameras=cams,
                                experiment=body)
    with pytest.raises(Exception, match="p_star") as err:
        import_bag(bag, load_topics(topics), tmp_path / "out")
    assert err.value.name == "p_star"  # type: ignore[attr-defined]
    goal = tuple(float(x) for x in marker_points(0, markers).ravel())
    run = read_run(import_bag(bag, load_topics(topics), tmp_path / "out", p_star=goal).path)
    assert run.metadata["config"]["p_star"] == list(goal) and run.metadata["config"]["depth"] == "desired"
    assert np.max(np.abs(run.arrays["s"] - _expected_s(10, cams))) < PIXEL_DISC_PX
    assert run.calibration_nominal.n_cameras == 1 and run.arrays["W_rank"][0] == 4  # 2 points: 4 rows of L


def test_match_frames_of_three_cameras() -> None:
    """A frame of camera 0 and, of each other, the mutually nearest one within half a period."""
    t = np.arange(8, dtype=np.int64) * PERIOD_NS
    late = t + PERIOD_NS // 3  # a third of a period late: still within half of it
    m = match_frames([t, np.delete(t, 2), late])
    assert m.indices[0].tolist() == [0, 1, 3, 4, 5, 6, 7]
    assert m.indices[1].tolist() == [0, 1, 2, 3, 4, 5, 6] and m.indices[2].tolist() == [0, 1, 3, 4, 5, 6, 7]
    assert m.dropped == (1, 0, 1)
    far = match_frames([t, t + 2 * PERIOD_NS // 3])  # two thirds late: nearest to the next frame, or none
    assert far.indices[0].size < t.size
    one = match_frames([t])
    assert one.indices[0].tolist() == list(range(8)) and one.dropped == (0,)


def _hostile(tmp_path: Path, case: str) -> tuple[Path, Path]:
    bag = tmp_path / "bag"
    topics = write_camera_bag(bag, n=4)
    path = camera_topics_file(tmp_path / "t.toml", topics)
    text = path.read_text()
    first = text.index("[[camera]]")
    block = text[first:text.index("[[camera]]", first + 1)]
    if case == "five cameras":
        text = text.replace("[robot]", "".join(block.replace("front", f"extra{i}") for i in range(2)) + "[robot]")
    elif case == "no camera":
        text = "camera = []\n" + text[text.index("[robot]"):]
    elif case == "shared topic":
        text = text.replace('image = "/side/image"', 'image = "/front/image"')
    elif case == "wrong type":
        text = text.replace('image = "/side/image"', 'image = "/side/camera_info"').replace(
            'camera_info = "/side/camera_info"', 'camera_info = "/side/image"')
    elif case == "missing topic":
        text = text.replace('image = "/top/image"', 'image = "/top/image_raw"')
    elif case == "marker count":  # s* of two markers, the tables of one
        text = text[:text.index("[[marker]]", text.index("[[marker]]") + 1)]
    elif case == "stereo and list":
        text = '[left]\nimage = "/front/image"\ncamera_info = "/front/camera_info"\n' + text
    path.write_text(text, encoding="utf-8")
    return bag, path


HOSTILE = {"five cameras": "[[camera]] must be 1 to 4 cameras, got 5",
           "no camera": "[[camera]] must be 1 to 4 cameras, got 0",
           "shared topic": "[[camera]] 0 and [[camera]] 1 image are the same topic '/front/image'",
           "wrong type": "[[camera]] 1 image = '/side/camera_info' carries sensor_msgs/msg/CameraInfo",
           "missing topic": "[[camera]] 2 image = '/top/image_raw' is not in the bag",
           "marker count": "s_star holds 12 numbers, 2 point(s) on 3 camera(s), but the file gives 1 marker(s)",
           "stereo and list": "[left] and [right] (a stereo pair) or as [[camera]] tables, not both"}


@pytest.mark.parametrize("case", sorted(HOSTILE))
def test_a_hostile_camera_bag_is_one_line(tmp_path: Path, case: str) -> None:
    bag, topics = _hostile(tmp_path, case)
    with pytest.raises(BadInput, match=None) as err:
        import_bag(bag, load_topics(topics), tmp_path / "out")
    assert HOSTILE[case] in str(err.value) and "\n" not in str(err.value)
    assert not (tmp_path / "out").exists()


def test_a_hostile_camera_bag_exits_2_with_one_line(tmp_path: Path) -> None:
    bag, topics = _hostile(tmp_path, "five cameras")
    one_line_exit_2(vslog("import", bag, "--topics", topics, "--out", tmp_path / "out"), HOSTILE["five cameras"],
                    stdout_empty=True)
    bag, topics = _hostile(tmp_path / "b", "marker count")
    one_line_exit_2(vslog("import", bag, "--topics", topics, "--out", tmp_path / "out"), HOSTILE["marker count"])
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("text, words", [
    ('[[camera]]\nimage = "/a"\ncamera_info = "/b"\n[[camera]]\nimage = "/c"\ncamera_info = "/d"\n'
     '[robot]\ntwist = "/t"\n', "are at the same pose"),
    ('[[camera]]\nname = "a b"\nimage = "/a"\ncamera_info = "/b"\n[robot]\ntwist = "/t"\n', "name must be"),
    ('[[camera]]\nimage = "/a"\ncamera_info = "/b"\nposition_m = [0, 0]\n[robot]\ntwist = "/t"\n',
     "position_m must be 3 numbers"),
    ('[[camera]]\nimage = "/a"\ncamera_info = "/b"\n[robot]\ntwist = "/t"\n[experiment]\nbaseline = 0.1\n',
     "baseline is for a [left]/[right] pair"),
    ('[[camera]]\nimage = "/a"\ncamera_info = "/b"\n[robot]\ntwist = "/t"\n[experiment]\ndepth = "true"\n',
     "a recording has no true depth"),
    ('[[camera]]\nimage = "/a"\ncamera_info = "/b"\n[robot]\ntwist = "/t"\n[[marker]]\ncolour = "teal"\n',
     "colour must be one of"),
    ('[[camera]]\nimage = "/a"\ncamera_info = "/b"\n[robot]\ntwist = "/t"\n[[marker]]\ncolour = "blue"\n'
     '[blob]\nh_lo = 3\n', "[blob] holds only min_area"),
])
def test_camera_list_topics_file_errors(text: str, words: str) -> None:
    with pytest.raises(BadInput, match=None) as err:
        parse_topics(text, "t.toml")
    assert words in str(err.value)


# -- the round trip of vslog runs ---------------------------------------------------------------------
@pytest.fixture(scope="module")
def trips(tmp_path_factory) -> dict[str, dict[str, Path]]:
    """visp-4pts (one camera, four markers) and three-cameras (real stereo), each run with painted
    frames, exported with ``vslog export --ros2`` and imported back with its topics file."""
    d = tmp_path_factory.mktemp("trips")
    out: dict[str, dict[str, Path]] = {}
    for name, law, options in (("visp-4pts", "ibvs", ()),
                               ("three-cameras", "real_stereo", ("--law", "real_stereo", "--positioning-steps", "60",
                                                                 "--secondary-steps", "40"))):
        painted_experiment(d / name, "--experiment", name, *options)
        run, bag = d / name / f"{law}.mcap", d / f"{name}_bag"
        r = vslog("export", run, "--ros2", bag)
        assert r.returncode == 0, r.stderr
        r = vslog("import", bag, "--topics", bag / "topics.toml", "--out", d / f"{name}_imported")
        assert r.returncode == 0, r.stderr
        out[name] = {"run": run, "bag": bag, "imported": d / f"{name}_imported" / f"{law}.mcap"}
    return out


@pytest.mark.slow
@pytest.mark.parametrize("name, cameras, points", [("visp-4pts", 1, 4), ("three-cameras", 3, 1)])
def test_round_trip_keeps_features_intrinsics_and_poses(trips, name: str, cameras: int, points: int) -> None:
    a, b = read_run(trips[name]["run"]), read_run(trips[name]["imported"])
    assert b.n_steps == a.n_steps and np.array_equal(b.arrays["phase"], a.arrays["phase"])
    assert b.arrays["s"].shape == a.arrays["s"].shape == (a.n_steps, 2 * cameras * points)
    # the features are measured again in the JPEG frames painted at the logged ones
    assert np.max(np.abs(b.arrays["s"] - a.arrays["s"])) < 0.5
    assert np.array_equal(b.arrays["v_cmd"], a.arrays["v_cmd"])  # float64 through CDR
    assert np.array_equal(b.arrays["s_star"][0], a.arrays["s_star"][0])
    ra, rb = a.calibration_nominal, b.calibration_nominal
    assert rb.names == ra.names and type(rb) is type(ra)
    for ca, cb in zip(ra.cameras, rb.cameras, strict=True):
        # K, the size, the principal point: float64 through CDR, exactly
        assert (cb.fu, cb.fv, cb.width, cb.height, cb.cx, cb.cy) == (ca.fu, ca.fv, ca.width, ca.height, ca.cx, ca.cy)
        # the pose: the position exactly (the topics file's repr), the rotation through its rotation vector in deg
        assert np.array_equal(cb.e_T_c[:3, 3], ca.e_T_c[:3, 3])
        assert np.allclose(cb.e_T_c, ca.e_T_c, rtol=0, atol=1e-15)
    assert b.metadata["imported"]["frames"]["sets_used"] == a.n_steps


@pytest.mark.slow
@pytest.mark.parametrize("name", ["visp-4pts", "three-cameras"])
def test_round_trip_report_ranks_per_camera(trips, name: str) -> None:
    ja, jb = (json.loads(r.stdout) for r in (vslog("report", trips[name][k], "--json") for k in ("run", "imported")))
    assert ja["rig"]["per_camera"] and jb["rig"]["per_camera"]
    assert [c["rank"] for c in jb["rig"]["per_camera"]] == [c["rank"] for c in ja["rig"]["per_camera"]]
    assert ([c["rank_at_s_star"] for c in jb["rig"]["per_camera"]]
            == [c["rank_at_s_star"] for c in ja["rig"]["per_camera"]])
    for key in ("cameras", "points", "names"):
        assert jb["rig"][key] == ja["rig"][key]
    for stack in ("proper", "naive"):
        assert jb["rig"][stack]["rank"] == ja["rig"][stack]["rank"]
        assert jb["rig"][stack]["kernel_dim"] == ja["rig"][stack]["kernel_dim"]
    assert jb["rank"] == ja["rank"]  # L_st, L_sm, W: min and max over the run
    assert jb["imported"]["frames"]["sets_used"] == ja["steps"]


@pytest.mark.slow
def test_exported_camera_bag_reads_with_rosbags(trips) -> None:
    """Per camera its image and camera-info topics, frame ``c<i>``; /tf has every camera under
    ``e`` (true and nominal) and the object; the topics file has the markers' colours."""
    from rosbags.rosbag2 import Reader

    from vslog.ros import messages

    run = read_run(trips["three-cameras"]["run"])
    rig = run.calibration_nominal
    with Reader(trips["three-cameras"]["bag"]) as reader:
        types = {t: i.msgtype for t, i in reader.topics.items()}
        for name in rig.names:
            assert types[f"/vslog/{name}/image/compressed"] == "sensor_msgs/msg/CompressedImage"
            assert types[f"/vslog/{name}/camera_info"] == "sensor_msgs/msg/CameraInfo"
        frames, ids = set(), {}
        for conn, _t, raw in reader.messages():
            msg = messages.deserialize(raw, conn.msgtype)
            if conn.topic == "/tf":
                frames |= {(x.header.frame_id, x.child_frame_id) for x in msg.transforms}
            elif conn.msgtype == "sensor_msgs/msg/CameraInfo":
                ids[conn.topic] = msg.header.frame_id
                assert msg.p[3] == 0.0  # no stereo Tx: the poses are the topics file's
    assert ids == {f"/vslog/{n}/camera_info": f for n, f in zip(rig.names, rig.frame_ids, strict=True)}
    assert {("e", f) for f in rig.frame_ids} | {("e", f"{f}_nominal") for f in rig.frame_ids} <= frames
    four = (trips["visp-4pts"]["bag"] / "topics.toml").read_text()
    assert four.count("[[marker]]") == 4 and "[[camera]]" in four and "p_star = " in four


@pytest.mark.slow
def test_viewer_replays_an_imported_four_point_run(trips, tmp_path: Path) -> None:
    r = vslog("view", trips["visp-4pts"]["imported"], "--save", tmp_path / "x.rrd")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "x.rrd").stat().st_size > 0


def test_the_documented_camera_list_parses() -> None:
    doc = (Path(__file__).resolve().parents[1] / "docs" / "real-data.md").read_text()
    text = re.findall(r"```toml\n(.*?)```", doc, re.S)[1]
    t = parse_topics(text, "real-data.md")
    assert not t.stereo and [c.name for c in t.cameras] == ["front", "top"] and t.n_points == 2
    assert t.s_star is not None and len(t.s_star) == 8 and t.depth == "estimated"
    assert t.markers[1].h_lo == 45 and t.markers[1].h_hi == 75  # green's box, one bound overridden
    top = t.cameras[1].e_T_c
    assert top is not None and np.allclose(top[:3, 3], [0.0, -0.08, 0.0])
    assert np.isclose(np.degrees(np.arccos(top[1, 1])), 5.0)  # 5 deg about x


def test_the_stereo_topics_keep_their_names() -> None:
    """A stereo bag's topics file still reads as before: cameras ``left``, ``right``."""
    t = parse_topics(f'[left]\nimage = "/l"\ncamera_info = "/li"\n[right]\nimage = "/r"\ncamera_info = "/ri"\n'
                     f'[robot]\ntwist = "{TOPICS["twist"]}"\n')
    assert t.stereo and [c.name for c in t.cameras] == ["left", "right"]
    assert t.topics["left_image"] == "/l" and t.topics["right_camera_info"] == "/ri" and t.n_points == 1
