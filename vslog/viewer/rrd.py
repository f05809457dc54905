"""Reading an ``.rrd`` back with Rerun's own reader (``rerun.chunk.RrdReader``): what entities,
archetypes and rows it holds. Used by the tests and the benchmark; handy in a notebook."""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass
class EntityData:
    """One entity's rows: per component, the temporal rows (sorted by ``step``) and the static value."""

    components: set[str] = field(default_factory=set)  # "Archetype:field", e.g. "Scalars:scalars"
    timelines: set[str] = field(default_factory=set)
    static: dict[str, list] = field(default_factory=dict)
    _rows: dict[str, list[tuple[int, float | None, object]]] = field(default_factory=lambda: defaultdict(list))

    @property
    def archetypes(self) -> set[str]:
        return {c.split(":", 1)[0] for c in self.components}

    def rows(self, component: str) -> list[tuple[int, float | None, object]]:
        """(step, sim_time in s or None, value) rows of ``component``, by step."""
        return sorted(self._rows.get(component, []), key=lambda r: r[0])

    def count(self, timeline: str = "step") -> int:
        """Number of temporal rows on ``timeline`` (the largest over components)."""
        if timeline not in self.timelines:
            return 0
        return max((len(v) for v in self._rows.values()), default=0)

    def values(self, component: str) -> tuple[np.ndarray, list]:
        """(steps, values) of ``component``."""
        rows = self.rows(component)
        return np.array([r[0] for r in rows], dtype=np.int64), [r[2] for r in rows]


@dataclass
class RrdContents:
    recording_ids: list[str]
    n_blueprints: int
    entities: dict[str, EntityData]

    def __getitem__(self, path: str) -> EntityData:
        return self.entities[path]


def read_rrd(path: str | Path) -> RrdContents:
    """Everything in the first recording of an ``.rrd`` file, by entity path."""
    from rerun.chunk import RrdReader

    reader = RrdReader(str(path))
    ents: dict[str, EntityData] = defaultdict(EntityData)
    for chunk in reader.stream():
        ep = chunk.entity_path
        if ep.startswith("/__"):
            continue
        d = _to_pydict(chunk.to_record_batch())
        e = ents[ep]
        comps = [c for c in d if ":" in c and not c.startswith("rerun.")]
        e.components.update(comps)
        if chunk.is_static:
            for c in comps:
                e.static[c] = d[c][-1]
            continue
        e.timelines.update(chunk.timeline_names)
        steps = d.get("step", [None] * chunk.num_rows)
        times = d.get("sim_time", [None] * chunk.num_rows)
        for c in comps:
            for k, t, v in zip(steps, times, d[c], strict=False):
                if v is not None:
                    e._rows[c].append((k, _seconds(t), v))
    return RrdContents(recording_ids=[s.recording_id for s in reader.recordings()],
                       n_blueprints=len(reader.blueprints()), entities=dict(ents))


def _to_pydict(batch) -> dict[str, list]:
    """Columns as Python lists; durations and timestamps as integer nanoseconds (pyarrow's
    datetime conversion refuses nanoseconds without pandas)."""
    import pyarrow as pa

    out = {}
    for name, col in zip(batch.schema.names, batch.columns, strict=False):
        if pa.types.is_duration(col.type) or pa.types.is_timestamp(col.type):
            col = col.cast(pa.int64())
        out[name] = col.to_pylist()
    return out


def _seconds(t) -> float | None:
    """A duration cell (pandas/py timedelta or integer ns) in seconds."""
    if t is None:
        return None
    if hasattr(t, "total_seconds"):
        return float(t.total_seconds())
    return float(t) / 1e9
