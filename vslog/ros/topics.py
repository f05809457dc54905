"""``TOPICS.toml``: which topics of a ROS 2 bag carry what, and what the recording was.

    [left]
    image = "/stereo/left/image_raw/compressed"   # sensor_msgs/msg/CompressedImage or Image
    camera_info = "/stereo/left/camera_info"      # sensor_msgs/msg/CameraInfo
    [right]
    image = "/stereo/right/image_raw"
    camera_info = "/stereo/right/camera_info"
    [robot]
    twist = "/arm/servo/twist_cmd"         # TwistStamped or Twist: commanded twist of F_e in F_e
    twist_measured = "/arm/servo/twist"    # optional, the same convention
    joint_states = "/arm/joint_states"     # optional, sensor_msgs/msg/JointState
    [experiment]
    law = "real_stereo"
    s_star = [40.0, 0.0, -40.0, 0.0]
    baseline = 0.118        # m, when the right camera info's P has no Tx
    positioning_s = 10.0    # where the secondary phase starts, s from the first frame pair
    lambda = 1.0            # optional: the gains the controller ran with
    gamma = 0.2
    [blob]                  # optional: the colour range of the target (OpenCV HSV)
    h_lo = 3
    h_hi = 20

Everything is checked here, once: a bad file is one :class:`vslog.errors.BadInput` line.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vslog.errors import BadInput
from vslog.tomlfile import parse_toml, read_text
from vslog.vision import OBJECT_HSV, BlobDetector, HsvRange

IMAGE_TYPES = ("sensor_msgs/msg/CompressedImage", "sensor_msgs/msg/Image")
CAMERA_INFO_TYPES = ("sensor_msgs/msg/CameraInfo",)
TWIST_TYPES = ("geometry_msgs/msg/TwistStamped", "geometry_msgs/msg/Twist")
JOINT_STATE_TYPES = ("sensor_msgs/msg/JointState",)

#: role -> (table, key, accepted message types, required)
ROLES: dict[str, tuple[str, str, tuple[str, ...], bool]] = {
    "left_image": ("left", "image", IMAGE_TYPES, True),
    "left_camera_info": ("left", "camera_info", CAMERA_INFO_TYPES, True),
    "right_image": ("right", "image", IMAGE_TYPES, True),
    "right_camera_info": ("right", "camera_info", CAMERA_INFO_TYPES, True),
    "twist": ("robot", "twist", TWIST_TYPES, True),
    "twist_measured": ("robot", "twist_measured", TWIST_TYPES, False),
    "joint_states": ("robot", "joint_states", JOINT_STATE_TYPES, False),
}
_EXPERIMENT_KEYS = ("law", "s_star", "baseline", "positioning_s", "lambda", "gamma", "interaction")
_BLOB_KEYS = ("h_lo", "h_hi", "s_lo", "s_hi", "v_lo", "v_hi", "min_area")


@dataclass(frozen=True)
class Topics:
    """A parsed ``TOPICS.toml``: ``topics`` role -> topic name (optional roles may be absent),
    the experiment's settings (None: not given) and the blob detector."""

    topics: dict[str, str]
    law: str | None = None
    s_star: tuple[float, float, float, float] | None = None
    baseline: float | None = None
    positioning_s: float | None = None
    lam: float | None = None
    gamma: float | None = None
    interaction: str = "desired"
    detector: BlobDetector = field(default_factory=BlobDetector)
    source: str = "<memory>"

    def check_bag(self, bag_topics: dict[str, str | None]) -> None:
        """Every configured topic is in the bag (``bag_topics``: topic -> message type) with an
        accepted type; BadInput naming the bag's topics otherwise."""
        for role, topic in self.topics.items():
            table, key, types, _ = ROLES[role]
            if topic not in bag_topics:
                have = ", ".join(f"{t} ({m})" for t, m in sorted(bag_topics.items())) or "none"
                raise BadInput(f"{self.source}: [{table}] {key} = {topic!r} is not in the bag; its topics: {have}")
            if bag_topics[topic] not in types:
                raise BadInput(f"{self.source}: [{table}] {key} = {topic!r} carries {bag_topics[topic]}, "
                               f"expected {' or '.join(types)}")


def _number(where: str, x: Any, *, positive: bool = False) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or (positive and x <= 0):
        raise BadInput(f"{where} must be a finite number{' > 0' if positive else ''}, got {x!r}")
    return float(x)


def _table(d: dict, name: str, where: str) -> dict:
    t = d.get(name, {})
    if not isinstance(t, dict):
        raise BadInput(f"{where}: [{name}] must be a table")
    return t


def s_star_from(where: str, x: Any) -> tuple[float, float, float, float]:
    """Four desired features ``(u_l, v_l, u_r, v_r)``, px."""
    if not isinstance(x, (list, tuple)) or len(x) != 4:
        raise BadInput(f"{where} must be 4 numbers (u_l, v_l, u_r, v_r), got {x!r}")
    a, b, c, e = (_number(where, v) for v in x)
    return (a, b, c, e)


def parse_topics(text: str, source: str = "<memory>") -> Topics:
    """Parse and check the text of a ``TOPICS.toml`` (see the module docstring).

    Args:
        text: the file's TOML text.
        source: where it comes from, for messages.
    """
    d = parse_toml(text, source)
    unknown = set(d) - {"left", "right", "robot", "experiment", "blob"}
    if unknown:
        raise BadInput(f"{source}: unknown table(s) {', '.join(sorted(unknown))} "
                       "(known: left, right, robot, experiment, blob)")
    topics = _topic_names(d, source)
    exp = _table(d, "experiment", source)
    _known_keys(source, "experiment", exp, _EXPERIMENT_KEYS)
    law = exp.get("law")
    if law is not None and (not isinstance(law, str) or not law.strip()):
        raise BadInput(f"{source}: [experiment] law must be a law's name or spec (docs/laws.md), got {law!r}")
    interaction = exp.get("interaction", "desired")
    if interaction not in ("desired", "current", "mean"):
        raise BadInput(f"{source}: [experiment] interaction must be desired, current or mean, got {interaction!r}")
    opt = {k: (_number(f"{source}: [experiment] {k}", exp[k], positive=k in ("baseline", "lambda"))
               if k in exp else None) for k in ("baseline", "positioning_s", "lambda", "gamma")}
    if opt["positioning_s"] is not None and opt["positioning_s"] < 0:
        raise BadInput(f"{source}: [experiment] positioning_s must be >= 0, got {opt['positioning_s']!r}")
    s_star = s_star_from(f"{source}: [experiment] s_star", exp["s_star"]) if "s_star" in exp else None
    return Topics(topics=topics, law=law, s_star=s_star, baseline=opt["baseline"], positioning_s=opt["positioning_s"],
                  lam=opt["lambda"], gamma=opt["gamma"], interaction=interaction, detector=_detector(d, source),
                  source=source)


def _known_keys(source: str, name: str, t: dict, known: Iterable[str]) -> None:
    """Table ``[name]`` holds only the ``known`` keys (listed in this order in the message)."""
    extra = set(t) - set(known)
    if extra:
        raise BadInput(f"{source}: [{name}] has unknown key(s) {', '.join(sorted(extra))} "
                       f"(known: {', '.join(known)})")


def _topic_names(d: dict, source: str) -> dict[str, str]:
    """Role -> topic name of ``[left]``, ``[right]`` and ``[robot]`` (:data:`ROLES`): every
    required one given, each a topic name, the two images apart."""
    for table in ("left", "right", "robot"):
        _known_keys(source, table, _table(d, table, source),
                    sorted(k for _, (tb, k, _, _) in ROLES.items() if tb == table))
    topics: dict[str, str] = {}
    for role, (table, key, _, required) in ROLES.items():
        value = _table(d, table, source).get(key)
        if value is None:
            if required:
                raise BadInput(f"{source}: [{table}] {key} (a topic name) is missing")
            continue
        if not isinstance(value, str) or not value.startswith("/"):
            raise BadInput(f"{source}: [{table}] {key} must be a topic name like \"/a/b\", got {value!r}")
        topics[role] = value
    if topics["left_image"] == topics["right_image"]:
        raise BadInput(f"{source}: [left] and [right] image are the same topic {topics['left_image']!r}")
    return topics


def _detector(d: dict, source: str) -> BlobDetector:
    """The blob detector of ``[blob]``: its HSV bounds over :data:`vslog.vision.OBJECT_HSV`'s, its
    ``min_area`` (20 px without it)."""
    blob = _table(d, "blob", source)
    _known_keys(source, "blob", blob, _BLOB_KEYS)
    hsv = {}
    for k in _BLOB_KEYS[:-1]:
        if k in blob:
            x = blob[k]
            top = 179 if k.startswith("h") else 255
            if isinstance(x, bool) or not isinstance(x, int) or not 0 <= x <= top:
                raise BadInput(f"{source}: [blob] {k} must be an integer in [0, {top}] (OpenCV HSV), got {x!r}")
            hsv[k] = x
    base = OBJECT_HSV.__dict__ | hsv
    min_area = _number(f"{source}: [blob] min_area", blob["min_area"], positive=True) if "min_area" in blob else 20.0
    return BlobDetector(HsvRange(**base), min_area=min_area)


def load_topics(path: str | Path) -> Topics:
    """Read and check a ``TOPICS.toml`` file."""
    path = Path(path)
    return parse_topics(read_text(path, "topics file"), str(path))


def topics_toml(topics: dict[str, str], experiment: dict[str, Any], hsv: HsvRange = OBJECT_HSV) -> str:
    """The text of a ``TOPICS.toml`` (what the exporter writes next to a bag)."""
    lines = ["# which topics of the bag carry what (vslog import BAG --topics THIS_FILE --out DIR)"]
    for table in ("left", "right", "robot"):
        lines.append(f"[{table}]")
        for role, (tb, key, _, _) in ROLES.items():
            if tb == table and role in topics:
                lines.append(f'{key} = "{topics[role]}"')
    lines.append("[experiment]")
    for k, v in experiment.items():
        if v is None:
            continue
        if isinstance(v, str):
            lines.append(f'{k} = "{v}"')
        elif isinstance(v, (list, tuple)):
            lines.append(f"{k} = [{', '.join(repr(float(x)) for x in v)}]")
        else:
            lines.append(f"{k} = {float(v)!r}")
    lines.append("[blob]  # the target's colour, OpenCV HSV")
    lines.extend(f"{k} = {getattr(hsv, k)}" for k in _BLOB_KEYS[:-1])
    return "\n".join(lines) + "\n"
