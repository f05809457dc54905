"""A run as a table: one row per step, one column per scalar (``RunLog.to_arrow`` / ``to_pandas``,
``vslog export --parquet / --csv``).

Columns, in this order: ``iteration``, ``sim_time`` (s), ``phase`` ("positioning" /
"secondary"), ``phase_id`` (1 / 2), ``valid``, then every other ``/servo/step`` field: scalars as
they are (``z_hat``, ``z_true``, ``W_rank``), vectors flattened as ``s.0 .. s.3``,
``v_cmd.0 .. v_cmd.5``, matrices row-major as ``L.0.0, L.0.1, ... L.3.5`` (``W_kernel`` NaN-padded
to 6 columns when the rank changes), and the blobs as ``blob_left.u``, ``blob_right.area``, ...
(on a rig of N cameras ``blob_<camera>.u``, named after its cameras). The run metadata travels
in the Parquet schema metadata (``vslog.run``, JSON).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from vslog.errors import BadInput, OutputExists
from vslog.outputs import write_error
from vslog.step import Phase

if TYPE_CHECKING:
    import pandas
    import pyarrow

_FIRST = ("iteration", "sim_time", "phase", "valid")
_SIDES = ("left", "right")


def columns(arrays: dict[str, np.ndarray], cameras: tuple[str, ...] = _SIDES) -> dict[str, np.ndarray]:
    """The step arrays of ``read_run`` as flat, named columns (module docstring); ``cameras``
    names the blob columns (a stereo rig's ``left``, ``right``)."""
    a = arrays
    labels = {int(p): p.label for p in Phase}
    out: dict[str, np.ndarray] = {
        "iteration": np.asarray(a["iteration"]),
        "sim_time": np.asarray(a["sim_time"], dtype=float),
        "phase": np.array([labels.get(int(p), "unspecified") for p in a["phase"]], dtype=object),
        "phase_id": np.asarray(a["phase"]),
        "valid": np.asarray(a["valid"], dtype=bool),
    }
    for name, col in a.items():
        if name in _FIRST:
            continue
        if name.startswith("blob_"):
            field = name[len("blob_"):]
            for j, side in enumerate(cameras):
                out[f"blob_{side}.{field}"] = col[:, j].astype(object) if field == "reason" else col[:, j]
            continue
        col = np.asarray(col)
        if col.ndim == 1:
            out[name] = col
        elif col.ndim == 2:
            for i in range(col.shape[1]):
                out[f"{name}.{i}"] = col[:, i]
        elif col.ndim == 3:
            for i in range(col.shape[1]):
                for j in range(col.shape[2]):
                    out[f"{name}.{i}.{j}"] = col[:, i, j]
    return out


def to_arrow(run: Any) -> pyarrow.Table:
    """A ``pyarrow.Table`` of the run (``run``: a :class:`vslog.log.RunLog`); the run metadata as
    the schema's ``vslog.run`` metadata (JSON)."""
    import pyarrow as pa

    rig = run.calibration_nominal if "nominal_rig" in run.metadata else run.calibration_true
    cols = columns(run.arrays, _SIDES if rig is None else rig.names)  # a stereo rig's are left, right
    table = pa.table({k: pa.array(v.tolist() if v.dtype == object else v) for k, v in cols.items()})
    meta = {"vslog.run": json.dumps(run.metadata, default=str), "vslog.law": run.law}
    return table.replace_schema_metadata(meta)


def to_pandas(run: Any) -> pandas.DataFrame:
    """A ``pandas.DataFrame`` of the run (one row per step); needs the extra ``vslog[pandas]``."""
    try:
        import pandas  # noqa: F401
    except ImportError:
        raise ImportError("to_pandas() needs pandas: install the extra vslog[pandas] "
                          "(pip install 'vslog[pandas]'), or use to_arrow()") from None
    df = to_arrow(run).to_pandas()
    df.attrs["vslog.run"] = run.metadata
    return df


def check_output(out: str | os.PathLike, fmt: str, force: bool) -> None:
    """Before the (long) reading: ``out`` is no directory, and not overwritten without ``force``."""
    out = Path(out)
    if fmt not in ("parquet", "csv"):
        raise ValueError(f"fmt must be parquet or csv, got {fmt!r}")
    if out.is_dir():
        raise BadInput(f"{out} is a directory")
    if out.exists() and not force:
        raise OutputExists(out)


def write_arrow(table: pyarrow.Table, out: str | os.PathLike, fmt: str, *, force: bool = False) -> tuple[int, int]:
    """Write a ``pyarrow.Table`` as Parquet or CSV under a temporary name, moved in place when
    complete (a failed write leaves nothing). Returns (rows, columns)."""
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    check_output(out, fmt, force)
    out = Path(out)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.partial")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        if fmt == "parquet":
            pq.write_table(table, tmp)
        else:
            pcsv.write_csv(table, tmp)
        os.replace(tmp, out)
    except OSError as exc:
        raise write_error(out, exc) from None
    finally:
        if tmp.exists():
            tmp.unlink()
    return table.num_rows, table.num_columns
