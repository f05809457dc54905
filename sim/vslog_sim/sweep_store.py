"""A sweep's output directory: its identity, its parts, its table.

    DIR/sweep.toml          a copy of the sweep file's text (for the reader)
    DIR/sweep.json          the sweep's identity: the hash of its expanded configuration, and that configuration
    DIR/parts/<h>.parquet   one file per finished batch, written whole under a temporary name, then renamed
    DIR/results.parquet     every part merged (streamed, one part at a time)
    DIR/logs/<run_id>/      the runs' MCAP logs (``keep_logs``)

The runs done are read from the parts (their ``run_index`` column): a resumed sweep skips them
without expanding them. A directory holds one sweep: another one's configuration (or a directory
without ``sweep.json``, made before identities were stored) is refused unless ``force``.
Failures to write are :func:`vslog.outputs.write_error` lines; a failed write leaves no
temporary file behind.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np

from vslog.errors import InvalidValue
from vslog.outputs import replacing, write_error, write_text
from vslog.sweep.spec import SweepSpec

RESULTS = "results.parquet"
PARTS = "parts"
LOGS = "logs"
COPY = "sweep.toml"
IDENTITY = "sweep.json"


class DifferentSweep(InvalidValue):
    """``out`` holds the results of another sweep (``force`` replaces them)."""

    def __init__(self, out: Path, why: str) -> None:
        super().__init__("out", f"{out}: holds the results of a different sweep ({why})")
        self.out = out


def stored_fingerprint(out: Path) -> str | None:
    """The identity ``DIR/sweep.json`` records (None: no such file, or not one of ours)."""
    try:
        return str(json.loads((out / IDENTITY).read_text(encoding="utf-8"))["fingerprint"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def prepare_out_dir(spec: SweepSpec, out: Path, force: bool) -> np.ndarray:
    """Check ``out`` (locked by the caller) for another sweep's results (:class:`DifferentSweep`
    unless ``force``, which deletes them), clear what a killed writer left (temporary files,
    parts cut short), write ``sweep.toml`` and ``sweep.json``; return the indices of the runs
    done (sorted)."""
    fingerprint = spec.fingerprint
    present = [n for n in (RESULTS, PARTS, COPY, IDENTITY) if (out / n).exists()]
    if present:
        stored = stored_fingerprint(out)
        if stored != fingerprint:
            if not force:
                why = ("another configuration: sweep.json differs" if stored is not None
                       else f"no {IDENTITY}: made by an earlier vslog, its run ids are not this version's")
                raise DifferentSweep(out, why)
            try:
                for name in (RESULTS, PARTS, LOGS, COPY, IDENTITY):
                    p = out / name
                    if p.is_dir():
                        shutil.rmtree(p)
                    elif p.exists():
                        p.unlink()
            except OSError as exc:
                raise write_error(out, exc) from None
    for stale in [*out.glob(".*.tmp.*"), *(out / PARTS).glob(".*.tmp.*")]:
        stale.unlink(missing_ok=True)  # a killed writer's temporary file (the caller holds the lock)
    try:
        (out / PARTS).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise write_error(out / PARTS, exc) from None
    if not (out / COPY).exists():
        write_text(out / COPY, spec.source)
    if stored_fingerprint(out) != fingerprint:
        write_text(out / IDENTITY, json.dumps({"fingerprint": fingerprint, "runs": len(spec), "config": spec.config},
                                              indent=1) + "\n")
    return done_indices(out)


def part_paths(out: Path) -> list[Path]:
    """The finished parts (not the temporary files being written)."""
    return sorted(p for p in (out / PARTS).glob("*.parquet") if not p.name.startswith("."))


def done_indices(out: Path) -> np.ndarray:
    """The ``run_index`` of every row in the parts, sorted (a part cut short by a crash is
    deleted: its runs are run again)."""
    parts = part_paths(out)
    if not parts:
        return np.zeros(0, dtype=np.int64)
    import pyarrow.parquet as pq

    chunks = []
    for part in parts:
        try:
            chunks.append(pq.read_table(part, columns=["run_index"]).column("run_index").to_numpy())
        except Exception:  # noqa: BLE001 - unreadable (cut short, foreign): its runs are run again
            part.unlink()
    return np.sort(np.concatenate(chunks).astype(np.int64)) if chunks else np.zeros(0, dtype=np.int64)


def load_writer() -> None:
    """Import what :func:`write_part` needs (pyarrow, and pandas, which pyarrow loads on its
    first array when it is installed): a driver does it while its first batches run."""
    import pyarrow as pa
    import pyarrow.parquet  # noqa: F401

    pa.array([0.0])


def write_part(out: Path, rows: list[dict], columns: list[str]) -> Path:
    """One finished batch as ``parts/<hash>.parquet``, whole or not at all (OSError on failure,
    nothing left)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    names = list(dict.fromkeys([*columns, *(k for r in rows for k in r)]))
    table = pa.table({k: [r.get(k) for r in rows] for k in names})  # by column: cheaper than from_pylist
    digest = hashlib.sha256("".join(r["run_id"] for r in rows).encode()).hexdigest()[:16]
    path = out / PARTS / f"{digest}.parquet"
    with replacing(path) as tmp:
        pq.write_table(table, tmp)
    return path


def write_logs(out: Path, rows: list[dict], logs: dict[str, bytes]) -> None:
    """The runs' MCAP logs as ``logs/<run_id>/<law>.mcap`` (each whole or not at all)."""
    for run_id, data in logs.items():
        law = next(r["law"] for r in rows if r["run_id"] == run_id)
        path = out / LOGS / run_id / f"{law}.mcap"
        path.parent.mkdir(parents=True, exist_ok=True)
        with replacing(path) as tmp:
            tmp.write_bytes(data)


def merge_parts(out: Path, columns: list[str]) -> int:
    """Merge every part into ``results.parquet`` (one row group per part, streamed; written whole
    or not at all); the number of rows."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    parts = part_paths(out)
    if not parts:
        return 0
    schemas = [pq.read_schema(p) for p in parts]
    unified = pa.unify_schemas(schemas, promote_options="permissive")
    order = list(dict.fromkeys([*(c for c in columns if c in unified.names), *unified.names]))
    schema = pa.schema([unified.field(n) for n in order])
    n = 0
    with replacing(out / RESULTS) as tmp:
        with pq.ParquetWriter(tmp, schema) as writer:
            for p in parts:
                t = pq.read_table(p)
                cols = [t.column(name).cast(schema.field(name).type) if name in t.column_names
                        else pa.nulls(t.num_rows, schema.field(name).type) for name in schema.names]
                writer.write_table(pa.Table.from_arrays(cols, schema=schema))
                n += t.num_rows
    return n


def make_out_dir(out: Path) -> None:
    """``out`` as a directory (created with its parents)."""
    if out.exists() and not out.is_dir():
        raise InvalidValue("out", f"{out}: exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise write_error(out, exc) from None

