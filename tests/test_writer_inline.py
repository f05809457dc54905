"""``McapSink(background=False)``: the log written on the caller's thread is the log the writer
thread writes, and the kinematic backend's runs use it (a writer thread would only compete for
the GIL with a loop that never releases it)."""

from __future__ import annotations

import argparse
import errno
import threading
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from vslog.log import LogWriteError, McapSink, read_run
from vslog.log.synthetic import synthetic_metadata, synthetic_run
from vslog.scenario import load_scenario
from vslog.step import steps_to_arrays

pytest.importorskip("vslog_sim.kinematic")

from vslog_sim.backend import releases_gil  # noqa: E402
from vslog_sim.experiment import ExperimentConfig, run_experiment  # noqa: E402
from vslog_sim.kinematic import KinematicBackend  # noqa: E402

# flushes every 15 steps, phases, events: 360 steps cross many chunk boundaries
CONFIG = ExperimentConfig(law="stacked_mono", positioning_steps=300, secondary_steps=60, seed=7)


def _content(path: Path) -> tuple[list, dict, list]:
    """Every message (topic, log time, bytes) in file order, the run metadata and the chunks'
    time ranges and sizes, read by the plain ``mcap`` reader. (The chunks' offsets are left
    out: the summary metadata, with the run's wall times, precedes the last chunks.)"""
    with open(path, "rb") as f:
        reader = make_reader(f)
        messages = [(ch.topic, m.log_time, m.data) for _, ch, m in reader.iter_messages(log_time_order=False)]
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        summary = reader.get_summary()
    assert summary is not None
    chunks = [(c.message_start_time, c.message_end_time, c.uncompressed_size, c.compressed_size)
              for c in summary.chunk_indexes]
    return messages, metadata["vslog.run"], chunks


def _run(path: Path, background: bool):
    scenario = load_scenario("rough")
    backend = KinematicBackend(scenario, feature_noise_px=0.5)
    return run_experiment(backend, scenario, CONFIG, [McapSink(path, background=background)], command_line=["t"])


def test_inline_and_background_writers_write_the_same_log(tmp_path: Path) -> None:
    threaded = _run(tmp_path / "threaded.mcap", True)
    inline = _run(tmp_path / "inline.mcap", False)
    a, b = _content(tmp_path / "threaded.mcap"), _content(tmp_path / "inline.mcap")
    assert len(a[0]) == len(b[0]) > 2 * CONFIG.steps and len(a[2]) > 10
    assert a == b
    # and what it holds is the run: the decoded steps are the loop's, bit for bit
    run = read_run(tmp_path / "inline.mcap")
    assert run.n_steps == CONFIG.steps and not run.truncated
    for result in (threaded, inline):
        for name, value in steps_to_arrays(result.steps).items():
            np.testing.assert_array_equal(run.arrays[name], value, err_msg=name)


class _FailingFile:
    """A file whose writes fail with ENOSPC after ``budget`` bytes (a disk filling up)."""

    def __init__(self, f, budget: int) -> None:
        self.f, self.budget = f, budget

    def write(self, data) -> int:
        if len(data) > self.budget:
            raise OSError(errno.ENOSPC, "No space left on device")
        self.budget -= len(data)
        return self.f.write(data)

    def flush(self) -> None:
        self.f.flush()

    def close(self) -> None:
        self.f.close()


def test_inline_writer_on_a_full_disk_raises_at_the_failing_step(tmp_path: Path) -> None:
    path = tmp_path / "full.mcap"
    sink = McapSink(path, background=False, image_format="none")
    sink.begin(synthetic_metadata("real_stereo"))
    written = path.stat().st_size
    assert sink._file is not None and sink._writer is not None
    sink._file = sink._writer._out = _FailingFile(sink._file, 20_000)
    steps = synthetic_run(400, law="real_stereo", with_images=False)
    with pytest.raises(LogWriteError, match="full.mcap: no space left on device"):
        for step, obs in steps:
            sink.write_step(step, obs)
    assert 0 < step.iteration < 399  # raised by the step whose flush failed, not later
    with pytest.raises(LogWriteError, match="no space left"):  # and by every call after it
        sink.write_step(*next(steps))
    log = read_run(path)
    assert log.truncated and 0 < log.n_steps <= step.iteration and path.stat().st_size > written


class _WriterThreads:
    """A run sink noting, at each step, whether a McapSink writer thread is alive."""

    def __init__(self) -> None:
        self.seen: set[bool] = set()

    def begin(self, metadata: dict) -> None:
        pass

    def write_step(self, step, obs) -> None:
        self.seen.add(any(t.name.startswith("McapSink(") for t in threading.enumerate()))

    def event(self, sim_time: float, level: str, message: str) -> None:
        pass

    def end(self, summary: dict) -> None:
        pass


class _ReleasingKinematic(KinematicBackend):
    """The kinematic backend posing as one that releases the GIL (as robosuite's does)."""

    releases_gil = True


@pytest.mark.parametrize("backend_cls", [KinematicBackend, _ReleasingKinematic])
def test_vslog_run_writes_a_kinematic_log_on_the_loop_thread(tmp_path: Path, backend_cls) -> None:
    from vslog.cli._console import make_console
    from vslog.cli._run_laws import run_laws

    scenario = load_scenario("rough")
    backend = backend_cls(scenario)
    watch = _WriterThreads()
    cfg = ExperimentConfig(positioning_steps=30, secondary_steps=30)
    path = tmp_path / "real_stereo.mcap"
    run_laws(argparse.Namespace(backend="kinematic", no_progress=True), scenario, [cfg], {cfg.law: path},
             make_console(), extra_sinks=lambda c: [watch], backend=backend)
    assert watch.seen == {releases_gil(backend)}
    assert releases_gil(backend) is (backend_cls is _ReleasingKinematic)
    assert read_run(path).n_steps == 60
