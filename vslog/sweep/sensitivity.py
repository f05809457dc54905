"""Global sensitivity designs of a sweep file: ``[sobol]`` and ``[morris]``, sampled with SALib.

    [sobol]    samples = N (a power of 2), second_order = false, seed = 0
    [[sobol.param]]   key = "...", uniform = [low, high] | normal = [mean, std]
    [morris]   trajectories = r, levels = p (even), seed = 0
    [[morris.param]]  as above

A Sobol' design (Saltelli's scheme on a scrambled Sobol' sequence, ``SALib.sample.sobol``) is
``N`` blocks of ``D + 2`` points (``2 D + 2`` with second order): the rows of the matrices A, the
D matrices AB_i (A with column i from B), (BA_i,) and B; a Morris design is ``r`` trajectories of
``D + 1`` points on a grid of ``p`` levels, one parameter moved per step
(``SALib.sample.morris``). Each point is one run per law, with one value per key, as a grid point
or a Monte Carlo draw is: the runner needs nothing else. The analysis (the indices from the
runs' metrics) is the sweep report's (``vslog_analysis.global_sensitivity``).

SALib is imported when a design's points are first needed (it is the extra ``vslog[sweep]``).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from vslog.errors import BadInput

METHODS = ("sobol", "morris")
#: A normal parameter of a Morris design: its levels span mean +- this many standard deviations
#: (Morris's grid includes its ends, which a normal distribution does not have).
MORRIS_NORMAL_SPAN = 3.0


class Param(Protocol):
    """What a design needs of a parameter (``vslog.sweep.spec.RandomParam``)."""

    key: str
    dist: str  # "uniform" (a, b = low, high) or "normal" (a, b = mean, std)
    a: float
    b: float


@dataclass(frozen=True)
class Design:
    """A sampled global sensitivity design. ``samples``: Sobol's ``N`` or Morris's trajectories."""

    method: str  # "sobol" | "morris"
    params: tuple[Any, ...]  # Param
    samples: int
    seed: int = 0
    second_order: bool = False  # sobol only
    levels: int = 4  # morris only

    @property
    def keys(self) -> list[str]:
        return [p.key for p in self.params]

    @property
    def block(self) -> int:
        """Points per block: a Sobol' sample's A, AB_i, (BA_i,) B rows; a Morris trajectory."""
        d = len(self.params)
        if self.method == "morris":
            return d + 1
        return 2 * d + 2 if self.second_order else d + 2

    def __len__(self) -> int:
        return self.samples * self.block

    def problem(self) -> dict[str, Any]:
        """SALib's problem: names, bounds and distributions (a Morris design's normal parameters
        truncated at mean +- :data:`MORRIS_NORMAL_SPAN` std)."""
        bounds, dists = [], []
        for p in self.params:
            if p.dist == "uniform":
                bounds.append([p.a, p.b])
                dists.append("unif")
            elif self.method == "morris":
                bounds.append([p.a - MORRIS_NORMAL_SPAN * p.b, p.a + MORRIS_NORMAL_SPAN * p.b, p.a, p.b])
                dists.append("truncnorm")
            else:
                bounds.append([p.a, p.b])
                dists.append("norm")
        return {"num_vars": len(self.params), "names": self.keys, "bounds": bounds, "dists": dists}

    def points(self) -> np.ndarray:
        """The design's points (``len(self)``, D), in SALib's order: block after block."""
        return _points(self)


@functools.lru_cache(maxsize=8)
def _points(design: Design) -> np.ndarray:
    problem = design.problem()
    if design.method == "sobol":
        from SALib.sample import sobol

        x = sobol.sample(problem, design.samples, calc_second_order=design.second_order, scramble=True,
                         seed=design.seed)
    else:
        from SALib.sample import morris

        x = morris.sample(problem, design.samples, num_levels=design.levels, seed=design.seed)
    x = np.asarray(x, dtype=float)
    x.setflags(write=False)
    return x


def _int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def parse_design(method: str, table: dict[str, Any], origin: str, params: list[Any]) -> Design:
    """The design of a ``[sobol]`` or ``[morris]`` table whose ``[[<method>.param]]`` entries were
    parsed into ``params`` (by the sweep file's parser, as ``[[random.param]]``)."""
    if not isinstance(table, dict):
        raise BadInput(f"{origin}: [{method}] must be a table")
    known = {"sobol": ("samples", "second_order", "seed", "param"),
             "morris": ("trajectories", "levels", "seed", "param")}[method]
    unknown = set(table) - set(known)
    if unknown:
        raise BadInput(f"{origin}: unknown key(s) {sorted(unknown)} in [{method}] (known: {', '.join(known)})")
    if len(params) < 2:
        raise BadInput(f"{origin}: [{method}] needs at least 2 parameters ([[{method}.param]]), got {len(params)}: "
                       "a global sensitivity apportions a metric's variance between parameters")
    seed = table.get("seed", 0)
    if not (_int(seed) and seed >= 0):
        raise BadInput(f"{origin}: {method}.seed = {seed!r}: must be an integer >= 0")
    if method == "sobol":
        n: Any = table.get("samples")
        if not (_int(n) and n >= 2 and n & (n - 1) == 0):
            raise BadInput(f"{origin}: sobol.samples = {n!r}: must be a power of 2 >= 2 (Sobol' sequences balance "
                           "only there), e.g. 256, 512 or 1024")
        second = table.get("second_order", False)
        if not isinstance(second, bool):
            raise BadInput(f"{origin}: sobol.second_order = {second!r}: must be true or false")
        return Design("sobol", tuple(params), n, seed, second_order=second)
    r: Any = table.get("trajectories")
    levels: Any = table.get("levels", 4)
    if not (_int(r) and r >= 2):
        raise BadInput(f"{origin}: morris.trajectories = {r!r}: must be an integer >= 2")
    if not (_int(levels) and levels >= 2 and levels % 2 == 0):
        raise BadInput(f"{origin}: morris.levels = {levels!r}: must be an even integer >= 2")
    return Design("morris", tuple(params), r, seed, levels=levels)
