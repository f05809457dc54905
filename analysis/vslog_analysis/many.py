"""Many runs at once: one recomputation for every run that shares the model (a sweep's batch).

:func:`vslog_analysis.batched.recompute` is row by row (every step's matrices, SVDs and twist
splits depend on that step alone, given the run's nominal rig, law and gains), so the steps of
runs that share those can be stacked into one long run and recomputed in one call: the numpy
and LAPACK calls are made once per batch instead of once per run. Each run then gets its rows
back, the positioning phase's exponential fits of all runs are made at once
(:func:`vslog_analysis.fits.fit_exponential_many`, the code of the single fit), and the rest of
its report (statistics, agreement) is :func:`analyze_recomputed`, the code of
:func:`vslog_analysis.analyze`.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import fields, replace

import numpy as np

from .batched import Recomputed, recompute
from .law_source import REBUILT_LAWS
from .rundata import RunData
from .summary import RunAnalysis, analyze, analyze_recomputed_many

#: What :func:`recompute` reads of a run's step arrays.
_STEP_ARRAYS = ("iteration", "sim_time", "phase", "valid", "s", "p_e_true")
#: Recomputed's fields that are not per-step arrays.
_SCALAR_FIELDS = ("rtol", "law", "law_source", "interaction", "depth")
#: Steps recomputed in one call at most: larger stacks gain nothing per run (the per-call cost is
#: amortised by then) and their arrays are fresh memory, whose first touch costs more.
MAX_ROWS = 8192
#: Steps of recomputed runs held for one analysis at most: the fits' search and the statistics cost
#: per call, not per run, so four stacks analysed together halve the fits' cost per run
#: (benchmarks/bench_sweep.py measures a task's cost per run).
ANALYSIS_ROWS = 4 * MAX_ROWS


def _model_key(run: RunData) -> str | None:
    """Runs with equal keys recompute with the same model (None: recompute it alone: several
    points, an imported recording, a rig or law of the general path, a law the analysis does not
    rebuild itself)."""
    from .rigs import needs_rig_path

    if (run.n_points != 1 or run.imported or needs_rig_path(run) or run.law not in REBUILT_LAWS
            or "law_plugin" in run.metadata):
        return None
    cfg = {k: v for k, v in run.config.items() if k != "seed"}
    return json.dumps([run.law, run.metadata.get("nominal_rig"), cfg, "p_e_true" in run.arrays],
                      sort_keys=True, default=str)


def _stacks(runs: Iterable[RunData]) -> Iterator[tuple[str | None, list[tuple[int, RunData]]]]:
    """The runs ``(index, run)`` in stacks sharing a model key, at most MAX_ROWS steps each (a key
    of None: a stack of one), each yielded as soon as it is full: only the open stacks are held."""
    open_: dict[str, list[tuple[int, RunData]]] = {}
    for i, run in enumerate(runs):
        key = _model_key(run)
        if key is None:
            yield None, [(i, run)]
            continue
        stack = open_.setdefault(key, [])
        if stack and sum(r.n_steps for _, r in stack) + run.n_steps > MAX_ROWS:
            yield key, open_.pop(key)
            stack = open_.setdefault(key, [])
        stack.append((i, run))
    yield from open_.items()


def _recompute_stack(runs: list[RunData], threads: int | None) -> list[Recomputed]:
    """:func:`recompute` of runs sharing a model, in one call on their steps end to end."""
    if len(runs) == 1:
        from .rigs import recompute_any

        return [recompute_any(runs[0], threads=threads)]
    first = runs[0]
    arrays = {k: np.concatenate([r.arrays[k] for r in runs]) for k in _STEP_ARRAYS if k in first.arrays}
    stacked = RunData(arrays=arrays, metadata=first.metadata, law=first.law, source=first.source)
    rec = recompute(stacked, threads=threads)
    per_step = [f.name for f in fields(Recomputed) if f.name not in _SCALAR_FIELDS]
    out, start = [], 0
    for r in runs:
        end = start + r.n_steps
        out.append(replace(rec, **{name: getattr(rec, name)[start:end] for name in per_step}))
        start = end
    return out


def recompute_many(runs: Sequence[RunData], *, threads: int | None = None) -> list[Recomputed]:
    """:func:`recompute` of each run, the runs sharing a model recomputed in one call per stack."""
    out: dict[int, Recomputed] = {}
    for _, stack in _stacks(runs):
        out.update(zip([i for i, _ in stack], _recompute_stack([r for _, r in stack], threads), strict=True))
    return [out[i] for i in range(len(runs))]


def iter_analyze_many(runs: Iterable[RunData], *, threads: int | None = None) -> Iterator[tuple[int, RunAnalysis]]:
    """``(index, analysis)`` of each run, as their analyses complete (a stream: the runs may be made
    as they are asked for, and only the open stacks and the recomputed runs waiting for their
    analysis, at most :data:`ANALYSIS_ROWS` steps, are held at once). The fits (two per run) and
    the statistics of the waiting runs are made together."""
    waiting: list[tuple[int, RunData, Recomputed]] = []

    def analysed() -> Iterator[tuple[int, RunAnalysis]]:
        done = analyze_recomputed_many([r for _, r, _ in waiting], [rec for _, _, rec in waiting])
        yield from zip([i for i, _, _ in waiting], done, strict=True)
        waiting.clear()

    for key, stack in _stacks(runs):
        if key is None:  # several points, or an imported recording: alone
            yield stack[0][0], analyze(stack[0][1])
            continue
        stack_runs = [r for _, r in stack]
        waiting += zip([i for i, _ in stack], stack_runs, _recompute_stack(stack_runs, threads), strict=True)
        if sum(r.n_steps for _, r, _ in waiting) > ANALYSIS_ROWS - MAX_ROWS:  # another stack would not fit
            yield from analysed()
    yield from analysed()


def analyze_many(runs: Sequence[RunData], *, threads: int | None = None) -> list[RunAnalysis]:
    """:func:`vslog_analysis.analyze` of each run (the same numbers), with one recomputation and
    one vectorised fit per stack of runs sharing a model (:func:`iter_analyze_many`)."""
    out = dict(iter_analyze_many(runs, threads=threads))
    return [out[i] for i in range(len(runs))]
