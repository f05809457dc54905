"""``vslog.RunMetadata``: its keys are the ones docs/log-format.md lists, and what every writer of
a run log stores (``vslog run``'s loop, one's own loop, ``vslog import``, ``vslog replay``) has
those keys with those types, as read back from the file."""

from __future__ import annotations

import re
import types
import typing
from pathlib import Path
from typing import Any

import pytest

from vslog.control import RealStereoLaw
from vslog.log import McapSink, read_run
from vslog.loop import loop_metadata, loop_step
from vslog.model import StereoRig
from vslog.replay import replay_run
from vslog.ros import import_bag, load_topics
from vslog.run_metadata import ImportedFrames, ImportedRecord, LogSettings, ReplayRecord, RunMetadata
from vslog.scenario import load_scenario
from vslog_sim import ExperimentConfig, KinematicBackend, run_experiment

from .rosbag_fixtures import topics_file, write_bag

ROOT = Path(__file__).resolve().parents[1]


def _metadata_section() -> str:
    text = (ROOT / "docs" / "log-format.md").read_text(encoding="utf-8")
    return text.split("## Metadata records", 1)[1].split("\n## ", 1)[0]


def _bullet(section: str, name: str) -> str:
    """The bullet of docs/log-format.md's metadata section that starts with ``**`name`**``."""
    m = re.search(rf"^- (?:<a [^>]*></a>)?\*\*`{name}`\*\*(.*?)(?=^- |\Z)", section, re.S | re.M)
    assert m, f"docs/log-format.md has no bullet for {name}"
    return m.group(1)


def _keys(td: Any) -> set[str]:
    return set(typing.get_type_hints(td))


@pytest.mark.parametrize("td, bullet", [(RunMetadata, "vslog.run"), (LogSettings, "vslog.run"),
                                        (ImportedRecord, "imported"), (ImportedFrames, "imported"),
                                        (ReplayRecord, "replay")])
def test_every_typed_key_is_documented(td, bullet):
    section = _metadata_section()
    text = _bullet(section, bullet)
    if td is RunMetadata:  # the keys documented in bullets of their own
        text += "".join(f"`{k}`" for k in ("law_plugin", "imported", "replay") if _bullet(section, k) != "")
    documented = set(re.findall(r"`([A-Za-z_][A-Za-z0-9_]*)`", text))
    assert _keys(td) <= documented, sorted(_keys(td) - documented)


def test_the_check_below_can_fail():
    with pytest.raises(AssertionError, match="seed"):
        _conforms({"law": "x", "seed": "7"}, RunMetadata, "m")
    with pytest.raises(AssertionError, match="unknown"):
        _conforms({"law": "x", "unknown": 1}, RunMetadata, "m")
    with pytest.raises(AssertionError, match="frames"):
        _conforms({"source_bag": "b", "topics": {}, "ground_truth": False, "frame_period_s": None,
                   "first_pair_stamp_ns": 0, "blob_hsv": {}, "blob_min_area": 20.0}, ImportedRecord, "m")


def _conforms(value: Any, hint: Any, where: str) -> None:
    """``value`` (JSON read back) is of the type ``hint``: a TypedDict's keys (all of its required
    ones, none it does not declare), ``X | None``, ``dict[K, V]``, ``list[T]``, a plain type."""
    if typing.is_typeddict(hint):
        assert isinstance(value, dict), f"{where}: {value!r} is not a JSON object"
        hints = typing.get_type_hints(hint)
        assert set(value) <= set(hints), f"{where}: keys not in {hint.__name__}: {sorted(set(value) - set(hints))}"
        missing = set(hint.__required_keys__) - set(value)
        assert not missing, f"{where}: {hint.__name__} needs {sorted(missing)}"
        for k, v in value.items():
            _conforms(v, hints[k], f"{where}.{k}")
        return
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        errors = []
        for option in args:
            try:
                _conforms(value, option, where)
                return
            except AssertionError as exc:
                errors.append(str(exc))
        raise AssertionError("; ".join(errors))
    if hint is type(None):
        assert value is None, f"{where}: {value!r} is not null"
    elif origin is dict:
        assert isinstance(value, dict), f"{where}: {value!r} is not a JSON object"
        for k, v in value.items():
            _conforms(k, args[0], f"{where} key")
            _conforms(v, args[1], f"{where}.{k}")
    elif origin is list:
        assert isinstance(value, list), f"{where}: {value!r} is not a list"
        for i, v in enumerate(value):
            _conforms(v, args[0], f"{where}[{i}]")
    elif hint is Any:
        pass
    elif hint is float:
        assert isinstance(value, (int, float)) and not isinstance(value, bool), f"{where}: {value!r} is not a number"
    else:
        assert isinstance(value, hint) and not (hint is int and isinstance(value, bool)), \
            f"{where}: {value!r} is not a {hint.__name__}"


@pytest.fixture(scope="module")
def logs(tmp_path_factory) -> dict[str, Path]:
    """A log of each writer: the experiment loop, one's own loop, an import, a replay of the import."""
    d = tmp_path_factory.mktemp("meta")
    sc = load_scenario("rough")
    with McapSink(d / "run.mcap") as sink:
        run_experiment(KinematicBackend(sc), sc, ExperimentConfig(positioning_steps=5, secondary_steps=5), [sink])
    law = RealStereoLaw(StereoRig(), (40.0, 0.0, -40.0, 0.0))
    with McapSink(d / "own.mcap", image_format="none") as sink:
        sink.begin(loop_metadata(law, dt=1 / 30, positioning_steps=3, seed=4))
        for k in range(3):
            s = (41.0 - k, 0.5, -39.0, 0.5)
            sink.write_step(*loop_step(law, law.command(s), iteration=k, sim_time=k / 30, s=s))
    bag = d / "bag"
    imported = import_bag(bag, load_topics(topics_file(d / "t.toml", write_bag(bag, n=6))), d / "imported",
                          images=False).path
    replayed = replay_run(imported, "stacked_mono", d / "replay").path
    return {"run": d / "run.mcap", "own": d / "own.mcap", "imported": imported, "replay": replayed}


@pytest.mark.parametrize("which", ["run", "own", "imported", "replay"])
def test_what_each_writer_stores_is_a_run_metadata(logs, which):
    meta = read_run(logs[which]).metadata
    _conforms(meta, RunMetadata, which)
    assert {"law", "config", "nominal_rig", "versions", "log"} <= set(meta)
    assert ("imported" in meta) == (which == "imported") and ("replay" in meta) == (which == "replay")
