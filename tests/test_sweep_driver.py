"""The sweep driver's bookkeeping of machinery failures, on executors that lose batches on purpose
(in this process, no simulation): a lost batch is run again and never stored; a run that keeps
killing its worker is found, given up and left for a rerun; a machine that loses everything stops
the sweep. The real executors are tested through the command in test_sweep_faults.py."""

from __future__ import annotations

import pyarrow.parquet as pq
import pytest

from vslog.sweep import parse_sweep, sweep_text
from vslog_sim import sweep_store as store
from vslog_sim.sweep_executor import Batch, ClusterLost, Outcome
from vslog_sim.sweep_runner import MAX_ATTEMPTS, SweepSummary, _drive
from vslog_sim.sweep_tasks import BASE_COLUMNS

SWEEP = sweep_text({"positioning_steps": 2, "secondary_steps": 0},
                   {"scenario.true.right.rotation_offset_deg[0]": [0.0, -0.1, -0.2, -0.3, -0.4, -0.5, -0.6, -0.7,
                                                                   -0.8, -0.9]})


def _rows(batch: Batch) -> list[dict]:
    return [{"run_id": r.run_id, "law": r.law, "seed": r.seed, "status": "ok", "error": None, "node": "fake",
             "run_index": r.index, "steps": 2, **r.values} for r in batch.runs]


class Dying:
    """A stand-in for the local pool (``attributable=False``: a death fails every batch submitted)
    or for Ray (``True``: only the batch that died). ``dies(batch)`` says whether the worker that
    takes ``batch`` dies."""

    def __init__(self, dies, attributable: bool, workers: int = 2) -> None:
        self.dies, self.attributable, self.workers, self.in_flight = dies, attributable, workers, 2 * workers
        self._pending: list[Batch] = []
        self.submitted: list[Batch] = []

    def can_take(self, batch: Batch) -> bool:
        return True

    def submit(self, batch: Batch) -> None:
        self._pending.append(batch)
        self.submitted.append(batch)

    def pending(self) -> int:
        return len(self._pending)

    def wait(self) -> list[Outcome]:
        batch = self._pending.pop(0)
        if not self.dies(batch):
            return [Outcome(batch, _rows(batch))]
        if self.attributable:
            return [Outcome(batch, lost="WorkerCrashedError: killed")]
        lost = [batch, *self._pending]  # the whole pool goes
        self._pending.clear()
        return [Outcome(b, lost="a worker process died", attributable=len(lost) == 1) for b in lost]

    def close(self, cancel: bool) -> None:
        self._pending.clear()


def _sweep(tmp_path, executor) -> tuple[SweepSummary, list[dict]]:
    spec = parse_sweep(SWEEP)
    done = store.prepare_out_dir(spec, tmp_path, force=False)
    summary = SweepSummary(runs=len(spec), skipped=len(done))
    columns = [*BASE_COLUMNS, *spec.keys]
    try:
        _drive(spec, tmp_path, done, executor, summary, columns, set(), None)
    finally:
        store.merge_parts(tmp_path, columns)
    rows = pq.read_table(tmp_path / store.RESULTS).to_pylist() if (tmp_path / store.RESULTS).exists() else []
    return summary, rows


@pytest.mark.parametrize("attributable", [False, True], ids=["local-pool", "ray"])
def test_a_run_that_always_kills_its_worker_is_given_up_not_recorded_and_a_rerun_runs_it(tmp_path, attributable):
    killer = 7
    ex = Dying(lambda b: any(r.index == killer for r in b.runs), attributable)
    summary, rows = _sweep(tmp_path, ex)
    n = len(parse_sweep(SWEEP))
    assert summary.lost == 1 and summary.failed == 0 and summary.ok == n - 1
    assert sorted(r["run_index"] for r in rows) == [i for i in range(n) if i != killer]
    assert all(r["status"] == "ok" for r in rows)
    assert f"run {killer} " in summary.lost_runs[0]
    # its batch was retried whole, then run one run at a time: the killer alone MAX_ATTEMPTS times
    assert any(len(b.runs) > 1 and any(r.index == killer for r in b.runs) for b in ex.submitted)
    alone = [b for b in ex.submitted if [r.index for r in b.runs] == [killer]]
    assert len(alone) == MAX_ATTEMPTS
    # a rerun (the worker no longer dies) runs exactly the run given up
    again = Dying(lambda b: False, attributable)
    summary, rows = _sweep(tmp_path, again)
    assert summary.skipped == n - 1 and summary.ok == 1 and summary.lost == 0
    assert [r.index for b in again.submitted for r in b.runs] == [killer]
    assert sorted(r["run_index"] for r in rows) == list(range(n))


@pytest.mark.parametrize("attributable", [False, True], ids=["local-pool", "ray"])
def test_a_worker_killed_once_costs_a_retry_and_no_row(tmp_path, attributable):
    deaths = []

    def once(batch: Batch) -> bool:
        if deaths:
            return False
        deaths.append(batch)
        return True

    summary, rows = _sweep(tmp_path, Dying(once, attributable))
    n = len(parse_sweep(SWEEP))
    assert summary.lost == 0 and summary.failed == 0 and summary.ok == n and summary.retries >= 1
    assert sorted(r["run_index"] for r in rows) == list(range(n))  # each run once


def test_machinery_that_loses_everything_stops_the_sweep(tmp_path):
    ex = Dying(lambda b: True, attributable=False)
    with pytest.raises(ClusterLost, match="lost in a row, none finished"):
        _sweep(tmp_path, ex)
    assert not store.part_paths(tmp_path)  # nothing recorded as a result
    # bounded: the driver gave up after a fixed number of losses, it did not retry for ever
    assert len(ex.submitted) < 100


def test_the_suspects_of_a_broken_pool_run_alone(tmp_path):
    """After a pool breaks with several batches in it, they are run again one at a time: while a
    suspect runs, nothing else is in flight (else its death would again not be its own)."""
    in_flight_with_suspect: list[int] = []
    first = []

    class Watching(Dying):
        def submit(self, batch: Batch) -> None:
            super().submit(batch)
            if suspects and batch in suspects:
                in_flight_with_suspect.append(self.pending())

    suspects: list[Batch] = []

    def dies(batch: Batch) -> bool:
        if first:
            return False
        first.append(batch)
        suspects.extend([batch, *ex._pending])
        return True

    ex = Watching(dies, attributable=False)
    summary, rows = _sweep(tmp_path, ex)
    assert len(suspects) > 1 and in_flight_with_suspect and set(in_flight_with_suspect) == {1}
    assert summary.ok == len(parse_sweep(SWEEP)) and summary.lost == 0
