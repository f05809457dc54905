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
from collections.abc import Sequence
from dataclasses import fields, replace

import numpy as np

from .batched import Recomputed, recompute
from .fits import fit_exponential_many
from .rundata import RunData
from .summary import RunAnalysis, analyze, analyze_recomputed, positioning_fit_samples

#: What :func:`recompute` reads of a run's step arrays.
_STEP_ARRAYS = ("iteration", "sim_time", "phase", "valid", "s", "p_e_true")
#: Recomputed's fields that are not per-step arrays.
_SCALAR_FIELDS = ("rtol", "law", "interaction", "depth")
#: Steps recomputed in one call at most: larger stacks gain nothing per run (the per-call cost is
#: amortised by then) and their arrays are fresh memory, whose first touch costs more.
MAX_ROWS = 8192


def _model_key(run: RunData) -> str | None:
    """Runs with equal keys recompute with the same model (None: recompute it alone)."""
    if run.n_points != 1 or run.imported:
        return None
    cfg = {k: v for k, v in run.config.items() if k != "seed"}
    return json.dumps([run.law, run.metadata.get("nominal_rig"), cfg, "p_e_true" in run.arrays],
                      sort_keys=True, default=str)


def recompute_many(runs: Sequence[RunData], *, threads: int | None = None) -> list[Recomputed]:
    """:func:`recompute` of each run, the runs sharing a model recomputed in one call."""
    out: list[Recomputed | None] = [None] * len(runs)
    groups: dict[str | None, list[int]] = {}
    for i, run in enumerate(runs):
        groups.setdefault(_model_key(run), []).append(i)
    pieces: list[list[int]] = []
    for key, idx in groups.items():  # each group cut into stacks of at most MAX_ROWS steps
        piece: list[int] = []
        for i in idx:
            if piece and (key is None or sum(runs[j].n_steps for j in piece) + runs[i].n_steps > MAX_ROWS):
                pieces.append(piece)
                piece = []
            piece.append(i)
        pieces.append(piece)
    for idx in pieces:
        if len(idx) == 1:
            out[idx[0]] = recompute(runs[idx[0]], threads=threads)
            continue
        first = runs[idx[0]]
        stacked = RunData(arrays={k: np.concatenate([runs[i].arrays[k] for i in idx])
                                  for k in _STEP_ARRAYS if k in first.arrays},
                          metadata=first.metadata, law=first.law, source=first.source)
        rec = recompute(stacked, threads=threads)
        per_step = [f.name for f in fields(Recomputed) if f.name not in _SCALAR_FIELDS]
        start = 0
        for i in idx:
            end = start + runs[i].n_steps
            out[i] = replace(rec, **{name: getattr(rec, name)[start:end] for name in per_step})
            start = end
    return [r for r in out if r is not None]


def analyze_many(runs: Sequence[RunData], *, threads: int | None = None) -> list[RunAnalysis]:
    """:func:`vslog_analysis.analyze` of each run (the same numbers), with one recomputation per
    group of runs sharing a model (:func:`recompute_many`)."""
    one = [i for i, run in enumerate(runs) if run.n_points == 1]
    recs = dict(zip(one, recompute_many([runs[i] for i in one], threads=threads), strict=True))
    samples = [s for i in one for s in positioning_fit_samples(runs[i], recs[i])]
    fits = fit_exponential_many(samples)  # two per run, vectorised over the runs
    fits_of = {i: fits[2 * j:2 * j + 2] for j, i in enumerate(one)}
    return [analyze_recomputed(run, recs[i], fits=fits_of[i]) if i in recs else analyze(run)
            for i, run in enumerate(runs)]
