"""vslog import on bags written with the rosbags writer (not by our exporter): both image types,
dropped frames, jittered stamps, and every kind of bad input (one line, exit 2, nothing left)."""

from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vslog.errors import BadInput
from vslog.log import read_run
from vslog.ros import import_bag, load_topics, pair_frames, parse_topics

from .conftest import vslog
from .rosbag_fixtures import BASELINE, FU, PERIOD_NS, T0_NS, features, topics_file, twist, write_bag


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
