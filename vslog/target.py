"""Targets: the k coloured markers on the object the rig servoes on (docs/targets.md).

A target is data (TOML): each marker is a position in the **object frame** and a colour name;
colours are HSV boxes (OpenCV ranges, used by the vision to label markers) with the RGB the
simulator paints them in. Four ship with vslog (``point``, ``pair``, ``triangle``, ``square``)
and users add their own by path.

The object frame is world-aligned (z up); at the start pose the rig looks along its +x, so in
``F_e`` (x right, y down, z forward) its axes are the columns of :data:`E_R_O_START`.

Desired features. One marker: ``s*`` is ``--s-star`` as given (the paper's experiment). Several:
the object origin at the point ``--s-star`` implies (triangulated with the nominal rig; for the
default ``(40, 0, -40, 0)``: centred on the rig axis at ``b Fu / 80 = 0.4425`` m), its axes as at
the start (turned by ``[desired] rotation_deg`` if given), every marker projected through the
nominal rig: ``s*_i = project_nominal(p*_o + e_R_o m_i)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from .errors import BadInput
from .model import Rig, so3_exp, triangulate
from .tomlfile import parse_toml, read_text

SHIPPED = ("point", "pair", "triangle", "square")

#: Axes of the object frame (world-aligned: x away from the rig, y left, z up) in ``F_e`` at the
#: start pose (columns): object x = e z, object y = -e x, object z = -e y.
E_R_O_START = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
E_R_O_START.setflags(write=False)

#: Markers closer than this (object frame, metres) are "coincident": the vision could not tell them apart.
MIN_SEPARATION_M = 1e-3


@dataclass(frozen=True)
class Colour:
    """A marker colour: the RGB it is painted in (0..1) and the OpenCV HSV box that finds it
    (``h`` in [0, 180), ``s``, ``v`` in [0, 255]; ``h_lo > h_hi`` wraps through 0)."""

    name: str
    rgb: tuple[float, float, float]
    hsv: tuple[int, int, int, int, int, int]  # h_lo, h_hi, s_lo, s_hi, v_lo, v_hi


#: Built-in colours. Hues are far apart (>= 25 OpenCV units) so that the boxes never overlap;
#: orange is the paper object's colour and keeps its range (3..20).
COLOURS: dict[str, Colour] = {c.name: c for c in (
    Colour("orange", (1.0, 0.35, 0.0), (3, 20, 120, 255, 40, 255)),
    Colour("yellow", (1.0, 0.9, 0.0), (24, 36, 120, 255, 40, 255)),
    Colour("green", (0.05, 0.8, 0.1), (50, 75, 120, 255, 40, 255)),
    Colour("blue", (0.05, 0.25, 1.0), (105, 125, 120, 255, 40, 255)),
    Colour("magenta", (0.9, 0.0, 0.8), (145, 165, 120, 255, 40, 255)),
)}


class TargetError(BadInput):
    """A target file that cannot be read or holds a bad value."""


@dataclass(frozen=True)
class Marker:
    name: str
    position_o: np.ndarray  # (3,) in the object frame, metres
    colour: Colour


@dataclass(frozen=True)
class Target:
    name: str
    description: str
    markers: tuple[Marker, ...]
    desired_object_in_e: np.ndarray | None  # (3,) or None: the point --s-star implies
    desired_rotation_deg: np.ndarray  # (3,) rotation vector applied to the object axes at the desired pose
    source: str  # the TOML text (logged verbatim in the run metadata)

    @property
    def k(self) -> int:
        return len(self.markers)

    def points_o(self) -> np.ndarray:
        """(k, 3) marker positions in the object frame."""
        return np.stack([m.position_o for m in self.markers])

    def points_e(self, object_in_e, e_R_o: np.ndarray = E_R_O_START) -> np.ndarray:
        """(k, 3) marker positions in ``F_e``.

        Args:
            object_in_e: the object origin in ``F_e``, m, (3,).
            e_R_o: the object's axes in ``F_e`` (columns), 3x3.
        """
        return np.asarray(object_in_e, dtype=float) + self.points_o() @ np.asarray(e_R_o).T

    def desired_points_e(self, rig: Rig, s_star) -> np.ndarray:
        """(k, 3) the markers in ``F_e`` at the desired pose (module docstring).

        Args:
            rig: the nominal rig.
            s_star: the desired features of the object point (``--s-star``), px: its first 4
                are triangulated unless the target gives ``[desired] object_in_e_m``.
        """
        s_star = np.asarray(s_star, dtype=float)
        origin = (self.desired_object_in_e if self.desired_object_in_e is not None
                  else triangulate(rig, s_star[:4]))
        return self.points_e(origin, so3_exp(np.deg2rad(self.desired_rotation_deg)) @ E_R_O_START)

    def desired_features(self, rig: Rig, s_star) -> np.ndarray:
        """``s*`` (4k,): ``s_star`` itself for one marker, else the markers' nominal projection at the desired pose.

        Args:
            rig: the nominal rig.
            s_star: the desired features of the object point (``--s-star``), px.

        Raises:
            TargetError: a marker would be behind a camera or outside an image there.
        """
        s_star = np.asarray(s_star, dtype=float)
        if self.k == 1:
            return s_star.copy()
        p = self.desired_points_e(rig, s_star)
        check_in_view(self, rig, p, "at the desired pose")
        return rig.project(p).reshape(-1)

    def to_dict(self) -> dict:
        return {"name": self.name, "description": self.description, "k": self.k,
                "markers": [{"name": m.name, "position_m": m.position_o.tolist(), "colour": m.colour.name,
                             "rgb": list(m.colour.rgb), "hsv": list(m.colour.hsv)} for m in self.markers],
                "desired_object_in_e_m": (None if self.desired_object_in_e is None
                                          else self.desired_object_in_e.tolist()),
                "desired_rotation_deg": self.desired_rotation_deg.tolist()}


def check_markers_in_view(rig: Rig, p_e: np.ndarray, where: str, names: Sequence[str] | None = None, *,
                          error: type[BadInput] = TargetError, prefix: str = "") -> None:
    """Every point in front of every camera of ``rig`` and inside its image.

    Args:
        rig: the rig.
        p_e: the points in ``F_e``, m, (k, 3).
        where: when, for messages ("at the start", ...).
        names: the markers' names, for messages (None: ``point j``).
        error: the :class:`BadInput` class raised.
        prefix: what the messages start with (``"target NAME: "``, ...).

    Raises:
        BadInput: an ``error`` naming the marker, the camera and ``where``.
    """
    for j, p in enumerate(np.asarray(p_e, dtype=float).reshape(-1, 3)):
        marker = names[j] if names else f"point {j}"
        for cam_name, cam in zip(rig.names, rig.cameras, strict=True):
            z = float(cam.to_camera(p)[2])
            if z <= 0:
                raise error(f"{prefix}marker {marker!r} is behind camera {cam_name!r} {where} (z = {z:.3g} m)")
            uv, _ = cam.project(p)
            if not cam.in_image(uv):
                raise error(f"{prefix}marker {marker!r} is outside camera {cam_name!r}'s image {where} "
                            f"(u, v = {uv[0]:.0f}, {uv[1]:.0f} px from the principal point)")


def check_in_view(target: Target, rig: Rig, p_e: np.ndarray, where: str) -> None:
    """Every marker of ``target`` in view (:func:`check_markers_in_view`).

    Args:
        target: the target (its name and its markers' names for messages).
        rig: the rig.
        p_e: the markers in ``F_e``, m, (k, 3).
        where: when, for messages ("at the desired pose", ...).

    Raises:
        TargetError: naming the target, the marker and the camera.
    """
    check_markers_in_view(rig, p_e, where, [m.name for m in target.markers], prefix=f"target {target.name}: ")


def load_target(name_or_path: str | Path) -> Target:
    """A shipped target by name or a TOML file by path."""
    key = str(name_or_path)
    if key in SHIPPED:
        return parse_target(resources.files("vslog.data.targets").joinpath(f"{key}.toml").read_text(), key)
    path = Path(key)
    if not path.exists():
        raise TargetError(f"target {key!r}: not one of {', '.join(SHIPPED)} and no such file")
    return parse_target(read_text(path, "target", TargetError), str(path))


def _numbers(value, n: int, where: str, origin: str, integer: bool = False) -> list[float]:
    kinds = (int,) if integer else (int, float)
    if not (isinstance(value, list) and len(value) == n
            and all(isinstance(x, kinds) and not isinstance(x, bool) and math.isfinite(x) for x in value)):
        what = "integers" if integer else "finite numbers"
        raise TargetError(f"{origin}: {where} must be {n} {what}, got {value!r}")
    return [float(x) for x in value]


def _colours(d: dict, origin: str) -> dict[str, Colour]:
    out = dict(COLOURS)
    table = d.get("colours", {})
    if not isinstance(table, dict):
        raise TargetError(f"{origin}: [colours] must be a table")
    for name, c in table.items():
        if not isinstance(c, dict) or set(c) - {"rgb", "hsv"}:
            raise TargetError(f"{origin}: [colours.{name}] takes rgb and hsv only, got {c!r}")
        base = out.get(name)
        if base is None and not {"rgb", "hsv"} <= set(c):
            raise TargetError(f"{origin}: new colour {name!r} needs both rgb and hsv")
        rgb = _numbers(c["rgb"], 3, f"colours.{name}.rgb", origin) if "rgb" in c else list(base.rgb)  # type: ignore[union-attr]
        hsv = _numbers(c["hsv"], 6, f"colours.{name}.hsv", origin, integer=True) if "hsv" in c else list(base.hsv)  # type: ignore[union-attr]
        if not all(0 <= x <= 1 for x in rgb):
            raise TargetError(f"{origin}: colours.{name}.rgb must lie in [0, 1], got {rgb}")
        h_lo, h_hi, s_lo, s_hi, v_lo, v_hi = (int(x) for x in hsv)
        if not (0 <= h_lo < 180 and 0 <= h_hi < 180 and 0 <= s_lo <= s_hi <= 255 and 0 <= v_lo <= v_hi <= 255):
            raise TargetError(f"{origin}: colours.{name}.hsv must be h_lo, h_hi in [0, 180), "
                              f"0 <= s_lo <= s_hi <= 255, 0 <= v_lo <= v_hi <= 255; got {hsv}")
        out[name] = Colour(name, (rgb[0], rgb[1], rgb[2]), (h_lo, h_hi, s_lo, s_hi, v_lo, v_hi))
    return out


def parse_target(text: str, origin: str = "<string>") -> Target:
    """A target from its TOML text (format: docs/targets.md); every check is a :class:`TargetError`."""
    d = parse_toml(text, origin, TargetError)
    unknown = set(d) - {"name", "description", "marker", "colours", "desired"}
    if unknown:
        raise TargetError(f"{origin}: unknown key(s) {sorted(unknown)}")
    colours = _colours(d, origin)
    raw = d.get("marker", [])
    if not isinstance(raw, list) or not raw:
        raise TargetError(f"{origin}: a target needs at least one [[marker]]")
    markers = []
    for i, m in enumerate(raw):
        if not isinstance(m, dict):
            raise TargetError(f"{origin}: marker {i} must be a table")
        bad = set(m) - {"name", "position_m", "colour"}
        if bad:
            raise TargetError(f"{origin}: unknown key(s) {sorted(bad)} in marker {i}")
        if "position_m" not in m or "colour" not in m:
            raise TargetError(f"{origin}: marker {i} needs position_m and colour")
        c = m["colour"]
        if c not in colours:
            raise TargetError(f"{origin}: marker {i}: unknown colour {c!r} (known: {', '.join(sorted(colours))}; "
                              "define others under [colours.NAME])")
        position = np.array(_numbers(m["position_m"], 3, f"marker {i} position_m", origin))
        markers.append(Marker(str(m.get("name", f"m{i}")), position, colours[c]))
    for i in range(len(markers)):
        for j in range(i):
            if np.linalg.norm(markers[i].position_o - markers[j].position_o) < MIN_SEPARATION_M:
                raise TargetError(f"{origin}: markers {markers[j].name!r} and {markers[i].name!r} coincide "
                                  f"(closer than {MIN_SEPARATION_M * 1e3:g} mm)")
            if markers[i].colour.name == markers[j].colour.name:
                raise TargetError(f"{origin}: markers {markers[j].name!r} and {markers[i].name!r} share the colour "
                                  f"{markers[i].colour.name!r}: the vision labels markers by colour")
    if len({m.name for m in markers}) != len(markers):
        raise TargetError(f"{origin}: marker names must be distinct")
    des = d.get("desired", {})
    if not isinstance(des, dict) or set(des) - {"object_in_e_m", "rotation_deg"}:
        raise TargetError(f"{origin}: [desired] takes object_in_e_m and rotation_deg only")
    origin_e = (np.array(_numbers(des["object_in_e_m"], 3, "desired.object_in_e_m", origin))
                if "object_in_e_m" in des else None)
    rot = np.array(_numbers(des.get("rotation_deg", [0, 0, 0]), 3, "desired.rotation_deg", origin))
    return Target(name=str(d.get("name", Path(origin).stem)), description=str(d.get("description", "")),
                  markers=tuple(markers), desired_object_in_e=origin_e, desired_rotation_deg=rot, source=text)
