"""``TOPICS.toml``: which topics of a ROS 2 bag carry what, and what the recording was.

The cameras come in one of two forms. A stereo pair, as ``[left]`` and ``[right]`` (its rig from
the camera infos: ``K``, and the baseline from the right ``P``'s ``Tx``)::

    [left]
    image = "/stereo/left/image_raw/compressed"   # sensor_msgs/msg/CompressedImage or Image
    camera_info = "/stereo/left/camera_info"      # sensor_msgs/msg/CameraInfo
    [right]
    image = "/stereo/right/image_raw"
    camera_info = "/stereo/right/camera_info"

or a list of 1 to 4 cameras in rig order, each with its pose in ``F_e`` (the keys of a
scenario's ``[[camera]]``, docs/scenarios.md)::

    [[camera]]
    name = "front"                          # default cam0, cam1, ...
    image = "/front/image_raw/compressed"
    camera_info = "/front/camera_info"
    position_m = [0.0, 0.0, 0.0]            # the optical centre in F_e (default: its origin)
    rotation_deg = [0.0, 0.0, 0.0]          # the rotation vector of e_R_c, deg (default: none)

Then the robot, the experiment and the target's colours::

    [robot]
    twist = "/arm/servo/twist_cmd"         # TwistStamped or Twist: commanded twist of F_e in F_e
    twist_measured = "/arm/servo/twist"    # optional, the same convention
    joint_states = "/arm/joint_states"     # optional, sensor_msgs/msg/JointState
    [experiment]
    law = "real_stereo"
    s_star = [40.0, 0.0, -40.0, 0.0]  # 2N per point: (u_0, v_0, ..., u_{N-1}, v_{N-1}), points stacked
    p_star = [0.0, 0.0, 0.5]          # one camera only: the goal's points in F_e (m), 3 per point
    depth = "desired"                 # one camera only: "desired" (default) or metres
    baseline = 0.118        # m, [left]/[right] only: when the right camera info's P has no Tx
    positioning_s = 10.0    # where the secondary phase starts, s from the first frame set
    lambda = 1.0            # optional: the gains the controller ran with
    gamma = 0.2
    [blob]                  # optional: the colour range of the target (OpenCV HSV)
    h_lo = 3
    h_hi = 20
    [[marker]]              # or, for a target of k points: each marker's colour, in order
    colour = "green"        # a built-in colour (docs/targets.md), its HSV box overridable

Everything is checked here, once: a bad file is one :class:`vslog.errors.BadInput` line.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vslog.errors import BadInput
from vslog.model import MAX_CAMERAS, make_transform, so3_exp
from vslog.model.rig import CAMERA_NAME
from vslog.step import BlobStats
from vslog.tomlfile import parse_toml, read_text
from vslog.vision import OBJECT_HSV, BlobDetector, HsvRange, MarkerDetector

IMAGE_TYPES = ("sensor_msgs/msg/CompressedImage", "sensor_msgs/msg/Image")
CAMERA_INFO_TYPES = ("sensor_msgs/msg/CameraInfo",)
TWIST_TYPES = ("geometry_msgs/msg/TwistStamped", "geometry_msgs/msg/Twist")
JOINT_STATE_TYPES = ("sensor_msgs/msg/JointState",)

#: role -> (table, key, accepted message types, required): the robot's topics
ROBOT_ROLES: dict[str, tuple[str, str, tuple[str, ...], bool]] = {
    "twist": ("robot", "twist", TWIST_TYPES, True),
    "twist_measured": ("robot", "twist_measured", TWIST_TYPES, False),
    "joint_states": ("robot", "joint_states", JOINT_STATE_TYPES, False),
}
#: The stereo form's tables, in rig order.
STEREO_SIDES = ("left", "right")
_CAMERA_KEYS = ("image", "camera_info")
_LIST_CAMERA_KEYS = ("name", "image", "camera_info", "position_m", "rotation_deg")
_TABLES = ("left", "right", "camera", "robot", "experiment", "blob", "marker")
_EXPERIMENT_KEYS = ("law", "s_star", "p_star", "depth", "baseline", "positioning_s", "lambda", "gamma",
                    "interaction")
_HSV_KEYS = ("h_lo", "h_hi", "s_lo", "s_hi", "v_lo", "v_hi")
_BLOB_KEYS = (*_HSV_KEYS, "min_area")
_MARKER_KEYS = ("colour", *_HSV_KEYS)


@dataclass(frozen=True)
class CameraTopics:
    """One camera of a ``TOPICS.toml``: its name, its topics, the table that gives it (for
    messages), and its pose in ``F_e`` (None in the stereo form: from the camera infos).

    Attributes:
        name: the camera's name (``left``, ``right`` in the stereo form).
        image: its image topic.
        camera_info: its camera-info topic.
        table: ``[left]``, or ``[[camera]] 0`` ..., for messages.
        position_m: its optical centre in ``F_e``, m.
        rotation_deg: the rotation vector of ``e_R_c``, deg.
    """

    name: str
    image: str
    camera_info: str
    table: str
    position_m: tuple[float, float, float] | None = None
    rotation_deg: tuple[float, float, float] | None = None

    @property
    def e_T_c(self) -> np.ndarray | None:
        """The pose in ``F_e`` (4x4), None in the stereo form."""
        if self.position_m is None or self.rotation_deg is None:
            return None
        return make_transform(so3_exp(np.deg2rad(np.asarray(self.rotation_deg, dtype=float))),
                              np.asarray(self.position_m, dtype=float))

    @property
    def roles(self) -> dict[str, str]:
        """``<name>_image`` and ``<name>_camera_info`` -> topic (the run metadata's roles)."""
        return {f"{self.name}_image": self.image, f"{self.name}_camera_info": self.camera_info}


@dataclass(frozen=True)
class Topics:
    """A parsed ``TOPICS.toml``: the cameras in rig order, ``topics`` role -> topic name (the
    cameras' ``<name>_image``, ``<name>_camera_info`` and the robot's; optional roles may be
    absent), the experiment's settings (None: not given) and the blob detector.

    Attributes:
        stereo: the ``[left]``/``[right]`` form (a :class:`vslog.model.StereoRig`); False: a
            ``[[camera]]`` list (a :class:`vslog.model.Rig`).
        markers: the HSV boxes of a target's k > 1 markers, in order (empty: one point, the
            colour of ``detector``).
    """

    topics: dict[str, str]
    cameras: tuple[CameraTopics, ...]
    stereo: bool = True
    law: str | None = None
    s_star: tuple[float, ...] | None = None
    p_star: tuple[float, ...] | None = None
    depth: str | float | None = None
    baseline: float | None = None
    positioning_s: float | None = None
    lam: float | None = None
    gamma: float | None = None
    interaction: str = "desired"
    detector: BlobDetector = field(default_factory=BlobDetector)
    markers: tuple[HsvRange, ...] = ()
    source: str = "<memory>"

    @property
    def n_points(self) -> int:
        """k: the markers whose blobs make the features (1 without ``[[marker]]``)."""
        return max(1, len(self.markers))

    def blob_finder(self):
        """``rgb -> (BlobStats, ...)``: the k markers' blobs of a frame, in order."""
        if not self.markers:
            detector = self.detector
            return lambda rgb: (detector(rgb),)
        markers = MarkerDetector(self.markers, self.detector.min_area)

        def find(rgb: np.ndarray) -> tuple[BlobStats, ...]:
            return markers(rgb)
        return find

    def check_bag(self, bag_topics: dict[str, str | None]) -> None:
        """Every configured topic is in the bag (``bag_topics``: topic -> message type) with an
        accepted type; BadInput naming the bag's topics otherwise."""
        wanted: list[tuple[str, str, str, tuple[str, ...]]] = [
            (cam.table, key, getattr(cam, key), IMAGE_TYPES if key == "image" else CAMERA_INFO_TYPES)
            for cam in self.cameras for key in _CAMERA_KEYS]
        wanted += [(f"[{table}]", key, self.topics[role], types)
                   for role, (table, key, types, _) in ROBOT_ROLES.items() if role in self.topics]
        for table, key, topic, types in wanted:
            if topic not in bag_topics:
                have = ", ".join(f"{t} ({m})" for t, m in sorted(bag_topics.items())) or "none"
                raise BadInput(f"{self.source}: {table} {key} = {topic!r} is not in the bag; its topics: {have}")
            if bag_topics[topic] not in types:
                raise BadInput(f"{self.source}: {table} {key} = {topic!r} carries {bag_topics[topic]}, "
                               f"expected {' or '.join(types)}")


def _number(where: str, x: Any, *, positive: bool = False) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or (positive and x <= 0):
        raise BadInput(f"{where} must be a finite number{' > 0' if positive else ''}, got {x!r}")
    return float(x)


def _numbers(where: str, x: Any, n: int | None, what: str) -> tuple[float, ...]:
    """A list of finite numbers, of ``n`` of them (None: any positive count)."""
    if not isinstance(x, (list, tuple)) or (len(x) != n if n is not None else not x):
        raise BadInput(f"{where} must be {n if n is not None else 'a list of'} numbers ({what}), got {x!r}")
    return tuple(_number(where, v) for v in x)


def _table(d: dict, name: str, where: str) -> dict:
    t = d.get(name, {})
    if not isinstance(t, dict):
        raise BadInput(f"{where}: [{name}] must be a table")
    return t


def _tables(d: dict, name: str, where: str) -> list[dict]:
    """The ``[[name]]`` tables (an empty list without them)."""
    t = d.get(name, [])
    if not isinstance(t, list) or not all(isinstance(x, dict) for x in t):
        raise BadInput(f"{where}: [[{name}]] must be tables, one per {name}")
    return t


def s_star_from(where: str, x: Any, n: int = 4) -> tuple[float, ...]:
    """``n`` desired features, px: ``(u_l, v_l, u_r, v_r)`` for one point on a stereo pair, 2N
    per point on N cameras."""
    what = "u_l, v_l, u_r, v_r" if n == 4 else f"2 per camera and point, px, {n} in all"
    return _numbers(where, x, n, what)


def parse_topics(text: str, source: str = "<memory>") -> Topics:
    """Parse and check the text of a ``TOPICS.toml`` (see the module docstring).

    Args:
        text: the file's TOML text.
        source: where it comes from, for messages.
    """
    d = parse_toml(text, source)
    unknown = set(d) - set(_TABLES)
    if unknown:
        raise BadInput(f"{source}: unknown table(s) {', '.join(sorted(unknown))} (known: {', '.join(_TABLES)})")
    cameras, stereo = _cameras(d, source)
    topics = {role: topic for cam in cameras for role, topic in cam.roles.items()} | _robot_topics(d, source)
    detector, markers = _detector(d, source), _markers(d, source)
    exp = _table(d, "experiment", source)
    _known_keys(source, "[experiment]", exp, _EXPERIMENT_KEYS)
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
    if opt["baseline"] is not None and not stereo:
        raise BadInput(f"{source}: [experiment] baseline is for a [left]/[right] pair whose right camera info's P "
                       "has no Tx; each [[camera]] gives its own position_m")
    k, n_cam = max(1, len(markers)), len(cameras)
    s_star = _s_star(exp, n_cam, k, source) if "s_star" in exp else None
    p_star, depth = _goal(exp, n_cam, k, source)
    return Topics(topics=topics, cameras=cameras, stereo=stereo, law=law, s_star=s_star, p_star=p_star, depth=depth,
                  baseline=opt["baseline"], positioning_s=opt["positioning_s"], lam=opt["lambda"], gamma=opt["gamma"],
                  interaction=interaction, detector=detector, markers=markers, source=source)


def _s_star(exp: dict, n_cam: int, k: int, source: str) -> tuple[float, ...]:
    """``s_star``: 2 per camera and point; a length that gives another count of points than the
    ``[[marker]]`` tables is said as such (the marker count is the file's, never guessed)."""
    where, x = f"{source}: [experiment] s_star", exp["s_star"]
    if isinstance(x, list) and x and len(x) != 2 * n_cam * k and len(x) % (2 * n_cam) == 0:
        raise BadInput(f"{where} holds {len(x)} numbers, {len(x) // (2 * n_cam)} point(s) on {n_cam} camera(s), "
                       f"but the file gives {k} marker(s) (one [[marker]] table per point; none: one point)")
    return s_star_from(where, x, 2 * n_cam * k)


def _goal(exp: dict, n_cam: int, k: int, source: str) -> tuple[tuple[float, ...] | None, str | float]:
    """``p_star`` and ``depth`` of ``[experiment]``: with one camera the goal's k points (s* gives
    no depth) and the depth at the current features (``desired`` or metres; a recording has no
    true depth); with more, p* is triangulated from s* and the depth ``estimated``."""
    where = f"{source}: [experiment]"
    depth = exp.get("depth", "desired" if n_cam == 1 else "estimated")
    if depth == "true":
        raise BadInput(f"{where} depth = 'true': a recording has no true depth; "
                       + ("give \"desired\" (the goal's) or a depth in metres" if n_cam == 1 else
                          "with 2 or more cameras it is triangulated (\"estimated\")"))
    if n_cam == 1:
        if depth == "estimated":
            raise BadInput(f"{where} depth = 'estimated': one camera triangulates nothing; give \"desired\" "
                           "(the goal's) or a depth in metres")
        if depth != "desired":
            depth = _number(f"{where} depth", depth, positive=True)
        p_star = (_numbers(f"{where} p_star", exp["p_star"], 3 * k, f"x, y, z in F_e, m, of each of the {k} point(s)")
                  if "p_star" in exp else None)
        return p_star, depth
    if "p_star" in exp:
        raise BadInput(f"{where} p_star is for one camera: with {n_cam} the goal's points are triangulated from s_star")
    if depth != "estimated":
        raise BadInput(f"{where} depth = {depth!r} is for one camera: with {n_cam} the depth is triangulated "
                       "(\"estimated\")")
    return None, depth


def _known_keys(source: str, table: str, t: dict, known: Iterable[str]) -> None:
    """The table ``table`` (``[robot]``, ``[[camera]] 1``, ...) holds only the ``known`` keys
    (listed in this order in the message)."""
    extra = set(t) - set(known)
    if extra:
        raise BadInput(f"{source}: {table} has unknown key(s) {', '.join(sorted(extra))} "
                       f"(known: {', '.join(known)})")


def _topic(source: str, table: str, key: str, value: Any) -> str:
    if value is None:
        raise BadInput(f"{source}: {table} {key} (a topic name) is missing")
    if not isinstance(value, str) or not value.startswith("/"):
        raise BadInput(f"{source}: {table} {key} must be a topic name like \"/a/b\", got {value!r}")
    return value


def _cameras(d: dict, source: str) -> tuple[tuple[CameraTopics, ...], bool]:
    """The cameras in rig order, and whether they are the stereo form's; two forms at once, a
    count outside 1-4, two cameras at one pose or two sharing a topic are bad input."""
    listed = _tables(d, "camera", source)
    if "camera" in d and ("left" in d or "right" in d):
        raise BadInput(f"{source}: give the cameras as [left] and [right] (a stereo pair) or as [[camera]] tables, "
                       "not both")
    if "camera" in d:
        cams = _camera_list(listed, source)
    else:
        pair = []
        for side in STEREO_SIDES:
            t, table = _table(d, side, source), f"[{side}]"
            _known_keys(source, table, t, _CAMERA_KEYS)
            pair.append(CameraTopics(side, _topic(source, table, "image", t.get("image")),
                                     _topic(source, table, "camera_info", t.get("camera_info")), table))
        cams = tuple(pair)
    for key in _CAMERA_KEYS:
        seen: dict[str, str] = {}
        for cam in cams:
            topic = getattr(cam, key)
            if topic in seen:
                raise BadInput(f"{source}: {seen[topic]} and {cam.table} {key} are the same topic {topic!r}")
            seen[topic] = cam.table
    return cams, "camera" not in d


def _camera_list(listed: list[dict], source: str) -> tuple[CameraTopics, ...]:
    if not 1 <= len(listed) <= MAX_CAMERAS:
        raise BadInput(f"{source}: [[camera]] must be 1 to {MAX_CAMERAS} cameras, got {len(listed)}")
    cams: list[CameraTopics] = []
    for i, c in enumerate(listed):
        table = f"[[camera]] {i}"
        _known_keys(source, table, c, _LIST_CAMERA_KEYS)
        name = c.get("name", f"cam{i}")
        if not isinstance(name, str) or not CAMERA_NAME.fullmatch(name):
            raise BadInput(f"{source}: {table} name must be 1-32 letters, digits, '_' or '-', got {name!r}")
        if any(name == o.name for o in cams):
            raise BadInput(f"{source}: {table} name {name!r} is another camera's")
        pos = _numbers(f"{source}: {table} position_m", c.get("position_m", [0, 0, 0]), 3, "x, y, z in F_e, m")
        rot = _numbers(f"{source}: {table} rotation_deg", c.get("rotation_deg", [0, 0, 0]), 3,
                       "a rotation vector, deg")
        cam = CameraTopics(name, _topic(source, table, "image", c.get("image")),
                           _topic(source, table, "camera_info", c.get("camera_info")), table,
                           (pos[0], pos[1], pos[2]), (rot[0], rot[1], rot[2]))
        for other in cams:
            if (other.position_m, other.rotation_deg) == (cam.position_m, cam.rotation_deg):
                raise BadInput(f"{source}: cameras {other.name!r} and {name!r} are at the same pose "
                               "(position_m, rotation_deg)")
        cams.append(cam)
    return tuple(cams)


def _robot_topics(d: dict, source: str) -> dict[str, str]:
    """Role -> topic name of ``[robot]`` (:data:`ROBOT_ROLES`): every required one given."""
    robot = _table(d, "robot", source)
    _known_keys(source, "[robot]", robot, [k for _, k, _, _ in ROBOT_ROLES.values()])
    return {role: _topic(source, "[robot]", key, robot.get(key))
            for role, (_, key, _, required) in ROBOT_ROLES.items() if required or key in robot}


def _hsv(source: str, table: str, t: dict, base: HsvRange) -> HsvRange:
    """``base`` with the HSV bounds ``t`` gives, each checked."""
    hsv = {}
    for k in _HSV_KEYS:
        if k in t:
            x = t[k]
            top = 179 if k.startswith("h") else 255
            if isinstance(x, bool) or not isinstance(x, int) or not 0 <= x <= top:
                raise BadInput(f"{source}: {table} {k} must be an integer in [0, {top}] (OpenCV HSV), got {x!r}")
            hsv[k] = x
    return HsvRange(**(base.__dict__ | hsv))


def _detector(d: dict, source: str) -> BlobDetector:
    """The blob detector of ``[blob]``: its HSV bounds over :data:`vslog.vision.OBJECT_HSV`'s, its
    ``min_area`` (20 px without it)."""
    blob = _table(d, "blob", source)
    _known_keys(source, "[blob]", blob, _BLOB_KEYS)
    if "marker" in d and set(blob) - {"min_area"}:
        raise BadInput(f"{source}: [blob] {', '.join(sorted(set(blob) - {'min_area'}))}: with [[marker]] tables "
                       "each marker gives its colour; [blob] holds only min_area")
    min_area = _number(f"{source}: [blob] min_area", blob["min_area"], positive=True) if "min_area" in blob else 20.0
    return BlobDetector(_hsv(source, "[blob]", blob, OBJECT_HSV), min_area=min_area)


def _markers(d: dict, source: str) -> tuple[HsvRange, ...]:
    """The HSV boxes of the ``[[marker]]`` tables, in order: a built-in ``colour``'s box (the
    object's orange without one) with the bounds the table overrides."""
    from vslog.target import COLOURS

    listed = _tables(d, "marker", source)
    if "marker" in d and not listed:
        raise BadInput(f"{source}: [[marker]] must hold one table per marker, got none")
    out = []
    for i, m in enumerate(listed):
        _known_keys(source, f"[[marker]] {i}", m, _MARKER_KEYS)
        colour = m.get("colour")
        if colour is not None and colour not in COLOURS:
            raise BadInput(f"{source}: [[marker]] {i} colour must be one of {', '.join(COLOURS)}, got {colour!r}")
        base = OBJECT_HSV if colour is None else HsvRange(*COLOURS[colour].hsv)
        out.append(_hsv(source, f"[[marker]] {i}", m, base))
    return tuple(out)


def load_topics(path: str | Path) -> Topics:
    """Read and check a ``TOPICS.toml`` file."""
    path = Path(path)
    return parse_topics(read_text(path, "topics file"), str(path))


def _value(v: Any) -> str:
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, (list, tuple)):
        return f"[{', '.join(repr(float(x)) for x in v)}]"
    return repr(float(v))


def topics_toml(topics: dict[str, str], experiment: dict[str, Any], hsv: HsvRange | tuple[HsvRange, ...] = OBJECT_HSV,
                cameras: list[dict[str, Any]] | None = None) -> str:
    """The text of a ``TOPICS.toml`` (what the exporter writes next to a bag).

    Args:
        topics: role -> topic: the stereo form's ``left_image`` ... and the robot's.
        experiment: the ``[experiment]`` keys (None values left out).
        hsv: the target's colour (``[blob]``), or its k > 1 markers' (``[[marker]]`` tables).
        cameras: the ``[[camera]]`` tables (``name``, ``image``, ``camera_info``, ``position_m``,
            ``rotation_deg``), in rig order; None: the stereo form's ``[left]`` and ``[right]``.
    """
    lines = ["# which topics of the bag carry what (vslog import BAG --topics THIS_FILE --out DIR)"]
    if cameras is None:
        for side in STEREO_SIDES:
            lines.append(f"[{side}]")
            lines.extend(f'{key} = "{topics[f"{side}_{key}"]}"' for key in _CAMERA_KEYS)
    else:
        for cam in cameras:
            lines.append("[[camera]]")
            lines.extend(f"{k} = {_value(cam[k])}" for k in _LIST_CAMERA_KEYS if k in cam)
    lines.append("[robot]")
    lines.extend(f'{key} = "{topics[role]}"' for role, (_, key, _, _) in ROBOT_ROLES.items() if role in topics)
    lines.append("[experiment]")
    lines.extend(f"{k} = {_value(v)}" for k, v in experiment.items() if v is not None)
    if isinstance(hsv, HsvRange):
        lines.append("[blob]  # the target's colour, OpenCV HSV")
        lines.extend(f"{k} = {getattr(hsv, k)}" for k in _HSV_KEYS)
    else:
        for box in hsv:
            lines.append("[[marker]]  # a marker's colour, OpenCV HSV, in the target's order")
            lines.extend(f"{k} = {getattr(box, k)}" for k in _HSV_KEYS)
    return "\n".join(lines) + "\n"
