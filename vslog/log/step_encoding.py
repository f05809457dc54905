"""``encode_steps``: a run's step arrays as ``/servo/step`` payloads, many steps at once.

The bytes are those of :func:`vslog.log.messages.step_message` (``SerializeToString``) for each
step, built with numpy instead of one protobuf message per step: the protobuf wire format of
``vslog.ServoStep`` is a fixed sequence of fields (every scalar is ``optional`` and always set,
vectors are packed doubles), so steps with the same layout (the same widths of their varints,
the same kernel width, the same blob reasons) are columns of one byte matrix. A replay writes
100,000 steps in a fraction of the time the per-step messages take.

The input is the arrays of :func:`vslog.step.steps_to_arrays` / ``read_run(...).arrays`` of a
stereo rig (other rigs' blobs are one repeated field: ValueError, encode those step by step) (the
kernel ``W_kernel`` (n, 6, c) NaN-padded, its width per step ``6 - W_rank``), with the law's
name and, for k markers, ``markers_<field>`` (n, k, 2) including ``markers_reason``.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from vslog.step import BLOB_FIELDS

_U8 = np.uint8


def _varint(value: int) -> bytes:
    out = bytearray()
    while True:
        byte = value & 0x7F
        value >>= 7
        if value:
            out.append(byte | 0x80)
        else:
            out.append(byte)
            return bytes(out)


def _tag(field: int, wire: int) -> bytes:
    return _varint((field << 3) | wire)


def _varint_len(values: np.ndarray) -> np.ndarray:
    """Bytes of each non-negative integer's varint."""
    v = values.astype(np.uint64)
    n = np.ones(v.shape, dtype=np.int64)
    for k in range(1, 10):
        n += v >= np.uint64(1) << np.uint64(7 * k)
    return n


def _varint_cols(values: np.ndarray, width: int) -> np.ndarray:
    """(N, width) bytes of the varints of ``values`` (N,), each of exactly ``width`` bytes."""
    v = values.astype(np.uint64)
    out = np.empty((v.size, width), dtype=_U8)
    for j in range(width):
        byte = (v >> np.uint64(7 * j)) & np.uint64(0x7F)
        out[:, j] = byte | (np.uint64(0x80) if j < width - 1 else np.uint64(0))
    return out


class _Row:
    """The columns of one group of rows (steps of one layout), appended in field order."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.cols: list[np.ndarray] = []

    def const(self, data: bytes) -> None:
        if data:
            self.cols.append(np.broadcast_to(np.frombuffer(data, dtype=_U8), (self.n, len(data))))

    def doubles(self, a: np.ndarray) -> None:
        a = np.ascontiguousarray(a, dtype="<f8").reshape(self.n, -1)
        self.cols.append(a.view(_U8).reshape(self.n, -1))

    def raw(self, a: np.ndarray) -> None:
        self.cols.append(a.reshape(self.n, -1).astype(_U8, copy=False))

    def bytes_matrix(self) -> np.ndarray:
        return np.concatenate(self.cols, axis=1) if self.cols else np.zeros((self.n, 0), dtype=_U8)

    @property
    def width(self) -> int:
        return sum(c.shape[1] for c in self.cols)


def _packed(row: _Row, field: int, a: np.ndarray) -> None:
    """A packed repeated double (left out when empty, as protobuf does)."""
    width = a.reshape(row.n, -1).shape[1]
    if width:
        row.const(_tag(field, 2) + _varint(8 * width))
        row.doubles(a)


def _double(row: _Row, field: int, a: np.ndarray) -> None:
    row.const(_tag(field, 1))
    row.doubles(a)


def _blob_body(row: _Row, cols: dict[str, np.ndarray], reason: bytes) -> None:
    row.const(_tag(1, 0))
    row.raw(cols["valid"].astype(_U8))
    for i, fld in enumerate(BLOB_FIELDS[1:], start=2):
        _double(row, i, cols[fld])
    row.const(_tag(7, 2) + _varint(len(reason)) + reason)


_BLOB_SIZE = 2 + 9 * (len(BLOB_FIELDS) - 1) + 1  # valid, five doubles, the reason's tag; + its length and bytes


def _matrix(row: _Row, field: int, a: np.ndarray, rows: int, cols: int) -> None:
    body = _tag(1, 0) + _varint(rows) + _tag(2, 0) + _varint(cols)
    size = len(body) + (len(_tag(3, 2) + _varint(8 * rows * cols)) + 8 * rows * cols if rows * cols else 0)
    row.const(_tag(field, 2) + _varint(size) + body)
    if rows * cols:
        row.const(_tag(3, 2) + _varint(8 * rows * cols))
        row.doubles(a)


def encode_steps(arrays: Mapping[str, np.ndarray], law: str) -> list[bytes]:
    """The ``vslog.ServoStep`` payload of every step of ``arrays`` (module docstring)."""
    a = arrays
    n = int(len(a["iteration"]))
    if n == 0:
        return []
    law_bytes = str(law).encode()
    rank = np.asarray(a["W_rank"], dtype=np.int64)
    it = np.asarray(a["iteration"], dtype=np.int64)
    if (it < 0).any() or (rank < 0).any() or (rank > 6).any():
        raise ValueError("iteration must be >= 0 and W_rank in 0..6")
    if np.shape(a["blob_valid"])[1:] != (2,):
        raise ValueError("the bulk encoding writes a stereo pair's blobs (blob_left, blob_right); a rig of 1, 3 or "
                         "4 cameras is encoded step by step (step_message)")
    markers = "markers_valid" in a
    reasons = np.asarray(a["markers_reason"] if markers else a["blob_reason"]).astype(str).reshape(n, -1)
    it_len = _varint_len(it)
    # rows of one layout: the iteration's varint width, the kernel's width, the blob reasons
    key = np.rec.fromarrays([it_len, rank, *reasons.T]) if reasons.size else np.rec.fromarrays([it_len, rank])
    _, first, inverse = np.unique(key, return_index=True, return_inverse=True)
    out: list[bytes] = [b""] * n
    for g, row0 in enumerate(first):
        rows = np.flatnonzero(inverse.reshape(-1) == g)
        out_rows = _encode_group(a, rows, law_bytes, int(it_len[row0]), int(rank[row0]), reasons[row0], markers)
        for i, data in zip(rows.tolist(), out_rows, strict=True):
            out[i] = data
    return out


def _encode_group(a: Mapping[str, np.ndarray], rows: np.ndarray, law: bytes, it_width: int, rank: int,
                  reasons: np.ndarray, markers: bool) -> list[bytes]:
    n = rows.size
    take = lambda name: np.asarray(a[name])[rows]  # noqa: E731
    r = _Row(n)
    r.const(_tag(1, 0))
    r.raw(_varint_cols(take("iteration"), it_width))
    _double(r, 2, take("sim_time"))
    r.const(_tag(3, 0))
    r.raw(take("phase").astype(_U8))  # 1 or 2: one byte
    r.const(_tag(4, 2) + _varint(len(law)) + law)
    r.const(_tag(5, 0))
    r.raw(take("valid").astype(_U8))
    for field, name in ((6, "s"), (7, "s_star"), (8, "e1")):
        _packed(r, field, take(name))
    _double(r, 9, take("z_hat"))
    _double(r, 10, take("z_true"))
    k = int(np.asarray(a["s"]).shape[1] // 4)
    rs = [x.encode() for x in reasons]  # (marker, side) flattened: marker-major, left then right
    for side, field in ((0, 11), (1, 12)):
        reason = rs[side]
        r.const(_tag(field, 2) + _varint(_BLOB_SIZE + len(_varint(len(reason))) + len(reason)))
        cols = {f: (take(f"markers_{f}")[:, 0, side] if markers else take(f"blob_{f}")[:, side]) for f in BLOB_FIELDS}
        _blob_body(r, cols, reason)
    for field, name in ((13, "v_cmd"), (14, "v_meas"), (15, "v_sec")):
        _packed(r, field, take(name))
    L, W = take("L"), take("W")
    _matrix(r, 16, L, L.shape[1], L.shape[2])
    _matrix(r, 17, W, W.shape[1], W.shape[2])
    _packed(r, 18, take("W_singular_values"))
    r.const(_tag(19, 0) + _varint(rank))
    kernel = take("W_kernel")[:, :, :6 - rank]
    _matrix(r, 20, kernel, 6, 6 - rank)
    for field, name in ((21, "v_ker"), (22, "v_range"), (23, "q"), (24, "qdot"), (25, "p_e_true")):
        _packed(r, field, take(name))
    if markers and k > 1:
        for side, field in ((0, 26), (1, 27)):
            for m in range(1, k):
                reason = rs[2 * m + side]
                r.const(_tag(field, 2) + _varint(_BLOB_SIZE + len(_varint(len(reason))) + len(reason)))
                _blob_body(r, {f: take(f"markers_{f}")[:, m, side] for f in BLOB_FIELDS}, reason)
    if "v_jla" in a:
        _packed(r, 30, take("v_jla"))
    M = r.bytes_matrix()
    buf, w = M.tobytes(), M.shape[1]
    return [buf[i * w:(i + 1) * w] for i in range(n)]
