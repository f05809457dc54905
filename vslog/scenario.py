"""Calibration scenarios: the nominal rig the controller uses, the true rig the simulator renders
with, and the starting point of the object. Scenarios are data (TOML files); two ship with
vslog (``ideal``, ``rough``) and users add their own by path.

Two formats (docs/scenarios.md): the stereo one (``[nominal]`` with a baseline, ``[true.left]``,
``[true.right]``), which gives a :class:`vslog.model.StereoRig`, and a list of 1 to 4 cameras
(``[[camera]]``, each with its nominal pose and its ``[camera.true]`` offsets), which gives a
:class:`vslog.model.Rig`.
"""

from __future__ import annotations

import functools
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, cast

import numpy as np

from .errors import BadInput
from .model import MAX_CAMERAS, PinholeCamera, Rig, StereoRig, make_transform, so3_exp
from .tomlfile import parse_toml, read_text

SHIPPED = ("ideal", "rough")


class ScenarioError(BadInput):
    """A scenario file that cannot be read or holds a bad value (bad input: one line, exit 2)."""


#: Every table and key a scenario may hold (docs/scenarios.md): anything else is an error
#: naming it, so that a misspelt ``[true.rigth]`` cannot silently leave the ideal camera.
TOP_KEYS = ("name", "description", "nominal", "true", "start", "camera")
NOMINAL_KEYS = ("fu", "fv", "baseline", "width", "height")
NOMINAL_DEFAULTS = {"fu": 300.0, "fv": 450.0, "baseline": 0.118, "width": 640, "height": 480}
TRUE_KEYS = ("left", "right")
CAMERA_KEYS = ("position_offset_m", "rotation_offset_deg", "focal_px")
START_KEYS = ("object_in_e_m",)
#: The keys of one ``[[camera]]`` of the camera-list format, and their defaults.
LIST_CAMERA_KEYS = ("name", "fu", "fv", "principal_point_px", "width", "height", "position_m", "rotation_deg", "true")
DEFAULT_OBJECT_IN_E_M = (0.05, -0.03, 0.6)


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    nominal: Rig  # a StereoRig for the stereo format
    true: Rig
    object_in_e: np.ndarray  # start: the object point in F_e, metres
    source: str  # the TOML text it was read from (logged verbatim in the run metadata)

    def to_dict(self) -> dict:
        return {"name": self.name, "description": self.description, "nominal": self.nominal.to_dict(),
                "true": self.true.to_dict(), "object_in_e_m": self.object_in_e.tolist()}


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A shipped scenario by name (``ideal``, ``rough``) or a TOML file by path."""
    key = str(name_or_path)
    if key in SHIPPED:
        text = resources.files("vslog.data.scenarios").joinpath(f"{key}.toml").read_text(encoding="utf-8")
        origin = key
    else:
        path = Path(key)
        if not path.exists():
            raise ScenarioError(f"calibration {key!r}: not one of {', '.join(SHIPPED)} and no such file")
        text, origin = read_text(path, "calibration", ScenarioError), str(path)
    return parse_scenario(text, origin)


def scenario_table(sc: Scenario) -> dict[str, Any]:
    """The scenario's TOML table with every default written out, so that every value has a path
    (``true.right.focal_px[1]``: the keys of sweep files and of run configurations)."""
    d = tomllib.loads(sc.source)
    nom = sc.nominal
    if not isinstance(nom, StereoRig):  # a camera list: its own table, the start filled in
        return {**d, "name": sc.name, "description": sc.description,
                "start": {"object_in_e_m": [float(x) for x in sc.object_in_e]}}
    out: dict[str, Any] = {"name": sc.name, "description": sc.description,
                           "nominal": {"fu": nom.fu, "fv": nom.fv, "baseline": nom.baseline,
                                       "width": nom.width, "height": nom.height}, "true": {}}
    for side in TRUE_KEYS:
        cam = d.get("true", {}).get(side, {})
        out["true"][side] = {
            "position_offset_m": [float(x) for x in cam.get("position_offset_m", [0.0, 0.0, 0.0])],
            "rotation_offset_deg": [float(x) for x in cam.get("rotation_offset_deg", [0.0, 0.0, 0.0])],
            "focal_px": [float(x) for x in cam.get("focal_px", [nom.fu, nom.fv])]}
    out["start"] = {"object_in_e_m": [float(x) for x in sc.object_in_e]}
    return out


def parse_scenario(text: str, origin: str = "<string>") -> Scenario:
    """A scenario from its TOML text; every problem is one :class:`ScenarioError` naming the key.
    A text without a single key (an empty file, or only comments) is refused: every key has a
    default, so it would silently be the ideal rig under the file's name."""
    d = parse_toml(text, origin, ScenarioError)
    if not d:
        raise ScenarioError(f"{origin}: no key at all (an empty scenario): give at least its name "
                            f"(known keys: {', '.join(TOP_KEYS)}; the ideal rig ships as 'ideal')")
    return scenario_from_table(d, text, origin)


@functools.lru_cache(maxsize=64)
def _nominal_rig(fu: float, fv: float, baseline: float, width: float, height: float) -> StereoRig:
    """The nominal rig of these numbers, made (and validated) once: a sweep's scenarios share it
    (a rig is immutable), so that its batches see one controller rig."""
    # width and height as given: PinholeCamera checks they are whole numbers of pixels
    return StereoRig(fu=fu, fv=fv, baseline=baseline, width=cast(int, width), height=cast(int, height))


def scenario_from_table(d: dict, text: str, origin: str = "<string>") -> Scenario:
    """The scenario of a parsed table, with every check of :func:`parse_scenario`.

    A sweep builds each run's scenario from its table directly.

    Args:
        d: the parsed table.
        text: the TOML text it parses to (logged verbatim).
        origin: where the text comes from, for messages.

    Raises:
        ScenarioError: naming the key of a bad value.
    """

    def table(obj, where: str, known: tuple[str, ...]) -> dict:
        if not isinstance(obj, dict):
            raise ScenarioError(f"{origin}: [{where}] must be a table, got {obj!r}")
        unknown = sorted(set(obj) - set(known))
        if unknown:
            inside = f" in [{where}]" if where else ""
            raise ScenarioError(f"{origin}: unknown key(s) {unknown}{inside}; the known ones are {', '.join(known)}")
        return obj

    def numbers(value, n: int, where: str) -> list[float]:
        if not (isinstance(value, (list, tuple)) and len(value) == n
                and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in value)):
            raise ScenarioError(f"{origin}: {where} must be {n} numbers, got {value!r}")
        return [float(x) for x in value]

    def number(value, where: str) -> float:
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise ScenarioError(f"{origin}: {where} must be a number, got {value!r}")
        return float(value)

    try:
        table(d, "", TOP_KEYS)
        if "camera" in d:
            nominal, true = _camera_list(d, origin, table, numbers, number)
        else:
            nominal, true = _stereo(d, origin, table, numbers, number)
        start = _start(d, origin, true, table, numbers)
    except ScenarioError:
        raise
    except (ValueError, TypeError, KeyError) as exc:
        raise ScenarioError(f"{origin}: {exc}") from None
    return Scenario(name=str(d.get("name", Path(origin).stem)), description=str(d.get("description", "")),
                    nominal=nominal, true=true, object_in_e=start, source=text)


def _start(d: dict, origin: str, true: Rig, table, numbers) -> np.ndarray:
    """``[start] object_in_e_m``: the object's point in ``F_e`` (m), in front of every true camera
    and inside its image."""
    start_table = table(d.get("start", {}), "start", START_KEYS)
    start = np.asarray(numbers(start_table.get("object_in_e_m", list(DEFAULT_OBJECT_IN_E_M)), 3,
                               "start.object_in_e_m"))
    if not (np.all(np.isfinite(start)) and start[2] > 0):
        raise ScenarioError(f"{origin}: start.object_in_e_m must be 3 numbers with z > 0, got {start.tolist()}")
    for name, cam in zip(true.names, true.cameras, strict=True):
        if cam.to_camera(start)[2] <= 0:
            raise ScenarioError(f"{origin}: the start point {start.tolist()} is behind the true camera {name!r}")
    for cam in true.cameras:
        uv, _ = cam.project(start)
        if not cam.in_image(uv):
            raise ScenarioError(f"{origin}: the start point {start.tolist()} is outside a true camera's image")
    return start


def _stereo(d: dict, origin: str, table, numbers, number) -> tuple[StereoRig, StereoRig]:
    """The stereo format: ``[nominal]`` (a parallel rig with a baseline), ``[true.left]``, ``[true.right]``."""
    nom = table(d.get("nominal", {}), "nominal", NOMINAL_KEYS)
    n = {k: number(nom.get(k, v), f"nominal.{k}") for k, v in NOMINAL_DEFAULTS.items()}
    try:
        nominal = _nominal_rig(n["fu"], n["fv"], n["baseline"], n["width"], n["height"])
    except ValueError as exc:
        raise ScenarioError(f"{origin}: nominal.{exc}") from None
    cams = table(d.get("true", {}), "true", TRUE_KEYS)
    kwargs: dict[str, Any] = {}  # StereoRig.perturbed's keywords (offsets, rotations; focal lengths or None)
    for side in TRUE_KEYS:
        c = table(cams.get(side, {}), f"true.{side}", CAMERA_KEYS)
        kwargs[f"{side}_offset_m"] = numbers(c.get("position_offset_m", [0, 0, 0]), 3,
                                             f"true.{side}.position_offset_m")
        kwargs[f"{side}_rotation_deg"] = numbers(c.get("rotation_offset_deg", [0, 0, 0]), 3,
                                                 f"true.{side}.rotation_offset_deg")
        kwargs[f"{side}_f"] = (numbers(c["focal_px"], 2, f"true.{side}.focal_px") if "focal_px" in c else None)
    return nominal, StereoRig.perturbed(nominal, **kwargs)


def _camera_list(d: dict, origin: str, table, numbers, number) -> tuple[Rig, Rig]:
    """The camera-list format: 1 to 4 ``[[camera]]`` tables, each a nominal camera and its true offsets."""
    for key in ("nominal", "true"):
        if key in d:
            raise ScenarioError(f"{origin}: [{key}] belongs to the stereo format; with [[camera]] each camera "
                                "holds its own pose and [camera.true] offsets")
    raw = d["camera"]
    if not isinstance(raw, list) or not 1 <= len(raw) <= MAX_CAMERAS:
        n = len(raw) if isinstance(raw, list) else "not a list of"
        raise ScenarioError(f"{origin}: [[camera]] must be 1 to {MAX_CAMERAS} cameras, got {n}")
    nominal_cams, names, offsets = [], [], []
    for i, c in enumerate(raw):
        where = f"camera[{i}]"
        c = table(c, where, LIST_CAMERA_KEYS)
        name = c.get("name", f"cam{i}")
        if not isinstance(name, str):
            raise ScenarioError(f"{origin}: {where}.name must be a string, got {name!r}")
        fu, fv = number(c.get("fu", 300.0), f"{where}.fu"), number(c.get("fv", c.get("fu", 300.0)), f"{where}.fv")
        width, height = number(c.get("width", 640), f"{where}.width"), number(c.get("height", 480), f"{where}.height")
        pp = numbers(c["principal_point_px"], 2, f"{where}.principal_point_px") if "principal_point_px" in c \
            else [None, None]
        position = numbers(c.get("position_m", [0, 0, 0]), 3, f"{where}.position_m")
        rotation = numbers(c.get("rotation_deg", [0, 0, 0]), 3, f"{where}.rotation_deg")
        try:
            cam = PinholeCamera(fu, fv, make_transform(so3_exp(np.deg2rad(rotation)), np.asarray(position)),
                                cast(int, width), cast(int, height), cx=pp[0], cy=pp[1])
        except ValueError as exc:
            raise ScenarioError(f"{origin}: {where}.{exc}") from None
        tr = table(c.get("true", {}), f"{where}.true", CAMERA_KEYS)
        offsets.append({"offset_m": numbers(tr.get("position_offset_m", [0, 0, 0]), 3,
                                            f"{where}.true.position_offset_m"),
                        "rotation_deg": numbers(tr.get("rotation_offset_deg", [0, 0, 0]), 3,
                                                f"{where}.true.rotation_offset_deg"),
                        "f": numbers(tr["focal_px"], 2, f"{where}.true.focal_px") if "focal_px" in tr else None})
        nominal_cams.append(cam)
        names.append(name)
    try:
        nominal = Rig(nominal_cams, names)
    except ValueError as exc:
        raise ScenarioError(f"{origin}: [[camera]]: {exc}") from None
    try:
        true = nominal.perturbed_cameras(offsets)
    except ValueError as exc:
        raise ScenarioError(f"{origin}: [[camera]] true offsets: {exc}") from None
    return nominal, true
