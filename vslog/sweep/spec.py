"""The sweep file (TOML): a base run, grid axes, Monte Carlo draws; expanded into runs.

    [run]                 any ``vslog run`` option by its long name ('-' written '_')
    [[grid]]              key = "scenario.<toml path>" or "run.<option>", values = [...]
    [random]              samples, seed; [[random.param]] key, uniform = [lo, hi] | normal = [mean, std]
    [sobol] | [morris]    a global sensitivity design (vslog.sweep.sensitivity), params as [random]'s

The runs are the product ``grid x samples x laws`` (with a design: its points x laws), numbered
in that order (a run's ``index``): point ``p`` is grid combination ``p // samples`` (the last axis
fastest) with draw ``p % samples``, or a design's row ``p``, and each point has one run per law.
Any run is made from its index alone (:meth:`SweepSpec.run_at`), so that a resumed sweep skips
what is done without expanding it. Each run's configuration is a plain dict (its ``[run]``
options and its full scenario table); its ``run_id`` is a hash of that dict, seed included, and
its seed is derived from the base seed and the configuration *without* the law (both laws of one
point see the same noise). A sweep's identity (:attr:`SweepSpec.fingerprint`) is a hash of its
expanded configuration, not of its text. Everything is validated on load: a bad sweep fails with
one :class:`vslog.errors.BadInput` line before any run starts.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vslog import defaults
from vslog.errors import BadInput, InvalidValue
from vslog.run_options import RUN_OPTIONS
from vslog.run_options import is_integer as _int
from vslog.run_options import is_number as _num
from vslog.scenario import ScenarioError, load_scenario, scenario_from_table, scenario_table
from vslog.tomlfile import dump_toml, parse_toml, read_text

from .sensitivity import METHODS, Design, parse_design

#: ``law = "both"``: one run per law, in this order.
LAWS = defaults.BOTH_LAWS


#: A normal draw ``mean + std z`` stays within ``|mean| + NORMAL_REACH std`` (numpy's normals
#: never come near 40 standard deviations): that bound must be a finite number.
NORMAL_REACH = 40.0

_PATH = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\[\d+\])?$")


@dataclass(frozen=True)
class Axis:
    key: str
    values: tuple


@dataclass(frozen=True)
class RandomParam:
    key: str
    dist: str  # "uniform" (a, b = low, high) or "normal" (a, b = mean, std)
    a: float
    b: float

    def draw(self, rng: np.random.Generator) -> float:
        return float(rng.uniform(self.a, self.b) if self.dist == "uniform" else rng.normal(self.a, self.b))

    def table(self) -> dict[str, Any]:
        """The parameter as a sweep file gives it: ``{"key": key, dist: [a, b]}``."""
        return {"key": self.key, self.dist: [self.a, self.b]}


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: its id, law, seed, swept values, its full configuration and its index
    in the sweep's expansion order."""

    run_id: str
    law: str
    seed: int
    values: dict[str, Any]  # swept key -> value
    options: dict[str, Any]  # the [run] options (law, seed included)
    scenario: dict[str, Any]  # the full scenario table (every default filled in)
    index: int  # 0 <= index < len(sweep)

    def scenario_toml(self) -> str:
        return dump_toml(self.scenario)


@dataclass
class SweepSpec:
    """A parsed, validated sweep file. ``runs()`` yields its runs lazily (a 100,000-run sweep is
    never held in memory at once); ``len()`` counts them without expanding any.

    The design is ``n_points`` points, each a dict of swept values (:meth:`point_values`), times
    the laws (``laws``, or one run per point when ``run.law`` is a grid axis). A sampling scheme
    is another :meth:`point_values`: the expansion, the run ids and the seeds are made from the
    values alone."""

    source: str  # the file's text
    origin: str
    base_options: dict[str, Any]
    base_scenario: dict[str, Any]
    grid: tuple[Axis, ...] = ()
    samples: int = 0  # 0: no [random] table (one "sample" per grid point)
    random_seed: int = 0
    params: tuple[RandomParam, ...] = ()
    laws: tuple[str, ...] = field(default=LAWS)
    design: Design | None = None  # [sobol] or [morris] (alone: no grid, no [random])

    @property
    def keys(self) -> list[str]:
        """The swept keys, grid first, in file order (the results' value columns)."""
        return [a.key for a in self.grid] + [p.key for p in self.params] + (self.design.keys if self.design else [])

    @property
    def n_points(self) -> int:
        if self.design is not None:
            return len(self.design)
        return math.prod(len(a.values) for a in self.grid) * max(self.samples, 1)

    @property
    def laws_per_point(self) -> int:
        if any(a.key == "run.law" for a in self.grid):
            return 1
        return len(self.laws) if self.base_options.get("law", "both") == "both" else 1

    def __len__(self) -> int:
        return self.n_points * self.laws_per_point

    def law_specs(self) -> list[str]:
        """Every law the sweep's runs name (to check they import before anything runs)."""
        named = {v for a in self.grid if a.key == "run.law" for v in a.values}
        if not named:
            law = self.base_options["law"]
            named = set(self.laws) if law == "both" else {law}
        return sorted(named)

    @property
    def config(self) -> dict[str, Any]:
        """The expanded configuration: everything the runs are made of, and nothing of the file's
        text or where it lies. The base ``[run]`` options (``calibration`` as written), the base
        scenario's full table (the calibration file's contents, every default written out), the
        grid axes, the draws and the design. Two sweeps with the same configuration have the same
        runs, in the same order."""
        random = None
        if self.samples:
            random = {"samples": self.samples, "seed": self.random_seed,
                      "param": [p.table() for p in self.params]}
        design = None
        if self.design is not None:
            d = self.design
            design = {"method": d.method, "samples": d.samples, "seed": d.seed, "second_order": d.second_order,
                      "levels": d.levels, "param": [p.table() for p in d.params]}
        return {"run": self.base_options, "scenario": self.base_scenario,
                "grid": [{"key": a.key, "values": list(a.values)} for a in self.grid], "random": random,
                "design": design}

    @property
    def fingerprint(self) -> str:
        """The sweep's identity: a hash of :attr:`config` (two files of the same text whose
        calibration files differ are different sweeps; a reformatted file is the same one)."""
        return _hash(self.config)

    def point_values(self, p: int) -> dict[str, Any]:
        """The swept values of point ``p``: a design's row ``p`` (in its order: its analysis needs
        it), or grid combination ``p // samples`` (the last axis fastest, as ``itertools.product``)
        with draw ``p % samples`` (``default_rng([seed, draw])``, parameters in file order)."""
        if self.design is not None:
            return dict(zip(self.design.keys, map(float, self.design.points()[p]), strict=True))
        combo, j = divmod(p, max(self.samples, 1))
        digits: list[int] = []
        for axis in reversed(self.grid):
            combo, d = divmod(combo, len(axis.values))
            digits.append(d)
        values = {a.key: a.values[d] for a, d in zip(self.grid, reversed(digits), strict=True)}
        if self.samples:
            rng = np.random.default_rng([self.random_seed, j])
            values.update({q.key: q.draw(rng) for q in self.params})
        return values

    def run_at(self, index: int) -> RunSpec:
        """Run ``index`` (0 <= index < len(self)), made from its index alone."""
        if not 0 <= index < len(self):
            raise IndexError(f"run index {index} out of range (the sweep has {len(self)} runs)")
        n = self.laws_per_point
        return next(r for r in self._point(index // n) if r.index == index)

    def runs(self, skip: Iterable[int] = ()) -> Iterator[RunSpec]:
        """The runs in index order, lazily; the indices in ``skip`` (any order) are left out
        without being expanded."""
        n = self.laws_per_point
        for lo, hi in index_gaps(skip, len(self)):
            for p in range(lo // n, (hi - 1) // n + 1):
                for run in self._point(p):
                    if lo <= run.index < hi:
                        yield run

    def _point(self, p: int) -> Iterator[RunSpec]:
        values = self.point_values(p)
        options, scenario = apply_values(self.base_options, self.base_scenario, values)
        law = options.pop("law")
        laws = self.laws if law == "both" else (law,)
        base_seed = options.pop("seed")
        # _hash of {"run": ..., "scenario": ..., "seed": ...} and of {"run": ..., "scenario": ...},
        # with the scenario's canonical text made once (the same bytes: keys sort as written here)
        sc_text = _canonical(scenario)
        seed = int(_sha(f'{{"run":{_canonical(options)},"scenario":{sc_text},"seed":{_canonical(base_seed)}}}')[:8],
                   16) & 0x7FFFFFFF
        for k, law in enumerate(laws):
            opts = {**options, "law": law, "seed": seed}
            rid = _sha(f'{{"run":{_canonical(opts)},"scenario":{sc_text}}}')[:16]
            yield RunSpec(run_id=rid, law=law, seed=seed, values=values, options=opts, scenario=scenario,
                          index=p * len(laws) + k)


def index_gaps(skip: Iterable[int], n: int) -> Iterator[tuple[int, int]]:
    """The ranges ``[lo, hi)`` of ``0..n`` left when the indices ``skip`` are taken out, in
    order (one sort of ``skip``: a resumed sweep with millions of runs done starts at once)."""
    if isinstance(skip, np.ndarray):
        s = skip.astype(np.int64, copy=False)
    else:
        s = np.fromiter(skip, dtype=np.int64)
    s = np.unique(s[(s >= 0) & (s < n)])
    starts = np.concatenate(([0], s + 1))
    ends = np.concatenate((s, [n]))
    keep = starts < ends
    for lo, hi in zip(starts[keep], ends[keep], strict=True):
        yield int(lo), int(hi)


def _canonical(obj) -> str:
    """The JSON text that identifies a value: keys sorted, no spaces."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"))


def _sha(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


def _hash(obj) -> str:
    return _sha(_canonical(obj))


# -- key paths ----------------------------------------------------------------------------------
def split_key(key: str) -> tuple[str, list[tuple[str, int | None]]]:
    """``"scenario.true.right.focal_px[1]"`` -> ``("scenario", [("true", None), ("right", None),
    ("focal_px", 1)])``."""
    if not isinstance(key, str) or "." not in key:
        raise BadInput(f"key {key!r}: must start with 'scenario.' or 'run.'")
    root, *parts = key.split(".")
    if root not in ("scenario", "run"):
        raise BadInput(f"key {key!r}: must start with 'scenario.' or 'run.'")
    out: list[tuple[str, int | None]] = []
    for part in parts:
        if not _PATH.match(part):
            raise BadInput(f"key {key!r}: {part!r} is not a name or name[index]")
        name, _, idx = part.partition("[")
        out.append((name, int(idx[:-1]) if idx else None))
    return root, out


def _get_slot(root: dict, key: str, parts: list[tuple[str, int | None]],
              copy_path: bool = False) -> tuple[Any, Any]:
    """The container and the index/name of the value at ``parts`` (BadInput if it does not exist).
    ``copy_path``: every container below ``root`` on the way is replaced by a shallow copy, so that
    setting the value changes ``root`` alone (the rest of the table stays shared)."""
    node: Any = root
    for i, (name, idx) in enumerate(parts):
        last = i == len(parts) - 1
        if not isinstance(node, dict) or name not in node:
            where = ".".join(p for p, _ in parts[:i]) or "the top level"
            known = ", ".join(sorted(node)) if isinstance(node, dict) else "nothing"
            raise BadInput(f"key {key!r}: unknown key {name!r} in {where} (known: {known})")
        if idx is None:
            if last:
                return node, name
            if copy_path and isinstance(node[name], dict):
                node[name] = dict(node[name])
            node = node[name]
            continue
        seq = node[name]
        if copy_path and isinstance(seq, list):
            seq = node[name] = list(seq)
        if not isinstance(seq, list):
            raise BadInput(f"key {key!r}: {name!r} is not a list, it cannot be indexed")
        if idx >= len(seq):
            raise BadInput(f"key {key!r}: index {idx} out of range ({name!r} has {len(seq)} values)")
        if last:
            return seq, idx
        if copy_path and isinstance(seq[idx], (dict, list)):
            seq[idx] = type(seq[idx])(seq[idx])
        node = seq[idx]
    raise BadInput(f"key {key!r}: empty path")


def _check_type(key: str, old, new) -> None:
    if isinstance(old, bool) or isinstance(new, bool):
        ok = isinstance(old, bool) and isinstance(new, bool)
    elif isinstance(old, (int, float)):
        ok = _num(new) and (isinstance(old, float) or _int(new))  # an int value (image size) stays an int
    elif isinstance(old, list):
        ok = isinstance(new, list) and len(new) == len(old) and all(_num(x) for x in new)
    else:
        ok = isinstance(new, type(old))
    if not ok:
        raise BadInput(f"key {key!r}: value {new!r} has the wrong type (the base value is {old!r})")


def apply_values(options: dict, scenario: dict, values: dict[str, Any]) -> tuple[dict, dict]:
    """Copies of the base ``[run]`` options and scenario table with the swept values set (copied
    along the swept paths only: the rest is shared with the base table, which nothing mutates;
    a deep copy of every run's table was most of the cost of expanding a sweep)."""
    options, scenario = dict(options), dict(scenario)
    for key, value in values.items():
        root, parts = split_key(key)
        if root == "run":
            options[parts[0][0]] = value
        else:
            holder, slot = _get_slot(scenario, key, parts, copy_path=True)
            holder[slot] = float(value) if _num(value) and isinstance(holder[slot], float) else value
    return options, scenario


def _experiment_base(options: dict, run: dict, origin: str, base_dir: Path | None):
    """``[run] experiment = ...``: the options take the experiment's ``[run]`` where the sweep's
    own ``[run]`` does not set them; the experiment's scenario (None: it names none) is returned.
    The experiment is named in the options by the path it was found at (a runner loads it again)."""
    from vslog.experiment_file import SHIPPED, ExperimentError, load_experiment

    name = str(options["experiment"])
    if name not in SHIPPED and base_dir is not None and not Path(name).is_absolute() and (base_dir / name).is_file():
        name = str(base_dir / name)
    try:
        exp = load_experiment(name)
    except ExperimentError as exc:
        raise BadInput(f"{origin}: run.experiment: {exc}") from None
    for k, v in exp.options.items():
        if k not in run:
            options[k] = float(v) if isinstance(RUN_OPTIONS[k][2], float) else v
    options["experiment"] = name
    return exp.scenario


# -- scenario tables ----------------------------------------------------------------------------
def full_scenario_table(name_or_path: str) -> dict[str, Any]:
    """The scenario's TOML table with every default written out (so that every value has a path)."""
    return scenario_table(load_scenario(name_or_path))


def make_scenario(table: dict[str, Any]):
    """The :class:`vslog.scenario.Scenario` of a full table (its TOML text is logged verbatim),
    built from the table itself: :func:`dump_toml` writes every value so that the text parses
    back to the same table, so the round trip through the text would only cost time."""
    return scenario_from_table(table, dump_toml(table), str(table.get("name", "sweep")))


# -- parsing ------------------------------------------------------------------------------------
SHIPPED_SWEEPS = ("right_camera_errors", "right_camera_monte_carlo", "right_camera_sobol")


def sweep_text(run: Mapping[str, Any], grid: Mapping[str, Sequence[Any]] | None = None, sampling: str | None = None,
               params: Sequence[RandomParam] = (), **settings: Any) -> str:
    """The text of a sweep file, tables in the order the module docstring lists them.

    Nothing is checked here: :func:`parse_sweep` reads the text back and says what is wrong.

    Args:
        run: the ``[run]`` options.
        grid: the ``[[grid]]`` axes, key -> values, in order (None: no grid).
        sampling: the table the ``params`` are drawn in: ``"random"`` (Monte Carlo draws) or a
            design, ``"sobol"`` or ``"morris"`` (None: no draws).
        params: the drawn parameters, in order.
        **settings: the entries of the ``sampling`` table (``samples``, ``seed``, ``levels``, ...).

    Raises:
        InvalidValue: ``params`` or ``settings`` given without a ``sampling``.
    """
    tables: list[dict[str, Any]] = [{"run": dict(run)}]
    if grid:
        tables.append({"grid": [{"key": key, "values": list(values)} for key, values in grid.items()]})
    if sampling is not None:
        tables.append({sampling: {**settings, "param": [p.table() for p in params]}})
    elif params or settings:
        raise InvalidValue("sampling", "needed with params or settings (the table they are drawn in)")
    return "\n\n".join(dump_toml(table).lstrip("\n") for table in tables) + "\n"


def load_sweep(path: str | Path) -> SweepSpec:
    """A sweep file by path, or a shipped sweep by name (:data:`SHIPPED_SWEEPS`)."""
    path = Path(path)
    if not path.exists() and str(path) in SHIPPED_SWEEPS:
        from importlib import resources

        return parse_sweep(resources.files("vslog.data.sweeps").joinpath(f"{path}.toml").read_text(), f"{path}.toml",
                           base_dir=Path("."))
    if not path.exists():
        raise BadInput(f"sweep file {path}: no such file (nor one of the shipped {', '.join(SHIPPED_SWEEPS)})")
    return parse_sweep(read_text(path, "sweep file"), str(path))


def parse_sweep(text: str, origin: str = "<string>", base_dir: Path | None = None) -> SweepSpec:
    """Parse and validate a sweep file; every problem is one ``BadInput`` line naming the key.

    Args:
        text: the sweep file's TOML text.
        origin: where the text comes from, for messages (a path: relative files are found next to it).
        base_dir: the directory relative files (calibration, experiment, a law's file) are found in
            (None: the directory of ``origin``, or the working directory for ``"<string>"``).
    """
    d = parse_toml(text, origin)
    designs = _check_tables(d, origin)
    run, options = _run_options(d, origin)
    # a file relative to the sweep file (else to the working directory); the option keeps the name
    # as written: the runs are made of the file's contents (the scenario table), not of where it lies
    if base_dir is None and origin != "<string>":
        base_dir = Path(origin).parent
    scenario = _base_scenario(options, run, origin, base_dir)
    options["law"] = law_path(str(options["law"]), base_dir)
    seen: set[str] = set()
    grid = _parse_grid(d, origin, options, scenario, seen)
    samples, rseed, params = _parse_random(d, origin, options, scenario, seen)
    design = None
    for method in designs:
        raw = d[method].get("param", []) if isinstance(d[method], dict) else []
        if not isinstance(raw, list):
            raise BadInput(f"{origin}: {method}.param must be an array of tables ([[{method}.param]])")
        design = parse_design(method, d[method], origin, _parse_params(origin, method, raw, options, scenario, seen))
    grid = _grid_laws(grid, origin, base_dir)
    if options["positioning_steps"] + options["secondary_steps"] == 0 and not any(
            a.key in ("run.positioning_steps", "run.secondary_steps") for a in grid):
        raise BadInput(f"{origin}: a run needs at least one step (run.positioning_steps + run.secondary_steps > 0)")
    return SweepSpec(source=text, origin=origin, base_options=options, base_scenario=scenario, grid=tuple(grid),
                     samples=samples, random_seed=rseed, params=tuple(params), design=design)


def _check_tables(d: dict, origin: str) -> list[str]:
    """The file's tables are known ones and a design stands alone; the design tables named."""
    if not d:
        raise BadInput(f"{origin}: an empty sweep file (a sweep needs at least a [run] table)")
    unknown = set(d) - {"run", "grid", "random", *METHODS}
    if unknown:
        raise BadInput(f"{origin}: unknown table(s) {sorted(unknown)} (known: run, grid, random, {', '.join(METHODS)})")
    designs = [m for m in METHODS if m in d]
    if designs and (len(designs) > 1 or "random" in d or "grid" in d):
        others = [f"[{t}]" for t in (*designs, "random") if t in d] + (["[[grid]]"] if "grid" in d else [])
        raise BadInput(f"{origin}: {' and '.join(others)} cannot be combined: a [{designs[0]}] design is a sweep "
                       "of its own (its analysis needs its points alone); write one sweep file per design")
    return designs


def _run_options(d: dict, origin: str) -> tuple[dict, dict[str, Any]]:
    """The ``[run]`` table as written, and the base options: the sweep defaults under it."""
    run = d.get("run", {})
    if not isinstance(run, dict):
        raise BadInput(f"{origin}: [run] must be a table")
    # options without a sweep default (None) are absent unless set: a sweep's run ids stay what they were
    options = {k: (list(v) if isinstance(v, list) else v) for k, (_, _, v) in RUN_OPTIONS.items() if v is not None}
    for k, v in run.items():
        if k not in RUN_OPTIONS:
            raise BadInput(f"{origin}: unknown key 'run.{k}' (known: {', '.join(RUN_OPTIONS)})")
        check, what, _ = RUN_OPTIONS[k]
        if not check(v):
            raise BadInput(f"{origin}: run.{k} = {v!r}: must be {what}")
        options[k] = float(v) if isinstance(RUN_OPTIONS[k][2], float) else v
    return run, options


def _base_scenario(options: dict, run: dict, origin: str, base_dir: Path | None) -> dict[str, Any]:
    """The base scenario's full table: the experiment's (``run.experiment``, its settings set in
    ``options`` under the sweep's own ``[run]``) unless ``run.calibration`` names one."""
    exp_scenario = None
    if "experiment" in options:  # the experiment's settings, under the sweep's own [run]
        exp_scenario = _experiment_base(options, run, origin, base_dir)
    calib = str(options["calibration"])
    if calib not in ("ideal", "rough") and base_dir is not None and not Path(calib).is_absolute() \
            and (base_dir / calib).is_file():
        calib = str(base_dir / calib)
    try:
        return (scenario_table(exp_scenario) if exp_scenario is not None and "calibration" not in run
                else full_scenario_table(calib))
    except ScenarioError as exc:
        raise BadInput(f"{origin}: run.calibration: {exc}") from None


def _parse_grid(d: dict, origin: str, options: dict, scenario: dict, seen: set[str]) -> list[Axis]:
    """The ``[[grid]]`` axes, each value checked against its key (the keys added to ``seen``)."""
    grid_raw = d.get("grid", [])
    if not isinstance(grid_raw, list):
        raise BadInput(f"{origin}: grid must be an array of tables ([[grid]])")
    grid: list[Axis] = []
    for i, ax in enumerate(grid_raw):
        if not isinstance(ax, dict) or set(ax) != {"key", "values"}:
            raise BadInput(f"{origin}: [[grid]] #{i + 1} must have exactly 'key' and 'values'")
        key, values = ax["key"], ax["values"]
        if not isinstance(values, list) or not values:
            raise BadInput(f"{origin}: grid axis {key!r}: values must be a non-empty list")
        _check_new_key(origin, key, seen)
        for v in values:
            _check_value(origin, key, v, options, scenario)
        grid.append(Axis(key, tuple(values)))
    return grid


def _parse_random(d: dict, origin: str, options: dict, scenario: dict,
                  seen: set[str]) -> tuple[int, int, list[RandomParam]]:
    """The ``[random]`` table: its samples, seed and parameters (0, 0, none without it)."""
    random = d.get("random")
    if random is None:
        return 0, 0, []
    if not isinstance(random, dict):
        raise BadInput(f"{origin}: [random] must be a table")
    unknown = set(random) - {"samples", "seed", "param"}
    if unknown:
        raise BadInput(f"{origin}: unknown key(s) {sorted(unknown)} in [random] (known: samples, seed, param)")
    samples: Any = random.get("samples")
    rseed: Any = random.get("seed", 0)
    if not (_int(samples) and samples >= 1):
        raise BadInput(f"{origin}: random.samples = {samples!r}: must be an integer >= 1")
    if not (_int(rseed) and rseed >= 0):
        raise BadInput(f"{origin}: random.seed = {rseed!r}: must be an integer >= 0")
    raw = random.get("param", [])
    if not isinstance(raw, list) or not raw:
        raise BadInput(f"{origin}: [random] needs at least one [[random.param]]")
    return samples, rseed, _parse_params(origin, "random", raw, options, scenario, seen)


def _grid_laws(grid: list[Axis], origin: str, base_dir: Path | None) -> list[Axis]:
    """The grid with a ``run.law`` axis's values as the runs get them (:func:`law_path`); its
    values must be laws, not ``both``."""
    if any(v == "both" for a in grid if a.key == "run.law" for v in a.values):
        raise BadInput(f"{origin}: grid axis 'run.law': values must be laws (stacked_mono, real_stereo, a plug-in), "
                       "not both")
    return [Axis(a.key, tuple(law_path(v, base_dir) for v in a.values)) if a.key == "run.law" else a for a in grid]


def _parse_params(origin: str, table: str, raw: list, options: dict, scenario: dict,
                  seen: set[str]) -> list[RandomParam]:
    """The ``[[<table>.param]]`` entries (``[random]``, ``[sobol]``, ``[morris]``): ``key`` and one of
    ``uniform = [low, high]`` or ``normal = [mean, std]``."""
    params: list[RandomParam] = []
    for p in raw:
        key = p.get("key") if isinstance(p, dict) else None
        dists = [k for k in ("uniform", "normal") if isinstance(p, dict) and k in p]
        if not isinstance(p, dict) or set(p) - {"key", "uniform", "normal"} or len(dists) != 1 or key is None:
            raise BadInput(f"{origin}: [[{table}.param]] {key!r}: needs 'key' and one of 'uniform' or 'normal'")
        dist, ab = dists[0], p[dists[0]]
        if not (isinstance(ab, list) and len(ab) == 2 and all(_num(x) for x in ab)):
            raise BadInput(f"{origin}: {table} param {key!r}: {dist} must be 2 numbers, got {ab!r}")
        a, b = float(ab[0]), float(ab[1])
        if dist == "uniform" and not a < b:
            raise BadInput(f"{origin}: {table} param {key!r}: uniform = [low, high] needs low < high, got {ab!r}")
        if dist == "normal" and not b > 0:
            raise BadInput(f"{origin}: {table} param {key!r}: normal = [mean, std] needs std > 0, got {ab!r}")
        if not math.isfinite(b - a if dist == "uniform" else abs(a) + NORMAL_REACH * b):
            what = "high - low" if dist == "uniform" else f"|mean| + {NORMAL_REACH:g} std"
            raise BadInput(f"{origin}: {table} param {key!r}: {dist} = {ab!r}: the draws overflow ({what} is beyond "
                           "the largest float)")
        _check_new_key(origin, key, seen)
        _check_value(origin, key, a, options, scenario, load=False)  # a draw may still fail: its run does
        if key.startswith("run.") and not isinstance(RUN_OPTIONS[key[4:]][2], float):
            raise BadInput(f"{origin}: {table} param {key!r}: only real-valued options can be drawn")
        params.append(RandomParam(key, dist, a, b))
    return params


def law_path(law: str, base_dir: Path | None) -> str:
    """A law spec as the runs get it: ``FILE.py:CLASS`` with a relative file made absolute, relative
    to the sweep file's directory (a worker runs elsewhere); anything else as it is."""
    where, sep, attr = law.rpartition(":")
    if not sep or not where.endswith(".py") or base_dir is None or Path(where).is_absolute():
        return law
    return f"{(base_dir / where).resolve()}:{attr}"


def spec_from_config(config: dict[str, Any], source: str = "", origin: str = "<config>") -> SweepSpec:
    """The sweep of an expanded configuration (:attr:`SweepSpec.config`, as ``vslog sweep``
    stores it in ``DIR/sweep.json``): the same runs, without reading any calibration file again."""
    def params(entries: list[dict]) -> tuple[RandomParam, ...]:
        return tuple(RandomParam(p["key"], dist, float(p[dist][0]), float(p[dist][1]))
                     for p in entries for dist in ("uniform", "normal") if dist in p)

    try:
        random = config["random"] or {}
        d = config.get("design")
        design = None if d is None else Design(d["method"], params(d["param"]), int(d["samples"]), int(d["seed"]),
                                               second_order=bool(d["second_order"]), levels=int(d["levels"]))
        return SweepSpec(source=source, origin=origin, base_options=dict(config["run"]),
                         base_scenario=config["scenario"],
                         grid=tuple(Axis(a["key"], tuple(a["values"])) for a in config["grid"]),
                         samples=int(random.get("samples", 0)), random_seed=int(random.get("seed", 0)),
                         params=params(random.get("param", [])), design=design)
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
        raise BadInput(f"{origin}: not a sweep configuration ({type(exc).__name__}: {exc})") from None


def _check_new_key(origin: str, key, seen: set[str]) -> None:
    if not isinstance(key, str):
        raise BadInput(f"{origin}: a key must be a string, got {key!r}")
    if key in seen:
        raise BadInput(f"{origin}: key {key!r} is swept twice")
    seen.add(key)


def _check_value(origin: str, key: str, value, options: dict, scenario: dict, load: bool = True) -> None:
    """The value must fit the key's type, and (``load``) the scenario it makes must load."""
    try:
        root, parts = split_key(key)
        if root == "run":
            if len(parts) != 1 or parts[0][1] is not None or parts[0][0] not in RUN_OPTIONS:
                raise BadInput(f"key {key!r}: unknown run option (known: {', '.join(RUN_OPTIONS)})")
            name = parts[0][0]
            if name == "calibration":
                raise BadInput(f"key {key!r}: sweep the scenario's values (scenario.<path>), not its file")
            check, what, _ = RUN_OPTIONS[name]
            if load and not check(value):
                raise BadInput(f"key {key!r}: value {value!r}: must be {what}")
            return
        holder, slot = _get_slot(scenario, key, parts)
        _check_type(key, holder[slot], value)
        if parts[0][0] in ("name", "description"):
            raise BadInput(f"key {key!r}: not a calibration value")
        if not load:
            return
        _, table = apply_values(options, scenario, {key: value})
        try:
            make_scenario(table)
        except ScenarioError as exc:
            raise BadInput(f"key {key!r} = {value!r}: {str(exc).split(': ', 1)[-1]}") from None
    except BadInput as exc:
        msg = str(exc)
        raise BadInput(msg if msg.startswith(origin) else f"{origin}: {msg}") from None
