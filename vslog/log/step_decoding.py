"""``decode_steps``: the ``/servo/step`` payloads of a run as one numpy array per field.

The payloads, joined, parse as one ``vslog.ServoStepColumns`` message (protobuf merges
concatenated messages, and a repeated field accepts singular values on the wire), which gives
each field as one column in C; a writer that left out fields is decoded step by step instead.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

import numpy as np
from google.protobuf.message import DecodeError

from vslog.step import BLOB_FIELDS, MATRIX_FIELDS, VECTOR_FIELDS

from .errors import LogError
from .schemas import ServoStepColumns, ServoStepMsg

_SCALARS = {"iteration": np.int64, "sim_time": float, "phase": np.int32, "valid": bool, "z_hat": float,
            "z_true": float, "W_rank": np.int64}


def decode_steps(datas: list[bytes], *, fast: bool = True) -> tuple[dict[str, np.ndarray], str]:
    """``/servo/step`` payloads -> (arrays, law). ``fast`` decodes all steps as one
    ``ServoStepColumns`` message; it falls back to decoding step by step when the columns do not
    line up (a writer that left out fields)."""
    try:
        if fast and datas:
            out = _decode_columns(datas)
            if out is not None:
                return out
        return _decode_each(datas)
    except DecodeError as exc:
        raise LogError(f"a {ServoStepMsg.DESCRIPTOR.full_name} message does not decode ({exc})") from None


def _decode_columns(datas: list[bytes]) -> tuple[dict[str, np.ndarray], str] | None:
    """All steps as one ``ServoStepColumns`` message; None when a column does not hold one value
    (or one vector, one matrix, one blob per camera) per step, or the steps name two laws."""
    n = len(datas)
    c = ServoStepColumns.FromString(b"".join(datas))
    first = ServoStepMsg.FromString(datas[0])
    a: dict[str, np.ndarray] = {}
    blobs = _camera_blob_columns if first.HasField("n_cameras") else _stereo_blob_columns
    if (_scalar_columns(a, c, n) and _vector_columns(a, c, first, n) and _matrix_columns(a, c, n)
            and blobs(a, c, first, n) and len(c.law) == n and len(set(c.law)) <= 1):
        return a, first.law
    return None


def _scalar_columns(a: dict[str, np.ndarray], c: ServoStepColumns, n: int) -> bool:
    for name, dtype in _SCALARS.items():
        col = np.array(getattr(c, name), dtype=dtype)
        if len(col) != n:
            return False
        a[name] = col
    return True


def _vector_columns(a: dict[str, np.ndarray], c: ServoStepColumns, first: ServoStepMsg, n: int) -> bool:
    """The vectors, each as wide as the first step's; ``v_jla`` (6) in every step or in none."""
    for name in VECTOR_FIELDS:
        col = np.array(getattr(c, name), dtype=float)
        width = len(getattr(first, name))
        if len(col) != n * width:
            return False
        a[name] = col.reshape(n, width)
    jla = np.array(c.v_jla, dtype=float)
    if len(jla) not in (0, 6 * n):
        return False
    if len(jla):
        a["v_jla"] = jla.reshape(n, 6)
    return True


def _matrix_columns(a: dict[str, np.ndarray], c: ServoStepColumns, n: int) -> bool:
    for name in MATRIX_FIELDS:
        m = getattr(c, name)
        rows, cols = np.array(m.rows, dtype=np.int64), np.array(m.cols, dtype=np.int64)
        data = np.array(m.data, dtype=float)
        if len(rows) != n or len(cols) != n or len(data) != int(np.sum(rows * cols)):
            return False
        a[name] = _stack_matrices(data, rows, cols)
    return True


def _camera_blob_columns(a: dict[str, np.ndarray], c: ServoStepColumns, first: ServoStepMsg, n: int) -> bool:
    """A rig of 1, 3 or 4 cameras: ``blobs``, the same cameras and markers in every step."""
    n_cam = first.n_cameras
    per = len(first.blobs)
    if (n_cam == 0 or per % n_cam or len(c.n_cameras) != n or bool(np.any(np.asarray(c.n_cameras) != n_cam))
            or any(len(getattr(c.blobs, fld)) != n * per for fld in (*BLOB_FIELDS, "reason"))):
        return False
    _blobs_of_cameras(a, lambda fld: getattr(c.blobs, fld), n, per // n_cam, n_cam)
    return True


def _stereo_blob_columns(a: dict[str, np.ndarray], c: ServoStepColumns, first: ServoStepMsg, n: int) -> bool:
    """A stereo rig: ``blob_left``, ``blob_right`` and the further markers' ``blobs_left``,
    ``blobs_right`` (as many in every step as in the first)."""
    for blob in (c.blob_left, c.blob_right):
        if any(len(getattr(blob, fld)) != n for fld in (*BLOB_FIELDS, "reason")):
            return False
    for fld in BLOB_FIELDS:
        dtype = bool if fld == "valid" else float
        a[f"blob_{fld}"] = np.stack([np.array(getattr(c.blob_left, fld), dtype=dtype),
                                     np.array(getattr(c.blob_right, fld), dtype=dtype)], axis=1)
    a["blob_reason"] = np.stack([np.array(list(c.blob_left.reason), dtype=str),
                                 np.array(list(c.blob_right.reason), dtype=str)], axis=1)
    extra = len(first.blobs_left)
    if extra:
        for blob in (c.blobs_left, c.blobs_right):
            if any(len(getattr(blob, fld)) != n * extra for fld in (*BLOB_FIELDS, "reason")):
                return False
        _stack_markers(a, lambda fld, side: getattr(c.blobs_left if side == 0 else c.blobs_right, fld), n, extra)
    return True


def _blobs_of_cameras(a: dict[str, np.ndarray], column: Callable[[str], Iterable[Any]], n: int, k: int,
                      n_cam: int) -> None:
    """``blob_<field>`` (n, N) and, with k > 1 markers, ``markers_<field>`` (n, k, N) from the
    ``blobs`` field of a rig of 1, 3 or 4 cameras: ``column(field)`` holds n * k * N values,
    step-major, then marker, then camera."""
    for fld in (*BLOB_FIELDS, "reason"):
        dtype = bool if fld == "valid" else str if fld == "reason" else float
        every = np.array(list(column(fld)), dtype=dtype).reshape(n, k, n_cam)
        a[f"blob_{fld}"] = np.ascontiguousarray(every[:, 0])
        if k > 1:
            a[f"markers_{fld}"] = every


def _stack_markers(a: dict[str, np.ndarray], column: Callable[[str, int], Iterable[Any]], n: int, extra: int) -> None:
    """``markers_<field>`` (n, k, 2): marker 0 from ``blob_<field>``, markers 1..k-1 from
    ``column(field, side)`` (n * (k - 1) values per side, step-major)."""
    for fld in (*BLOB_FIELDS, "reason"):
        dtype = bool if fld == "valid" else str if fld == "reason" else float
        rest = np.stack([np.array(list(column(fld, side)), dtype=dtype).reshape(n, extra) for side in (0, 1)], axis=2)
        a[f"markers_{fld}"] = np.concatenate([a[f"blob_{fld}"][:, None, :].astype(rest.dtype), rest], axis=1)


def _stack_matrices(data: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """Row-major matrices of per-step shapes -> (n, max rows, max cols), NaN-padded."""
    n = len(rows)
    if n == 0:
        return np.zeros((0, 0, 0))
    if np.all(rows == rows[0]) and np.all(cols == cols[0]):
        return data.reshape(n, int(rows[0]), int(cols[0]))
    R, C = int(rows.max()), int(cols.max())
    out = np.full((n, R, C), np.nan)
    starts = np.concatenate([[0], np.cumsum(rows * cols)[:-1]])
    for r, cc in set(zip(rows.tolist(), cols.tolist(), strict=True)):
        idx = np.nonzero((rows == r) & (cols == cc))[0]
        gather = starts[idx][:, None] + np.arange(r * cc)[None, :]
        out[idx, :r, :cc] = data[gather].reshape(len(idx), r, cc)
    return out


def _decode_each(datas: list[bytes]) -> tuple[dict[str, np.ndarray], str]:
    """Step by step: a scalar a step left out is NaN (0 or False for integers and flags), a vector
    padded with NaN to the widest step's; the steps must agree on their cameras, markers and law."""
    msgs = [ServoStepMsg.FromString(d) for d in datas]
    a: dict[str, np.ndarray] = {}
    _scalars_each(a, msgs)
    _vectors_each(a, msgs)
    _matrices_each(a, msgs)
    if msgs and msgs[0].HasField("n_cameras"):
        _camera_blobs_each(a, msgs)
    else:
        _stereo_blobs_each(a, msgs)
    laws = {m.law for m in msgs}
    if len(laws) > 1:
        raise LogError(f"the steps of one run have different laws: {sorted(laws)}")
    return a, (msgs[0].law if msgs else "")


def _scalars_each(a: dict[str, np.ndarray], msgs: list[ServoStepMsg]) -> None:
    for name, dtype in _SCALARS.items():
        default = np.nan if dtype is float else 0
        a[name] = np.array([getattr(m, name) if m.HasField(name) else default for m in msgs], dtype=dtype)


def _vectors_each(a: dict[str, np.ndarray], msgs: list[ServoStepMsg]) -> None:
    for name in VECTOR_FIELDS:
        width = max((len(getattr(m, name)) for m in msgs), default=0)
        col = np.full((len(msgs), width), np.nan)
        for i, m in enumerate(msgs):
            v = getattr(m, name)
            col[i, :len(v)] = v
        a[name] = col
    if any(len(m.v_jla) for m in msgs):
        a["v_jla"] = np.array([list(m.v_jla) if len(m.v_jla) == 6 else [np.nan] * 6 for m in msgs], dtype=float)


def _matrices_each(a: dict[str, np.ndarray], msgs: list[ServoStepMsg]) -> None:
    for name in MATRIX_FIELDS:
        mats = [getattr(m, name) for m in msgs]
        rows = np.array([x.rows for x in mats], dtype=np.int64)
        cols = np.array([x.cols for x in mats], dtype=np.int64)
        data = np.array([v for x in mats for v in x.data], dtype=float)
        if len(data) != int(np.sum(rows * cols)):
            raise LogError(f"a {name} matrix does not match its rows x cols")
        a[name] = _stack_matrices(data, rows, cols)


def _camera_blobs_each(a: dict[str, np.ndarray], msgs: list[ServoStepMsg]) -> None:
    n_cam = msgs[0].n_cameras
    per = len(msgs[0].blobs)
    if n_cam == 0 or per % n_cam or any(m.n_cameras != n_cam or len(m.blobs) != per for m in msgs):
        raise LogError("the steps of one run have different numbers of cameras or markers")
    _blobs_of_cameras(a, lambda fld: [getattr(b, fld) for m in msgs for b in m.blobs], len(msgs), per // n_cam,
                      n_cam)


def _stereo_blobs_each(a: dict[str, np.ndarray], msgs: list[ServoStepMsg]) -> None:
    n = len(msgs)
    for fld in BLOB_FIELDS:
        dtype = bool if fld == "valid" else float
        default = False if fld == "valid" else np.nan
        a[f"blob_{fld}"] = np.array(
            [[getattr(b, fld) if b.HasField(fld) else default for b in (m.blob_left, m.blob_right)] for m in msgs],
            dtype=dtype).reshape(n, 2)
    a["blob_reason"] = np.array([[m.blob_left.reason, m.blob_right.reason] for m in msgs], dtype=str).reshape(n, 2)
    extra = len(msgs[0].blobs_left) if msgs else 0
    if extra:
        if any(len(m.blobs_left) != extra or len(m.blobs_right) != extra for m in msgs):
            raise LogError("the steps of one run have different numbers of markers")
        _stack_markers(a, lambda fld, side: [getattr(b, fld) for m in msgs
                                             for b in (m.blobs_left if side == 0 else m.blobs_right)], n, extra)
