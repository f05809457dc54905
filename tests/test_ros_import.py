"""vslog import on bags written with the rosbags writer (not by our exporter): both image types,
dropped frames, jittered stamps, and every kind of bad input (one line, exit 2, nothing left)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vslog.errors import BadInput
from vslog.log import read_run
from vslog.ros import import_bag, load_topics, pair_frames, parse_topics

from .conftest import SUBPROCESS_TIMEOUT_S, one_line_exit_2, vslog, vslog_env
from .rosbag_fixtures import (
    BASELINE,
    FU,
    PERIOD_NS,
    T0_NS,
    TOPICS,
    H,
    W,
    compressed_image_cdr,
    features,
    png_of_zeros,
    raw_image_cdr,
    set_message_count,
    topics_file,
    twist,
    write_bag,
)


@pytest.mark.parametrize("left, right", [("jpeg", "png"), ("rgb8", "bgr8"), ("png", "rgb8")])
def test_import_both_image_types(tmp_path: Path, left: str, right: str) -> None:
    bag = tmp_path / "bag"
    topics = topics_file(tmp_path / "t.toml", write_bag(bag, left=left, right=right))
    r = vslog("import", str(bag), "--topics", str(topics), "--out", str(tmp_path / "out"))
    assert r.returncode == 0, r.stderr
    run = read_run(tmp_path / "out" / "real_stereo.mcap")
    n = run.n_steps
    assert n == 12
    expected = np.array([features(k) for k in range(n)])
    # painted discs (PNG/raw: exact pixels; JPEG: chroma blur): the centroid is the painted centre
    tol = 0.5 if "jpeg" in (left, right) else 0.05
    assert np.max(np.abs(run.arrays["s"] - expected)) < tol
    assert np.allclose(run.arrays["v_cmd"], [twist(k) for k in range(n)])
    assert np.allclose(run.arrays["q"][:, 0], 0.1 * np.arange(n))
    # the nominal rig from the camera infos (K; the baseline from P's Tx)
    rig = run.calibration_nominal
    assert rig.fu == FU and abs(rig.baseline - BASELINE) < 1e-12
    assert run.calibration_true is None
    meta = run.metadata["imported"]
    assert meta["ground_truth"] is False and meta["frames"]["pairs_used"] == n
    assert meta["source_bag"] == str(bag.resolve())
    assert np.isnan(run.arrays["z_true"]).all() and np.isnan(run.arrays["p_e_true"]).all()
    assert run.n_images("l") == n  # the frames are kept for the viewer


def test_sqlite_storage_and_an_mcap_file(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    topics = topics_file(tmp_path / "t.toml", write_bag(bag, n=4, storage="sqlite3"))
    res = import_bag(bag, load_topics(topics), tmp_path / "out", images=False)
    assert res.counts["pairs_used"] == 4
    bag2 = tmp_path / "bag2"
    write_bag(bag2, n=4)
    res = import_bag(bag2 / "bag2.mcap", load_topics(topics), tmp_path / "out2", images=False)
    assert res.counts["pairs_used"] == 4


def test_the_documented_topics_file_parses() -> None:
    doc = (Path(__file__).resolve().parents[1] / "docs" / "real-data.md").read_text()
    text = re.search(r"```toml\n(.*?)```", doc, re.S).group(1)
    t = parse_topics(text, "real-data.md")
    assert t.topics["twist"] == "/arm/servo/twist_cmd" and t.law == "real_stereo" and t.lam == 1.0
    assert t.detector.hsv.h_hi == 20 and t.detector.min_area == 20


def test_mono8_images_decode_but_have_no_colour(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    topics = topics_file(tmp_path / "t.toml", write_bag(bag, left="mono8", right="rgb8", n=4))
    res = import_bag(bag, load_topics(topics), tmp_path / "out", images=False)
    run = read_run(res.path)
    assert not run.arrays["valid"].any()  # a grey frame has no colour blob: the steps are lost, not faked
    assert set(run.arrays["blob_reason"][:, 0]) == {"missing"}


def test_dropped_frame_and_jittered_stamps(tmp_path: Path) -> None:
    n = 16
    rng = np.random.default_rng(3)
    jitter = rng.integers(-PERIOD_NS // 5, PERIOD_NS // 5, size=(n, 2))
    bag = tmp_path / "bag"
    topics = topics_file(tmp_path / "t.toml", write_bag(bag, n=n, drop_right=(5,), jitter_ns=jitter))
    res = import_bag(bag, load_topics(topics), tmp_path / "out", images=False)
    c = res.counts
    assert (c["pairs_used"], c["left_dropped"], c["right_dropped"]) == (n - 1, 1, 0)
    run = read_run(res.path)
    kept = [k for k in range(n) if k != 5]
    assert np.max(np.abs(run.arrays["s"] - [features(k) for k in kept])) < 0.5
    # the twist: the last one stamped at or before the pair's later frame
    t_pair = [T0_NS + k * PERIOD_NS + max(jitter[k]) for k in kept]
    expect = [twist(max(j for j in range(n) if T0_NS + j * PERIOD_NS <= t)) if t >= T0_NS else None for t in t_pair]
    first = next(i for i, e in enumerate(expect) if e is not None)
    assert c["pairs_before_first_twist"] == first
    assert np.allclose(run.arrays["v_cmd"], expect[first:])
    assert run.metadata["imported"]["frames"]["left_dropped"] == 1


def test_twist_without_header_uses_bag_time(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    topics = topics_file(tmp_path / "t.toml", write_bag(bag, n=6, twist_stamped=False))
    res = import_bag(bag, load_topics(topics), tmp_path / "out", images=False)
    run = read_run(res.path)
    # published 1 us after each frame: a pair sees the previous twist, the first pair none
    assert res.counts["pairs_before_first_twist"] == 1
    assert np.allclose(run.arrays["v_cmd"], [twist(k) for k in range(5)])


def test_report_and_check_say_not_available(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    topics = topics_file(tmp_path / "t.toml", write_bag(bag, n=12))
    assert vslog("import", str(bag), "--topics", str(topics), "--out", str(tmp_path)).returncode == 0
    log = tmp_path / "real_stereo.mcap"
    r = vslog("report", str(log), "--json")
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    assert rep["ground_truth"] is False and rep["depth"]["rmse_m"] is None
    assert "ground truth" in rep["depth"]["reason"] and "depth.rmse_m" in rep["not_available"]
    assert rep["rank"]["L_st"]["min"] == 3 and rep["rank"]["L_sm"]["max"] == 4
    # the roll of the recorded command, not a recomputed one
    wz = [twist(k)[5] for k in range(12)]
    assert rep["phases"]["secondary"]["roll_rate_rad_s_max_abs"] == pytest.approx(max(abs(w) for w in wz[6:]))
    r = vslog("check", str(log), "--json")
    verdict = json.loads(r.stdout)
    na = [x for x in verdict["runs"][0]["results"] if x["status"] == "n/a"]
    assert {x["key"] for x in na} >= {"depth.rmse_m"}
    assert all(x["message"].startswith("not available") for x in na)


def test_info_lists_a_bag(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    write_bag(bag, n=3)
    for target in (bag, bag / "bag.mcap"):
        r = vslog("info", str(target), "--json")
        assert r.returncode == 0, r.stderr
        info = json.loads(r.stdout)
        assert info["vslog_log"] is False
        counts = {t["topic"]: t["messages"] for t in info["topics"]}
        assert counts["/stereo/left/image"] == 3 and counts["/arm/twist_cmd"] == 3
        schemas = {t["topic"]: t["schema"] for t in info["topics"]}
        assert schemas["/stereo/left/camera_info"] == "sensor_msgs/msg/CameraInfo"
        assert info["start_time_ns"] == T0_NS
    r = vslog("info", str(bag))
    assert r.returncode == 0 and "not a vslog run log" in r.stdout


# -- bad input ------------------------------------------------------------------------------------
def _bad(r: subprocess.CompletedProcess, *words: str) -> None:
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    for w in words:
        assert w in lines[0], lines[0]


def test_missing_topic_lists_the_bags_topics(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    topics = write_bag(bag, n=3)
    topics["twist"] = "/arm/nothing"
    t = topics_file(tmp_path / "t.toml", topics)
    _bad(vslog("import", str(bag), "--topics", str(t), "--out", str(tmp_path / "out")),
         "/arm/nothing", "not in the bag", "/stereo/left/image")
    assert not list((tmp_path / "out").glob("*"))


def test_wrong_message_type(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    topics = write_bag(bag, n=3)
    topics["twist"] = topics["left_camera_info"]
    t = topics_file(tmp_path / "t.toml", topics)
    _bad(vslog("import", str(bag), "--topics", str(t), "--out", str(tmp_path / "out")), "CameraInfo", "Twist")


def test_no_frame_pairs(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    t = topics_file(tmp_path / "t.toml", write_bag(bag, n=5, right_offset_ns=10**10))  # another clock
    _bad(vslog("import", str(bag), "--topics", str(t), "--out", str(tmp_path / "out")), "no left/right frame pairs")
    assert not list((tmp_path / "out").glob("*"))


def test_images_and_camera_info_disagree_on_the_size(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    t = topics_file(tmp_path / "t.toml", write_bag(bag, n=3, info_size=(1280, 960)))
    _bad(vslog("import", str(bag), "--topics", str(t), "--out", str(tmp_path / "out")), "640x480", "1280x960")


def test_corrupt_bag(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    t = topics_file(tmp_path / "t.toml", write_bag(bag, n=6))
    f = bag / "bag.mcap"
    data = f.read_bytes()
    f.write_bytes(data[: len(data) // 2])  # cut in the middle of the recording
    _bad(vslog("import", str(bag), "--topics", str(t), "--out", str(tmp_path / "out")), str(bag))
    assert not list((tmp_path / "out").glob("*"))  # no half-written log, no partial file
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(b"not a bag at all" * 10)
    _bad(vslog("import", str(garbage), "--topics", str(t), "--out", str(tmp_path / "out")), "cannot read the bag")
    _bad(vslog("info", str(garbage)))


@pytest.mark.slow
def test_existing_or_unwritable_out(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    t = topics_file(tmp_path / "t.toml", write_bag(bag, n=3))
    out = tmp_path / "out"
    assert vslog("import", str(bag), "--topics", str(t), "--out", str(out), "--no-images").returncode == 0
    before = (out / "real_stereo.mcap").read_bytes()
    _bad(vslog("import", str(bag), "--topics", str(t), "--out", str(out)), "exists", "--force")
    assert (out / "real_stereo.mcap").read_bytes() == before
    assert vslog("import", str(bag), "--topics", str(t), "--out", str(out), "--force").returncode == 0
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    _bad(vslog("import", str(bag), "--topics", str(t), "--out", str(blocker / "sub")), "cannot create")


def test_missing_experiment_values(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    topics = write_bag(bag, n=3)
    t = topics_file(tmp_path / "t.toml", topics)
    text = t.read_text().replace("positioning_s = 0.2\n", "")
    t.write_text(text)
    _bad(vslog("import", str(bag), "--topics", str(t), "--out", str(tmp_path / "o")), "positioning")
    r = vslog("import", str(bag), "--topics", str(t), "--out", str(tmp_path / "o"), "--positioning-s", "1",
              "--law", "stacked_mono", "--s-star", "30", "0", "-30", "0")
    assert r.returncode == 0, r.stderr
    run = read_run(tmp_path / "o" / "stacked_mono.mcap")
    assert run.arrays["s_star"][0].tolist() == [30, 0, -30, 0] and (run.arrays["phase"] == 1).all()


def test_baseline_from_the_file_when_P_has_no_tx(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    t = topics_file(tmp_path / "t.toml", write_bag(bag, n=3, tx=False))
    res = import_bag(bag, load_topics(t), tmp_path / "o", images=False)
    assert abs(read_run(res.path).calibration_nominal.baseline - BASELINE) < 1e-12
    t.write_text(t.read_text().replace(f"baseline = {BASELINE}\n", ""))
    with pytest.raises(BadInput, match="baseline"):
        import_bag(bag, load_topics(t), tmp_path / "o2", images=False)


@pytest.mark.parametrize("text, words", [
    ("[left]\nimage = 3\n", "topic name"),
    ("[nope]\n", "unknown table"),
    ('[left]\nimage = "/a"\ncamera_info = "/b"\nfoo = "/c"\n', "unknown key"),
    ("x = [", "not valid TOML"),
])
def test_topics_file_errors(text: str, words: str) -> None:
    with pytest.raises(BadInput, match=words):
        parse_topics(text, "T.toml")


def test_blob_colour_is_configurable(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    t = topics_file(tmp_path / "t.toml", write_bag(bag, n=3), extra="[blob]\nh_lo = 90\nh_hi = 120\n")
    assert load_topics(t).detector.hsv.h_lo == 90
    run = read_run(import_bag(bag, load_topics(t), tmp_path / "o", images=False).path)
    assert not run.arrays["valid"].any()  # an orange disc is not in a blue range


@settings(max_examples=50, deadline=None)
@given(n=st.integers(2, 40), drop=st.sets(st.integers(0, 39), max_size=5), seed=st.integers(0, 1000))
def test_pairing_property(n: int, drop: set[int], seed: int) -> None:
    """Jitter under an eighth of a period: every frame with a partner pairs with its own partner."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * PERIOD_NS
    t_l = t + rng.integers(-PERIOD_NS // 8, PERIOD_NS // 8, n)
    keep = np.array([k for k in range(n) if k not in drop])
    if keep.size < 2:
        return
    t_r = (t + rng.integers(-PERIOD_NS // 8, PERIOD_NS // 8, n))[keep]
    p = pair_frames(t_l, t_r)
    assert p.left.tolist() == keep.tolist() and p.right.tolist() == list(range(keep.size))
    assert (p.dropped_left, p.dropped_right) == (n - keep.size, 0)


# -- hostile bags (issue 22): one line naming the topic and message, or the frame skipped and counted --
def _garbage(n: int) -> bytes:
    return b"\x00\x01\x00\x00" + np.random.default_rng(n).bytes(n)  # a CDR header, then noise


def _short_image() -> bytes:
    full = compressed_image_cdr(png_of_zeros(W, H), 3)
    return full[: len(full) // 2]


@pytest.mark.parametrize("role, k, raw, msgtype", [
    ("left_image", 3, _garbage(100), "sensor_msgs/msg/CompressedImage"),   # garbage CDR
    ("left_image", 3, _short_image(), "sensor_msgs/msg/CompressedImage"),  # short CDR (SerdeError)
    ("twist", 2, _garbage(6), "geometry_msgs/msg/TwistStamped"),
    ("left_camera_info", 0, _garbage(6), "sensor_msgs/msg/CameraInfo"),
], ids=["garbage-image", "short-image", "garbage-twist", "garbage-camera-info"])
def test_a_message_that_is_not_cdr_is_one_line_naming_its_topic_and_index(tmp_path: Path, role: str, k: int,
                                                                          raw: bytes, msgtype: str) -> None:
    bag = tmp_path / "bag"
    t = topics_file(tmp_path / "t.toml", write_bag(bag, n=6, left="png", raw={(role, k): raw}))
    r = vslog("import", bag, "--topics", t, "--out", tmp_path / "out")
    one_line_exit_2(r, f"{TOPICS[role]} message {k} is not a valid {msgtype}", stdout_empty=True)
    assert not (tmp_path / "out").exists() or not list((tmp_path / "out").iterdir())


@pytest.mark.parametrize("raw", [compressed_image_cdr(b"", 2),      # an empty CompressedImage
                                 compressed_image_cdr(b"\x89PNG\r\n", 2),  # a header cut short
                                 raw_image_cdr(0, 0, b"", 2)],      # a zero-size raw image
                         ids=["empty-compressed", "cut-png", "zero-size-raw"])
def test_a_frame_without_pixels_is_skipped_and_counted(tmp_path: Path, raw: bytes) -> None:
    bag = tmp_path / "bag"
    left = "rgb8" if b"rgb8" in raw else "png"
    t = topics_file(tmp_path / "t.toml", write_bag(bag, n=6, left=left, right=left, raw={("left_image", 2): raw}))
    r = vslog("import", bag, "--topics", t, "--out", tmp_path / "out", "--force")
    assert r.returncode == 0 and r.stderr == "", r.stderr
    assert "1 left and 0 right frames without pixels or undecodable skipped" in r.stdout
    run = read_run(tmp_path / "out" / "real_stereo.mcap")
    frames = run.metadata["imported"]["frames"]
    assert (frames["undecodable_left"], frames["left_frames"], frames["pairs_used"], frames["right_dropped"]) == \
        (1, 5, 5, 1)
    kept = [k for k in range(6) if k != 2]
    assert np.max(np.abs(run.arrays["s"] - [features(k) for k in kept])) < 0.05  # the others, exactly


def test_a_frame_larger_than_its_camera_info_is_refused_before_decoding(tmp_path: Path) -> None:
    """A PNG whose header claims 100,000 x 100,000 px (OpenCV refuses to decode beyond 2^30 px,
    with an exception) holds one row: refused from its header, naming topic and message."""
    bag = tmp_path / "bag"
    raw = {("left_image", 3): compressed_image_cdr(png_of_zeros(100_000, 100_000, rows=1), 3)}
    t = topics_file(tmp_path / "t.toml", write_bag(bag, n=6, left="png", raw=raw))
    r = vslog("import", bag, "--topics", t, "--out", tmp_path / "out")
    one_line_exit_2(r, f"{TOPICS['left_image']} message 3 is a 100000x100000 image, its camera info says {W}x{H}")


@pytest.mark.slow
@pytest.mark.parametrize("topic", [True, False], ids=["topic", "bag"])
def test_a_message_count_that_is_not_a_count(tmp_path: Path, topic: bool) -> None:
    bag = tmp_path / "bag"
    t = topics_file(tmp_path / "t.toml", write_bag(bag, n=3))
    set_message_count(bag, "lots", topic=topic)
    for r in (vslog("import", bag, "--topics", t, "--out", tmp_path / "out"), vslog("info", bag)):
        one_line_exit_2(r, "message_count of 'lots', not a count of messages")


@pytest.mark.slow
def test_a_bag_directory_holding_a_fifo_is_refused_without_opening_it(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    t = topics_file(tmp_path / "t.toml", write_bag(bag, n=3))
    (bag / "bag.mcap").unlink()
    os.mkfifo(bag / "bag.mcap")  # rosbags would block in its open until a writer came
    for r in (vslog("import", bag, "--topics", t, "--out", tmp_path / "out", timeout=SUBPROCESS_TIMEOUT_S),
              vslog("info", bag, timeout=SUBPROCESS_TIMEOUT_S)):
        one_line_exit_2(r, "bag.mcap is a FIFO (named pipe), not a file of a bag")


def _max_rss_mb(*args) -> tuple[int, str, float]:
    """Exit code, stderr and peak resident memory (MB) of one ``vslog`` subprocess (``wait4``:
    this child's own figure, not the largest of every child so far)."""
    proc = subprocess.Popen([sys.executable, "-m", "vslog", *map(str, args)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, env=vslog_env())
    assert proc.stderr is not None
    err = proc.stderr.read()
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    return proc.returncode, err, usage.ru_maxrss / 1024


@pytest.mark.slow
def test_three_huge_pngs_are_refused_at_the_first_header_in_bounded_memory(tmp_path: Path) -> None:
    """Three 16,000 x 16,000 PNGs (746 KB each, 768 MB of pixels each) against a 640x480 camera
    info: refused at the first one, from its header, with the memory an import of a good bag of
    the same length takes (decoding one of them would take more than 768 MB more)."""
    huge = png_of_zeros(16_000, 16_000)
    assert len(huge) < 1_000_000
    bag, good = tmp_path / "bag", tmp_path / "good"
    t = topics_file(tmp_path / "t.toml", write_bag(bag, n=3, left="png",
                                                   raw={("left_image", k): compressed_image_cdr(huge, k)
                                                        for k in range(3)}))
    write_bag(good, n=3, left="png")
    rc, err, rss = _max_rss_mb("import", bag, "--topics", t, "--out", tmp_path / "out")
    assert rc == 2 and f"{TOPICS['left_image']} message 0 is a 16000x16000 image" in err, err
    rc, err, rss_good = _max_rss_mb("import", good, "--topics", t, "--out", tmp_path / "out_good")
    assert rc == 0, err
    assert rss < rss_good + 256, (rss, rss_good)  # a quarter of one decoded frame: nothing was decoded


@pytest.mark.slow
def test_import_reports_progress_through_a_callback(tmp_path: Path) -> None:
    """``import_bag(progress=...)``: from 0, never backwards, to the messages read in both passes
    (pass 1: images, twists, joint states; pass 2: the images again)."""
    bag = tmp_path / "bag"
    t = topics_file(tmp_path / "t.toml", write_bag(bag, n=20))
    calls: list[tuple[int, int]] = []
    import_bag(bag, load_topics(t), tmp_path / "out", progress=lambda k, n: calls.append((k, n)))
    n_msgs = 20 * 4  # two images, a twist, a joint state per frame
    total = n_msgs + 20 * 2
    assert calls[0] == (0, total) and calls[-1] == (total, total)
    assert all(b[0] >= a[0] and b[1] == total for a, b in zip(calls, calls[1:], strict=False))
    r = vslog("import", bag, "--topics", t, "--out", tmp_path / "out2", "--no-progress")
    assert r.returncode == 0 and r.stderr == "", r.stderr  # no bar off a terminal


@pytest.mark.slow
def test_the_library_names_its_parameters_and_the_cli_its_options(tmp_path: Path) -> None:
    from vslog.errors import InvalidValue, OutputExists

    bag = tmp_path / "bag"
    t = topics_file(tmp_path / "t.toml", write_bag(bag, n=3))
    t.write_text(t.read_text().replace("positioning_s = 0.2\n", "").replace('law = "real_stereo"\n', ""))
    topics = load_topics(t)
    with pytest.raises(InvalidValue) as err:
        import_bag(bag, topics, tmp_path / "o", images=False)
    assert err.value.name == "law" and "--" not in str(err.value)
    with pytest.raises(InvalidValue) as err:
        import_bag(bag, topics, tmp_path / "o", law="real_stereo", images=False)
    assert err.value.name == "positioning_s" and "--" not in str(err.value)
    with pytest.raises(InvalidValue) as err:
        import_bag(bag, topics, tmp_path / "o", law="real_stereo", positioning_s=1.0, s_star=(0, 0, float("nan"), 0))
    assert err.value.name == "s_star"
    one_line_exit_2(vslog("import", bag, "--topics", t, "--out", tmp_path / "o"),
                    f"--law is not given, and {t} has no [experiment] law")
    one_line_exit_2(vslog("import", bag, "--topics", t, "--out", tmp_path / "o", "--law", "real_stereo"),
                    "--positioning-s is not given")
    one_line_exit_2(vslog("import", bag, "--topics", t, "--out", tmp_path / "o", "--law", "real_stereo",
                          "--positioning-s", "-1"), "--positioning-s must be >= 0, got -1.0")
    import_bag(bag, topics, tmp_path / "o", law="real_stereo", positioning_s=1.0, images=False)
    with pytest.raises(OutputExists, match="force=True") as exists:
        import_bag(bag, topics, tmp_path / "o", law="real_stereo", positioning_s=1.0, images=False)
    assert exists.value.path == tmp_path / "o" / "real_stereo.mcap"
