"""The protobuf messages of the run log, built from the run's records: ``vslog.ServoStep``,
``foxglove.FrameTransforms``, ``foxglove.CameraCalibration``, and the JSON-encoded metadata."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from vslog.model.se3 import invert, matrix_to_quat_one
from vslog.step import VECTOR_FIELDS, BlobStats, ServoStep

from .schemas import FRAME_PARENTS, CameraCalibration, FrameTransforms, ServoStepMsg


def ns(t: float) -> int:
    """Sim time in seconds -> integer nanoseconds (the MCAP log time of that step)."""
    return int(round(float(t) * 1e9))


def _vec(x: Any) -> list[float]:
    return np.asarray(x, dtype=float).ravel().tolist()


def _set_blob(msg: Any, b: BlobStats) -> None:
    msg.valid = bool(b.valid)
    msg.u = float(b.u)
    msg.v = float(b.v)
    msg.area = float(b.area)
    msg.aspect_ratio = float(b.aspect_ratio)
    msg.orientation = float(b.orientation)
    msg.reason = b.reason


def _set_matrix(msg: Any, a: Any) -> tuple[int, int]:
    a = np.asarray(a, dtype=float)
    if a.ndim != 2:
        raise ValueError(f"expected a matrix, got shape {a.shape}")
    msg.rows, msg.cols = a.shape
    msg.data.extend(a.ravel().tolist())
    return a.shape


def step_message(step: ServoStep) -> Any:
    """The ``vslog.ServoStep`` protobuf message of one step."""
    m = ServoStepMsg()
    m.iteration = int(step.iteration)
    m.sim_time = float(step.sim_time)
    m.phase = int(step.phase)  # type: ignore[assignment]
    m.law = str(step.law)
    m.valid = bool(step.valid)
    m.z_hat = float(step.z_hat)
    m.z_true = float(step.z_true)
    m.W_rank = int(step.W_rank)
    for name in VECTOR_FIELDS:
        getattr(m, name).extend(_vec(getattr(step, name)))
    if step.v_jla.size:  # joint-limit avoidance on (else not on the wire: the message as it was)
        m.v_jla.extend(_vec(step.v_jla))
    if len(step.blobs) == 2:
        _set_blob(m.blob_left, step.blobs[0])
        _set_blob(m.blob_right, step.blobs[1])
        for b_l, b_r in step.extra_blobs:  # markers 1..k-1
            _set_blob(m.blobs_left.add(), b_l)
            _set_blob(m.blobs_right.add(), b_r)
    else:  # 1, 3 or 4 cameras: every blob in one field, marker-major
        m.n_cameras = len(step.blobs)
        for marker in step.marker_blobs:
            for b in marker:
                _set_blob(m.blobs.add(), b)
    _set_matrix(m.L, step.L)
    _set_matrix(m.W, step.W)
    kernel = np.asarray(step.W_kernel, dtype=float).reshape(6, -1)
    _set_matrix(m.W_kernel, kernel)
    return m


def frame_parent(name: str, present: set[str] | dict) -> str:
    """Parent of a frame on /tf: its parent in the tree if that frame is logged, else the world."""
    parent = FRAME_PARENTS.get(name, "world")
    if parent != "world" and parent not in present:
        return frame_parent(parent, present)
    return parent


#: one transform of /tf: parent, child, translation (x, y, z), rotation (x, y, z, w)
TfEntry = tuple[str, str, tuple[float, float, float], tuple[float, float, float, float]]


def _tf_entry(parent: str, name: str, T: Any) -> TfEntry:
    # scalar arithmetic on the rows: numpy's per-call overhead made /tf the log's largest cost
    rows = np.asarray(T, dtype=float).tolist()
    return parent, name, (rows[0][3], rows[1][3], rows[2][3]), matrix_to_quat_one(rows)


def tf_entries(world_T: dict[str, np.ndarray], e_T_nominal: dict[str, np.ndarray] | None = None) -> list[TfEntry]:
    """The world poses of one step as a tree of relative poses (``parent_T_child``, each
    parent's inverse computed once); ``e_T_nominal`` adds the nominal camera frames under
    ``e`` (when ``e`` is logged)."""
    inverse: dict[str, np.ndarray] = {}
    out = []
    for name, T in world_T.items():
        parent = frame_parent(name, world_T)
        if parent != "world":
            if parent not in inverse:
                inverse[parent] = invert(np.asarray(world_T[parent], dtype=float))
            T = inverse[parent] @ T
        out.append(_tf_entry(parent, name, T))
    if e_T_nominal and "e" in world_T:
        out.extend(_tf_entry("e", name, T) for name, T in e_T_nominal.items())
    return out


def _fill_tf(msg: Any, entries: list[TfEntry], t_ns: int) -> None:
    sec, nsec = divmod(t_ns, 1_000_000_000)
    for parent, name, t, q in entries:
        tr = msg.transforms.add()
        tr.timestamp.seconds, tr.timestamp.nanos = sec, nsec
        tr.parent_frame_id = parent
        tr.child_frame_id = name
        tr.translation.x, tr.translation.y, tr.translation.z = t
        tr.rotation.x, tr.rotation.y, tr.rotation.z, tr.rotation.w = q


def tf_message(world_T: dict[str, np.ndarray], t_ns: int,
               e_T_nominal: dict[str, np.ndarray] | None = None) -> Any:
    """``foxglove.FrameTransforms`` of the world poses of one step, as a tree of relative poses
    (:func:`tf_entries`)."""
    msg = FrameTransforms()
    _fill_tf(msg, tf_entries(world_T, e_T_nominal), t_ns)
    return msg


class TfEncoder:
    """The serialized ``/tf`` message of each step of one run: :func:`tf_message`'s bytes
    (tested), from one message per frame layout that is filled in again at every step (its
    submessages held, so a step sets 9 numbers per moving transform and nothing else), and the
    nominal camera frames, constant over the run, converted and set once (a step sets only their
    time stamps). One thread uses it."""

    def __init__(self, e_T_nominal: dict[str, np.ndarray] | None = None) -> None:
        self._nominal = [_tf_entry("e", name, T) for name, T in (e_T_nominal or {}).items()]
        self._layouts: dict[tuple, tuple[Any, list[tuple[Any, Any, Any]]]] = {}

    def encode(self, world_T: dict[str, np.ndarray], t_ns: int) -> bytes:
        entries = tf_entries(world_T)
        key = tuple((parent, name) for parent, name, _, _ in entries)  # "e" among them: the nominal frames follow
        layout = self._layouts.get(key)
        if layout is None:
            msg = FrameTransforms()
            _fill_tf(msg, entries + self._nominal if "e" in world_T else entries, t_ns)
            layout = self._layouts[key] = (msg, [(tr.timestamp, tr.translation, tr.rotation)
                                                 for tr in msg.transforms])
        msg, parts = layout
        sec, nsec = divmod(t_ns, 1_000_000_000)
        for (stamp, tv, rq), (_, _, t, q) in zip(parts, entries, strict=False):
            stamp.seconds, stamp.nanos = sec, nsec
            tv.x, tv.y, tv.z = t
            rq.x, rq.y, rq.z, rq.w = q
        for stamp, _, _ in parts[len(entries):]:  # the nominal frames: their poses set once, their time each step
            stamp.seconds, stamp.nanos = sec, nsec
        return msg.SerializeToString()


def calibration_message(camera: Any, frame_id: str, t_ns: int) -> Any:
    """``foxglove.CameraCalibration`` of a pinhole camera (no distortion): the principal point is
    the camera's (by default the image centre, cx = W/2, cy = H/2), from the top-left corner."""
    fx, fy = camera.fu, camera.fv
    cx, cy = getattr(camera, "cx", None), getattr(camera, "cy", None)
    cx = camera.width / 2 if cx is None else cx
    cy = camera.height / 2 if cy is None else cy
    m = CameraCalibration(frame_id=frame_id, width=int(camera.width), height=int(camera.height),
                          distortion_model="plumb_bob", D=[0.0] * 5,
                          K=[fx, 0, cx, 0, fy, cy, 0, 0, 1], R=[1, 0, 0, 0, 1, 0, 0, 0, 1],
                          P=[fx, 0, cx, 0, 0, fy, cy, 0, 0, 0, 1, 0])
    m.timestamp.seconds, m.timestamp.nanos = divmod(t_ns, 1_000_000_000)
    return m


def _json_default(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, (Path, os.PathLike)):
        return os.fspath(x)
    if hasattr(x, "to_dict"):
        return x.to_dict()
    raise TypeError(f"metadata value of type {type(x).__name__} is not JSON-serializable")


def encode_metadata(d: Mapping[str, Any]) -> dict[str, str]:
    """MCAP metadata is string -> string: one key per top-level entry, values JSON-encoded."""
    return {str(k): json.dumps(v, default=_json_default, allow_nan=True) for k, v in d.items()}
