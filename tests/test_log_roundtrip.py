"""Write synthetic runs with McapSink, read them back with read_run and with plain mcap readers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vslog.errors import BadInput
from vslog.log import McapSink, RunExists, decode_steps, read_run
from vslog.log.synthetic import synthetic_image, synthetic_metadata, synthetic_run, synthetic_step
from vslog.model import StereoRig, invert
from vslog.sink import RunSink
from vslog.step import steps_to_arrays

N = 90


def write_run(path: Path, n: int = N, *, law: str = "real_stereo", with_images: bool = True, summary=None,
              **kw) -> tuple[list, list, dict]:
    meta = synthetic_metadata(law)
    sink = McapSink(path, **kw)
    sink.begin(meta)
    steps, obs = [], []
    for st, ob in synthetic_run(n, law=law, with_images=with_images, width=160, height=120):
        sink.write_step(st, ob)
        steps.append(st)
        obs.append(ob)
        if st.iteration == 10:
            sink.event(st.sim_time, "warning", "left blob lost: missing")
    sink.event(steps[-1].sim_time, "info", "done")
    sink.end({"final_error_px": [0.1, 0.2, 0.3, 0.4], "ok": True} if summary is None else summary)
    return steps, obs, meta


@pytest.fixture(scope="module")
def jpeg_run(tmp_path_factory):
    path = tmp_path_factory.mktemp("log") / "run.mcap"
    steps, obs, meta = write_run(path, image_every=3)
    return path, steps, obs, meta, read_run(path)


def test_sink_is_a_runsink(tmp_path: Path) -> None:
    assert isinstance(McapSink(tmp_path / "x.mcap"), RunSink)


def test_arrays_equal_the_steps(jpeg_run) -> None:
    _, steps, _, _, run = jpeg_run
    assert run.n_steps == N and len(run) == N and not run.truncated
    expected = steps_to_arrays(steps)
    for name, value in expected.items():
        assert name in run.arrays, name
        assert run.arrays[name].shape == value.shape, name
        np.testing.assert_array_equal(run.arrays[name], value, err_msg=name)
    assert run.arrays["phase"].dtype.kind == "i" and run.arrays["valid"].dtype == bool
    assert run.law == "real_stereo"
    assert run.arrays["blob_reason"][50, 0] == "missing"


def test_iter_steps_gives_servo_steps(jpeg_run) -> None:
    _, steps, _, _, run = jpeg_run
    back = list(run.iter_steps())
    assert len(back) == N
    for a, b in zip(back, steps, strict=True):
        assert (a.iteration, a.phase, a.law, a.valid, a.W_rank) == (b.iteration, b.phase, b.law, b.valid, b.W_rank)
        assert a.sim_time == b.sim_time and a.z_hat == b.z_hat
        np.testing.assert_array_equal(a.W_kernel, b.W_kernel)
        np.testing.assert_array_equal(a.L, b.L)
        assert a.blobs[0].valid == b.blobs[0].valid and a.blobs[0].reason == b.blobs[0].reason
        np.testing.assert_equal(a.blobs[1].u, b.blobs[1].u)


def test_metadata_summary_events(jpeg_run) -> None:
    _, steps, _, meta, run = jpeg_run
    for key, value in meta.items():
        assert run.metadata[key] == value, key
    assert {"vslog", "numpy", "mcap", "protobuf", "python", "platform"} <= set(run.metadata["versions"])
    assert run.metadata["log"]["image_every"] == 3
    assert run.summary == {"final_error_px": [0.1, 0.2, 0.3, 0.4], "ok": True}
    assert run.events[0] == (pytest.approx(10 / 30), "warning", "left blob lost: missing")
    assert run.events[-1][1:] == ("info", "done")


def test_calibrations_rebuilt(jpeg_run) -> None:
    _, _, _, meta, run = jpeg_run
    nominal, true = run.calibration_nominal, run.calibration_true
    assert isinstance(nominal, StereoRig) and isinstance(true, StereoRig)
    assert (true.right.fu, true.right.fv) == (297.0, 456.0)
    np.testing.assert_array_equal(true.e_T_r, StereoRig.from_dict(meta["true_rig"]).e_T_r)


def test_frames_of_one_tree_at_once_equal_message_by_message(jpeg_run) -> None:
    from vslog.log.reader import _world_poses, _world_poses_each

    run = jpeg_run[-1]
    decoded = run._tf_messages()
    tree = tuple((tr.child_frame_id, tr.parent_frame_id) for tr in decoded[0][1])
    twice = decoded + [(decoded[5][0], decoded[2][1])]  # a second message at step 5: the last one wins
    for msgs in (decoded, twice):
        at_once, each = _world_poses(msgs, tree, run.n_steps), _world_poses_each(msgs, run.n_steps)
        assert sorted(at_once) == sorted(each) and "e" in at_once
        for name in each:
            np.testing.assert_allclose(at_once[name], each[name], rtol=0, atol=1e-15, err_msg=name)
    assert not np.allclose(_world_poses(twice, tree, run.n_steps)["e"][5], run.frames["e"][5])


def test_frames_are_world_poses(jpeg_run) -> None:
    _, _, obs, meta, run = jpeg_run
    for name in ("base", "flange", "e", "l", "r", "object"):
        want = np.stack([o.world_T[name] for o in obs])
        np.testing.assert_allclose(run.frames[name], want, atol=1e-12, err_msg=name)
    nominal = StereoRig.from_dict(meta["nominal_rig"])
    np.testing.assert_allclose(run.frames["l_nominal"][7], obs[7].world_T["e"] @ nominal.e_T_l, atol=1e-12)


def test_images_on_demand(jpeg_run) -> None:
    _, _, obs, _, run = jpeg_run
    steps_l = run.image_steps("l")
    np.testing.assert_array_equal(steps_l, np.arange(0, N, 3))
    assert run.n_images("r") == len(steps_l)
    enc = run.encoded_image("l", 2)
    assert enc.format == "jpeg" and enc.data[:2] == b"\xff\xd8"
    img = run.image("l", 2)
    orig = obs[steps_l[2]].images["l"]
    assert img.shape == orig.shape and img.dtype == np.uint8
    assert np.abs(img.astype(int) - orig).mean() < 3  # JPEG q90
    with pytest.raises(IndexError):
        run.image("l", len(steps_l))


@pytest.mark.parametrize("fmt", ["png", "raw"])
def test_lossless_image_formats(tmp_path: Path, fmt: str) -> None:
    path = tmp_path / f"{fmt}.mcap"
    _, obs, _ = write_run(path, n=8, image_format=fmt)
    run = read_run(path)
    for k in (0, 5):
        np.testing.assert_array_equal(run.image("r", k), obs[k].images["r"])
    assert run.encoded_image("l", 0).format == ("png" if fmt == "png" else "rgb8")


def test_no_images(tmp_path: Path) -> None:
    path = tmp_path / "none.mcap"
    write_run(path, n=5, image_format="none")
    run = read_run(path)
    assert run.n_steps == 5 and run.n_images("l") == 0


def test_decoders_agree_and_rank_changes_pad_the_kernel(tmp_path: Path) -> None:
    from vslog.log.messages import step_message

    rng = np.random.default_rng(1)
    steps = [synthetic_step(i, rng=rng, rank=3 if i % 2 else 2)[0] for i in range(6)]
    datas = [step_message(s).SerializeToString() for s in steps]
    fast, law = decode_steps(datas)
    slow, law2 = decode_steps(datas, fast=False)
    assert law == law2 == "real_stereo"
    for k in fast:
        np.testing.assert_array_equal(fast[k], slow[k], err_msg=k)
    assert fast["W_kernel"].shape == (6, 6, 4)
    assert np.isnan(fast["W_kernel"][1, :, 3]).all()
    np.testing.assert_array_equal(fast["W_kernel"][0], steps[0].W_kernel)


def test_stacked_mono_shapes(tmp_path: Path) -> None:
    path = tmp_path / "sm.mcap"
    write_run(path, n=4, law="stacked_mono", with_images=False)
    run = read_run(path)
    assert run.law == "stacked_mono"
    assert run.arrays["W"].shape == (4, 4, 6) and run.arrays["W_kernel"].shape == (4, 6, 2)


def test_refuses_to_overwrite(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    path.write_bytes(b"precious")
    with pytest.raises(RunExists) as err:
        McapSink(path)
    # the library speaks Python (the CLI says --force: tests/test_cli_run.py)
    assert isinstance(err.value, BadInput) and "force=True" in str(err.value) and "--" not in str(err.value)
    assert err.value.path == path
    assert path.read_bytes() == b"precious"
    write_run(path, n=3, with_images=False, force=True)
    assert read_run(path).n_steps == 3


def test_bad_options() -> None:
    for kw in ({"image_format": "gif"}, {"image_every": 0}, {"jpeg_quality": 101}, {"jpeg_quality": 2.5},
               {"flush_interval": float("nan")}, {"chunk_size": 10}, {"queue_size": 0}):
        with pytest.raises(ValueError):
            McapSink("unused.mcap", **kw)


def test_sizes_must_stay_fixed(tmp_path: Path) -> None:
    sink = McapSink(tmp_path / "x.mcap")
    sink.begin(synthetic_metadata())
    st, ob = synthetic_step(0)
    sink.write_step(st, ob)
    st2, ob2 = synthetic_step(1, dof=6)
    with pytest.raises(ValueError, match="sizes"):
        sink.write_step(st2, ob2)
    sink.end({})


def test_plain_mcap_readers_validate_and_decode(jpeg_run) -> None:
    from mcap.reader import NonSeekingReader, make_reader
    from mcap_protobuf.decoder import DecoderFactory

    path, steps, _, _, _ = jpeg_run
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count > N
        iters = [m.iteration for _, ch, _, m in reader.iter_decoded_messages(topics=["/servo/step"])]
        assert iters == list(range(N))
        names = {s.name for s in summary.schemas.values()}
        assert {"vslog.ServoStep", "foxglove.CompressedImage", "foxglove.CameraCalibration",
                "foxglove.FrameTransforms", "foxglove.Log"} <= names
        meta = {m.name for m in reader.iter_metadata()}
        assert meta == {"vslog.run", "vslog.summary"}
    with open(path, "rb") as f:  # the linear reader checks every chunk CRC and the data-section CRC
        count = sum(1 for _ in NonSeekingReader(f, validate_crcs=True).iter_messages(log_time_order=False))
    assert count == summary.statistics.message_count


def test_foxglove_messages(jpeg_run) -> None:
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    path, _, obs, meta, _ = jpeg_run
    true = StereoRig.from_dict(meta["true_rig"])
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        calib = next(m for _, _, _, m in reader.iter_decoded_messages(topics=["/camera/right/calibration_true"]))
        tf = next(m for _, _, _, m in reader.iter_decoded_messages(topics=["/tf"]))
        img = next(m for _, _, _, m in reader.iter_decoded_messages(topics=["/camera/left/image"]))
    assert calib.frame_id == "r" and (calib.width, calib.height) == (640, 480)
    assert list(calib.K) == [true.right.fu, 0, 320, 0, true.right.fv, 240, 0, 0, 1]
    assert img.frame_id == "l" and img.format == "jpeg" and img.timestamp.ToNanoseconds() == 0
    rel = {(t.parent_frame_id, t.child_frame_id): t for t in tf.transforms}
    e_T_r = invert(obs[0].world_T["e"]) @ obs[0].world_T["r"]
    t = rel[("e", "r")].translation
    np.testing.assert_allclose([t.x, t.y, t.z], e_T_r[:3, 3], atol=1e-12)
    assert ("base", "flange") in rel and ("world", "object") in rel


def test_image_content_helper() -> None:
    a = synthetic_image(0.0, 32, 24)
    assert a.shape == (24, 32, 3) and a.dtype == np.uint8


def test_reads_files_of_other_writers(tmp_path: Path) -> None:
    """A plain mcap_protobuf writer (schemas and channels inside chunks), complete and cut."""
    from mcap_protobuf.writer import Writer

    from vslog.log.messages import step_message

    rng = np.random.default_rng(3)
    steps = [synthetic_step(i, rng=rng)[0] for i in range(40)]
    path = tmp_path / "other.mcap"
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=4096)
        for s in steps:
            t = round(s.sim_time * 1e9)
            w.write_message("/servo/step", step_message(s), log_time=t, publish_time=t)
        w.finish()
    run = read_run(path)
    assert not run.truncated and run.metadata == {}
    np.testing.assert_array_equal(run.arrays["v_cmd"], steps_to_arrays(steps)["v_cmd"])
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    part = read_run(cut)
    assert part.truncated and 0 < part.n_steps < 40
    np.testing.assert_array_equal(part.arrays["L"], steps_to_arrays(steps[: part.n_steps])["L"])
