"""The plain-mcap reading example of docs/log-format.md runs as written on a real log."""

from __future__ import annotations

import re
from pathlib import Path

from vslog.log import McapSink
from vslog.log.synthetic import synthetic_metadata, synthetic_run

DOC = Path(__file__).resolve().parents[1] / "docs" / "log-format.md"


def _example() -> str:
    text = DOC.read_text()
    section = text.split("## Reading a run with only the `mcap` packages", 1)[1]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_plain_mcap_example_runs(tmp_path: Path, capsys) -> None:
    path = tmp_path / "run.mcap"
    sink = McapSink(path, image_every=5)
    sink.begin(synthetic_metadata())
    for st, ob in synthetic_run(20, with_images=True, width=64, height=48):
        sink.write_step(st, ob)
    sink.end({})
    code = _example()
    assert "vslog" not in code.replace('"vslog.run"', "")  # only the mcap packages
    namespace: dict = {"path": str(path)}
    exec(compile(code, str(DOC), "exec"), namespace)
    assert namespace["s"].shape == (20, 4) and namespace["W_last"].shape == (3, 6)
    assert "real_stereo rough 20 steps" in capsys.readouterr().out


def test_every_topic_and_field_is_documented() -> None:
    from vslog.log import schemas
    from vslog.log.proto.vslog import servo_step_pb2 as pb

    text = DOC.read_text()
    topics = [schemas.STEP_TOPIC, schemas.TF_TOPIC, schemas.EVENTS_TOPIC, *schemas.IMAGE_TOPICS.values(),
              *schemas.CALIBRATION_TOPICS.values(), *schemas.CALIBRATION_TRUE_TOPICS.values()]
    for topic in topics:
        assert f"`{topic}`" in text, topic
    for msg in (pb.ServoStep, pb.Matrix, pb.BlobStats):
        for f in msg.DESCRIPTOR.fields:
            assert f"`{f.name}`" in text, f"{msg.DESCRIPTOR.name}.{f.name}"
    for frame in ("world", "base", "flange", "e", "l", "r", "object", "l_nominal", "r_nominal"):
        assert f"`{frame}`" in text, frame


def test_truncated_example_runs(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    sink = McapSink(path, flush_interval=0.1)
    sink.begin(synthetic_metadata())
    for st, ob in synthetic_run(60):
        sink.write_step(st, ob)
    sink.end({})
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    section = DOC.read_text().split("On a truncated file", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    from mcap_protobuf.decoder import DecoderFactory

    namespace: dict = {"path": str(cut), "DecoderFactory": DecoderFactory}
    exec(compile(code, str(DOC), "exec"), namespace)
    assert 0 < len(namespace["steps"]) < 60
    assert [s.iteration for s in namespace["steps"]] == list(range(len(namespace["steps"])))
