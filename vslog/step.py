"""The records that flow through a run: what a backend observes, and what a step logs.

These are the contract between the simulators (``sim``), the controller (``vslog.control``),
the log (``vslog.log``) and the offline analysis (``analysis``).
"""

from __future__ import annotations

import enum
import math
import threading
from dataclasses import dataclass, field
from itertools import chain
from operator import attrgetter
from typing import NamedTuple

import numpy as np


class Phase(enum.IntEnum):
    """Phase of the experiment (paper section 4): positioning, then the secondary task."""

    POSITIONING = 1
    SECONDARY = 2

    @property
    def label(self) -> str:
        return self.name.lower()


class BlobStats(NamedTuple):
    """One camera's colour blob: centroid in pixels from the principal point (u right, v down),
    area in px^2, aspect ratio (minor/major axis, <= 1), major-axis orientation in radians
    (from the image u axis, toward +v). ``valid`` is False when the blob is lost."""

    valid: bool
    u: float = float("nan")
    v: float = float("nan")
    area: float = 0.0
    aspect_ratio: float = float("nan")
    orientation: float = float("nan")
    reason: str = ""  # why it is not valid: "missing", "too small", "touches border", ...

    # a NamedTuple (immutable, and ~5x cheaper to build than a frozen dataclass: two per step)
    @classmethod
    def lost(cls, reason: str) -> BlobStats:
        return cls(valid=False, reason=reason)


_VALID = attrgetter("valid")


@dataclass
class Observation:
    """What a backend returns after each step (and at reset).

    ``s`` are the measured features through the *true* cameras (pixels from the principal
    point; one pixel pair per camera per marker, 4 per marker on a stereo rig), ``blobs`` the
    per-camera blob statistics of the first marker (one per camera, rig order), ``extra_blobs``
    those of markers 1..k-1 (empty for one point), ``p_e_true`` the object point(s) in ``F_e``
    (ground truth, 3 per marker), ``v_meas`` the twist the rig actually had over the last step (in
    ``F_e``), ``world_T`` poses of named frames in the world ("base", "flange", "e", the cameras'
    frames "l", "r" or "c0", "c1", ..., "object"), ``images`` RGB uint8 (H, W, 3), top row first,
    keyed by camera frame ("l" / "r", or "c0", ...).
    A backend never modifies an image after returning it: sinks may encode it later, on their
    own threads (:meth:`encoded_image`).
    """

    sim_time: float
    s: np.ndarray
    blobs: tuple[BlobStats, ...]
    p_e_true: np.ndarray
    v_meas: np.ndarray = field(default_factory=lambda: np.zeros(6))
    q: np.ndarray = field(default_factory=lambda: np.zeros(0))
    qdot: np.ndarray = field(default_factory=lambda: np.zeros(0))
    world_T: dict[str, np.ndarray] = field(default_factory=dict)
    images: dict[str, np.ndarray] | None = None
    q_limits: np.ndarray | None = None  # (n_joints, 2) lower/upper, radians
    extra_blobs: tuple[tuple[BlobStats, ...], ...] = ()  # markers 1..k-1, one per camera each
    _encoded: dict = field(default_factory=dict, repr=False, compare=False)
    _encode_lock: threading.Lock = field(default_factory=threading.Lock, repr=False, compare=False)

    def encoded_image(self, camera: str, fmt: str = "jpeg", param: int = 90) -> bytes:
        """Camera ``camera``'s image as JPEG (``param`` = quality) or PNG (``param`` = compression),
        encoded once and shared by every sink that asks for the same format (thread-safe)."""
        key = (camera, fmt, int(param))
        with self._encode_lock:  # a second sink waits for the first one's bytes
            data = self._encoded.get(key)
            if data is None:
                from .image_codec import encode_image

                if not self.images or camera not in self.images:
                    raise KeyError(f"no image for camera {camera!r}")
                data = self._encoded[key] = encode_image(self.images[camera], fmt, param)
        return data

    @property
    def marker_blobs(self) -> tuple[tuple[BlobStats, ...], ...]:
        """Per-camera blob statistics of every marker, marker 0 first."""
        return (self.blobs, *self.extra_blobs)

    @property
    def valid(self) -> bool:
        """Every blob of every marker seen and every feature finite (on floats: the loop asks
        this every step, of a few numbers)."""
        return (all(map(_VALID, self.blobs)) and all(map(_VALID, chain.from_iterable(self.extra_blobs)))
                and all(map(math.isfinite, np.asarray(self.s, dtype=float).ravel().tolist())))


@dataclass
class ServoStep:
    """Everything the controller did at one iteration; one ``/servo/step`` message.

    Shapes, with ``n`` points, ``N`` cameras and ``m`` rows of the law's ``W``: ``s``, ``s_star``
    (2Nn,); ``e1`` (m,) or (3n,); ``L`` (2Nn, 6) the law's interaction matrix (``L_st`` for real
    stereo and ibvs, ``L_sm`` for stacked mono) as the controller evaluated it; ``W`` (m, 6);
    ``W_singular_values`` (min(m, 6),); ``W_kernel`` (6, 6 - rank) orthonormal columns;
    ``v_ker`` / ``v_range`` the components of ``v_cmd`` in ``ker W`` and its orthogonal
    complement (``v_ker + v_range == v_cmd``); twists (6,) in ``F_e``; ``blobs`` marker 0's (one
    per camera), ``extra_blobs`` markers 1..n-1; ``z_true`` marker 0's depth; ``p_e_true`` (3n,).
    ``v_jla`` (6,) the joint-limit avoidance's part of ``v_cmd``, or empty (the option off: a
    log's steps then have no ``v_jla`` array).
    """

    iteration: int
    sim_time: float
    phase: Phase
    law: str
    valid: bool
    s: np.ndarray
    s_star: np.ndarray
    e1: np.ndarray
    z_hat: float
    z_true: float
    blobs: tuple[BlobStats, ...]
    v_cmd: np.ndarray
    v_meas: np.ndarray
    v_sec: np.ndarray
    L: np.ndarray
    W: np.ndarray
    W_singular_values: np.ndarray
    W_rank: int
    W_kernel: np.ndarray
    v_ker: np.ndarray
    v_range: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    p_e_true: np.ndarray
    extra_blobs: tuple[tuple[BlobStats, ...], ...] = ()
    # the joint-limit avoidance's twist, part of v_cmd (vslog.control.joint_limits); empty when off
    v_jla: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def marker_blobs(self) -> tuple[tuple[BlobStats, ...], ...]:
        """Per-camera blob statistics of every marker, marker 0 first."""
        return (self.blobs, *self.extra_blobs)


#: :class:`ServoStep` fields that are vectors (each of one length within a run) and matrices
VECTOR_FIELDS = ("s", "s_star", "e1", "v_cmd", "v_meas", "v_sec", "W_singular_values", "v_ker", "v_range",
                 "q", "qdot", "p_e_true")
MATRIX_FIELDS = ("L", "W", "W_kernel")
#: Per-camera blob statistics, as arrays ``blob_<name>`` of shape (n, N): one column per camera in
#: rig order (stereo: 0 left, 1 right; ``reason`` is text, ``blob_reason``).
BLOB_FIELDS = ("valid", "u", "v", "area", "aspect_ratio", "orientation")


def steps_to_arrays(steps: list[ServoStep]) -> dict[str, np.ndarray]:
    """One array per :class:`ServoStep` field, stacked over steps (the analysis' input).

    ``phase`` becomes ints (:class:`Phase` values), ``blobs`` becomes ``blob_valid``,
    ``blob_u``, ... of shape (n, N); ``law`` is dropped (one law per run: see the metadata).
    With several markers, ``markers_<name>`` (n, k, N) hold every marker's blobs too.
    """
    if not steps:
        raise ValueError("steps must not be empty")
    out: dict[str, np.ndarray] = {}
    for name in ServoStep.__dataclass_fields__:
        if name in ("blobs", "law", "extra_blobs") or (name == "v_jla" and not steps[0].v_jla.size):
            continue
        col = [getattr(s, name) for s in steps]
        if name == "phase":
            out[name] = np.array([int(p) for p in col], dtype=np.int32)
        elif name in ("iteration", "W_rank"):
            out[name] = np.array(col, dtype=np.int64)
        elif name == "valid":
            out[name] = np.array(col, dtype=bool)
        else:
            out[name] = np.stack([np.asarray(c, dtype=float) for c in col])
    for f in BLOB_FIELDS:
        out[f"blob_{f}"] = np.array([[getattr(b, f) for b in s.blobs] for s in steps],
                                    dtype=bool if f == "valid" else float)
    if steps[0].extra_blobs:
        for f in BLOB_FIELDS:
            out[f"markers_{f}"] = np.array([[[getattr(b, f) for b in pair] for pair in s.marker_blobs] for s in steps],
                                           dtype=bool if f == "valid" else float)
    return out
