"""Many runs at once: where their logs are, their configurations, what differs between them, and
one long table of all their steps (``vslog.read_runs``, ``vslog export RUN... --parquet``).

    runs = vslog.read_runs(["runs/a", "sweeps/s"], where="law == 'stacked_mono'")
    runs.differing                 # the configuration keys whose values differ between the runs
    runs.labels                    # a short name per run from what differs ("stacked_mono, lambda=0.5")
    df = runs.to_pandas()          # one row per run and step: run_id, law, differing keys, step, fields

A run's **configuration** (:func:`configuration`) is read from its metadata and named as a sweep
file names what it sweeps: ``law``; ``run.<option>`` (``run.lambda``, ``run.s_star[0]``,
``run.interaction``, ``run.seed``, ``run.backend``, ``run.feature_noise``, ...); ``scenario.<path>``,
the scenario's table with every default written out (``scenario.name``,
``scenario.true.right.rotation_offset_deg[0]``, ...); ``target.name`` and ``target.k``. A run's
**id** is its sweep's ``run_id`` when the log is one a sweep kept (``DIR/logs/<run_id>/<law>.mcap``:
the rows join the sweep's ``results.parquet`` on it), else the log's path without ``.mcap``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

from vslog.errors import BadInput, InvalidValue
from vslog.keys import flatten
from vslog.scenario import ScenarioError, parse_scenario, scenario_table

from .errors import LogError
from .reader import RunLog, read_metadata, read_run
from .tables import columns
from .where import parse_where

if TYPE_CHECKING:
    import pyarrow

#: configuration keys a label leaves out while any other key tells the runs apart (a sweep gives
#: every point its own seed; the scenario's description repeats its values)
_QUIET = ("run.seed",)
#: at most this many differing keys in a label; more, and the label is the law and the run's number
LABEL_KEYS = 3


def run_paths(paths: Sequence[str | os.PathLike]) -> list[Path]:
    """The run logs named by ``paths``: a file as it is; a directory: every ``*.mcap`` under it
    (a ``vslog run --out`` directory, a sweep's kept logs ``DIR/logs/<run_id>/<law>.mcap``), in
    sorted order, logs still being written (``*.partial.mcap``) left out. BadInput for a path that
    does not exist or a directory without logs."""
    out: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            found = sorted(x for x in p.rglob("*.mcap") if not x.name.endswith(".partial.mcap") and x.is_file())
            if not found:
                raise BadInput(f"{p}: a directory without run logs (*.mcap)")
            out.extend(found)
        elif p.exists():
            out.append(p)
        else:
            raise BadInput(f"{p}: no such file or directory")
    seen: set[Path] = set()
    unique = []
    for p in out:
        key = p.resolve()
        if key not in seen:
            seen.add(key)
            unique.append(p)
    return unique


def run_id(path: Path) -> str:
    """The sweep's ``run_id`` of a log a sweep kept (``DIR/logs/<run_id>/<law>.mcap`` beside
    ``DIR/sweep.toml``), else the path without its ``.mcap`` suffix."""
    logs = path.parent.parent
    if logs.name == "logs" and (logs.parent / "sweep.toml").is_file():
        return path.parent.name
    return str(path.with_suffix(""))


def configuration(metadata: dict[str, Any]) -> dict[str, Any]:
    """A run's configuration as flat keys (module docstring), from its run metadata."""
    cfg: dict[str, Any] = {"law": metadata.get("law")}
    backend = metadata.get("backend")
    if isinstance(backend, dict):
        cfg["run.backend"] = backend.get("name")
        if "feature_noise_px" in backend:
            cfg["run.feature_noise"] = backend["feature_noise_px"]
    config = metadata.get("config")
    if isinstance(config, dict):  # "secondary" repeats the amplitude and frequency
        flatten({k: v for k, v in config.items() if k not in ("law", "secondary")}, "run", cfg)
    target = metadata.get("target")
    cfg["target.name"] = target.get("name") if isinstance(target, dict) else "point"
    cfg["target.k"] = target.get("k") if isinstance(target, dict) else 1
    sc = metadata.get("scenario")
    if isinstance(sc, dict):
        table: dict[str, Any] = {"name": sc.get("name")}
        if isinstance(sc.get("toml"), str):
            try:
                table = scenario_table(parse_scenario(sc["toml"], "the run's scenario"))
            except ScenarioError:
                pass  # a scenario this version cannot read: its name tells the runs apart
        table.pop("description", None)
        flatten(table, "scenario", cfg)
    return cfg


def _same(a: Any, b: Any) -> bool:
    return json.dumps(a, sort_keys=True, default=str) == json.dumps(b, sort_keys=True, default=str)


def differing(configs: Sequence[dict[str, Any]]) -> list[str]:
    """The keys whose values are not the same in every configuration (a key some run lacks
    differs), in the order of first appearance."""
    keys = list(dict.fromkeys(k for c in configs for k in c))
    return [k for k in keys if any(not _same(c.get(k), configs[0].get(k)) for c in configs[1:])]


def short_key(key: str, among: Sequence[str] = ()) -> str:
    """``run.lambda`` -> ``lambda``, ``scenario.nominal.fu`` -> ``nominal.fu``; a deeper path's last
    part alone (``scenario.true.right.rotation_offset_deg[0]`` -> ``rotation_offset_deg[0]``) when no
    other key of ``among`` ends alike."""
    short = key.removeprefix("scenario.").removeprefix("run.")
    last = short.rsplit(".", 1)[-1]
    if short.count(".") >= 2 and sum(1 for k in among if k.rsplit(".", 1)[-1] == last) == 1:
        return last
    return short


def _value(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return "-" if v is None else str(v)


def _one_per_partition(configs: Sequence[dict[str, Any]], keys: list[str]) -> list[str]:
    """One key of each set of keys that split the runs alike (``target.name``, ``target.k`` and
    ``run.s_star[4]`` all tell the pair runs from the point runs): a name, else the first key
    without an index."""
    groups: dict[tuple[int, ...], list[str]] = {}
    for k in keys:
        seen: dict[str, int] = {}
        pattern = tuple(seen.setdefault(json.dumps(c.get(k), sort_keys=True, default=str), len(seen))
                        for c in configs)
        groups.setdefault(pattern, []).append(k)
    chosen = {min(g, key=lambda k: (not k.endswith(".name"), "[" in k, keys.index(k))) for g in groups.values()}
    return [k for k in keys if k in chosen]


def telling_keys(configs: Sequence[dict[str, Any]]) -> list[str]:
    """The differing keys other than the law that tell the runs apart: one of each set that splits
    the runs alike (a ``.name`` first, then a key without an index), the seed last."""
    diff = [k for k in differing(configs) if k != "law"]
    return _one_per_partition(configs, [k for k in diff if k not in _QUIET]) + [k for k in diff if k in _QUIET]


def labels(configs: Sequence[dict[str, Any]], fallback: Sequence[str]) -> list[str]:
    """A short name per run from what differs between the runs: the law, then ``key=value`` of
    up to :data:`LABEL_KEYS` other differing keys (the seed only when nothing else differs; of keys
    that split the runs alike, one); with
    more, the law and the run's number (``#3``: the report's table of configurations says the
    rest). ``fallback`` (file names) when nothing differs; repeated labels get ``#i``."""
    diff = differing(configs)
    keys = [k for k in diff if k != "law" and k not in _QUIET] or [k for k in diff if k != "law"]
    keys = _one_per_partition(configs, keys)
    out = []
    for i, c in enumerate(configs):
        if len(keys) > LABEL_KEYS:
            parts = [str(c.get("law")), f"#{i + 1}"]
        else:
            parts = [str(c.get("law"))] if "law" in diff else []
            parts += [f"{short_key(k, keys)}={_value(c.get(k))}" for k in keys]
        out.append(", ".join(parts) if parts else fallback[i])
    repeated = {lab for lab in out if out.count(lab) > 1}
    return [f"{lab} #{i + 1}" if lab in repeated else lab for i, lab in enumerate(out)]


def order(configs: Sequence[dict[str, Any]]) -> list[int]:
    """Indices of the runs in the order of what differs between them: law (stacked mono first, as
    in the paper), then the other differing keys' values (numbers before text, the seed last)."""
    from vslog.defaults import BOTH_LAWS

    keys = [k for k in differing(configs) if k != "law" and k not in _QUIET]
    keys += [k for k in _QUIET if k in differing(configs)]

    def rank(v: Any) -> tuple:
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            return (0, float(v), "")
        return (1, 0.0, "" if v is None else str(v))

    def key(i: int) -> tuple:
        law = configs[i].get("law")
        return (BOTH_LAWS.index(law) if law in BOTH_LAWS else len(BOTH_LAWS), str(law),
                *(rank(configs[i].get(k)) for k in keys))

    return sorted(range(len(configs)), key=key)


@dataclass
class Runs:
    """Several runs: their logs (read on first use), ids and configurations."""

    paths: list[Path]
    run_ids: list[str]
    configurations: list[dict[str, Any]]
    _logs: dict[int, RunLog] = field(default_factory=dict, repr=False)

    def __len__(self) -> int:
        return len(self.paths)

    def log(self, i: int) -> RunLog:
        """Run ``i``'s log (:func:`vslog.log.read_run`, once)."""
        if i not in self._logs:
            self._logs[i] = read_run(self.paths[i])
        return self._logs[i]

    def __iter__(self) -> Iterator[RunLog]:
        return (self.log(i) for i in range(len(self)))

    @property
    def differing(self) -> list[str]:
        """The configuration keys whose values differ between the runs (:func:`differing`)."""
        return differing(self.configurations)

    @property
    def labels(self) -> list[str]:
        """A short name per run from what differs (:func:`labels`)."""
        return labels(self.configurations, [p.stem for p in self.paths])

    def select(self, where: str) -> Runs:
        """The runs whose configuration ``where`` selects (:mod:`vslog.log.where`); InvalidValue
        ("where", ...) for an expression that does not parse, names a key no run has, or selects
        none of the runs."""
        w = parse_where(where)
        w.check_keys(dict.fromkeys(["run_id", *self.differing, *(k for c in self.configurations for k in c)]))
        keep = [i for i, c in enumerate(self.configurations) if w({**c, "run_id": self.run_ids[i]})]
        if not keep:
            raise InvalidValue("where", f"{where!r} selects none of the {len(self)} runs")
        return Runs([self.paths[i] for i in keep], [self.run_ids[i] for i in keep],
                    [self.configurations[i] for i in keep], {j: self._logs[i] for j, i in enumerate(keep)
                                                             if i in self._logs})

    def to_arrow(self):
        """One ``pyarrow.Table`` of every run's steps: ``run_id``, ``law``, the differing keys,
        ``step`` (the row's index in its run), then the columns of the one-run table
        (:mod:`vslog.log.tables`; a column some run lacks is null there). Schema metadata
        ``vslog.runs``: each run's id, path and run metadata (JSON)."""
        import pyarrow as pa

        keys = [k for k in self.differing if k != "law"]
        tables = []
        for i, log in enumerate(self):
            cols = columns(log.arrays)
            n = log.n_steps
            head = {"run_id": pa.array([self.run_ids[i]] * n, pa.string()),
                    "law": pa.array([log.law] * n, pa.string())}
            body = {k: pa.array(v.tolist() if v.dtype == object else v) for k, v in cols.items()}
            tables.append((head, n, body))
        values = {k: [c.get(k) for c in self.configurations] for k in keys}
        out = []
        for i, (head, n, body) in enumerate(tables):
            consts = {k: _constant(values[k], i, n, pa) for k in keys}
            out.append(pa.table({**head, **consts, "step": pa.array(range(n), pa.int64()), **body}))
        table = pa.concat_tables(out, promote_options="permissive")
        meta = [{"run_id": rid, "path": str(p), "metadata": self.log(i).metadata}
                for i, (rid, p) in enumerate(zip(self.run_ids, self.paths, strict=True))]
        return table.replace_schema_metadata({"vslog.runs": json.dumps(meta, default=str)})

    def to_pandas(self):
        """:meth:`to_arrow` as a ``pandas.DataFrame`` (the extra ``vslog[pandas]``);
        ``attrs["vslog.runs"]``: run id -> run metadata."""
        try:
            import pandas  # noqa: F401
        except ImportError:
            raise ImportError("to_pandas() needs pandas: install the extra vslog[pandas] "
                              "(pip install 'vslog[pandas]'), or use to_arrow()") from None
        df = self.to_arrow().to_pandas()
        df.attrs["vslog.runs"] = {rid: self.log(i).metadata for i, rid in enumerate(self.run_ids)}
        return df


def _constant(values: list[Any], i: int, n: int, pa: ModuleType) -> pyarrow.Array:
    """Run ``i``'s value of a configuration key, repeated ``n`` times, typed as the key's values of
    every run are (numbers as numbers, anything mixed as text), so that the runs' tables concatenate."""
    kinds = {type(v) for v in values if v is not None}
    if kinds <= {int, float} and kinds:
        typ = pa.int64() if kinds == {int} else pa.float64()
    elif kinds == {bool}:
        typ = pa.bool_()
    else:
        typ = pa.string()
    v = values[i]
    if typ == pa.string() and v is not None:
        v = str(v)
    return pa.array([v] * n, typ)


def read_runs(paths: Sequence[str | os.PathLike] | str | os.PathLike, where: str | None = None) -> Runs:
    """The runs of ``paths`` (files, run directories, a sweep's directory: :func:`run_paths`),
    those ``where`` selects when given (:meth:`Runs.select`). Only their metadata is read here;
    the steps when a log is first asked for. LogError naming the file for a log that is not one."""
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    found = run_paths(paths)
    if not found:
        raise BadInput("no run logs given")
    configs = []
    for p in found:
        try:
            configs.append(configuration(read_metadata(p)))
        except LogError as exc:
            raise BadInput(str(exc) if str(p) in str(exc) else f"{p}: {exc}") from None
    runs = Runs(found, [run_id(p) for p in found], configs)
    return runs.select(where) if where is not None else runs
