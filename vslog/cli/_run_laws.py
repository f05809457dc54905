"""Shared by ``vslog run`` and ``vslog bench``: run laws on one backend with progress and sinks."""

from __future__ import annotations

import argparse
import contextlib
from pathlib import Path

from vslog.cli._backends import make_backend
from vslog.run_metadata import RunMetadata


class LogWriteFailed(Exception):
    """A run log could not be written (a full disk, ...). ``steps``: how many steps its partial
    file holds readably (kept), or None (nothing readable: the file was removed)."""

    def __init__(self, path: Path, cause: BaseException, steps: int | None) -> None:
        from vslog.outputs import write_error

        self.path, self.steps = path, steps
        why = str(write_error(path, cause))
        kept = (f"; its {steps} readable steps are kept there (the run stopped)" if steps is not None
                else "; nothing readable was written, the file is removed")
        super().__init__(why + kept)

    @property
    def exit_code(self) -> int:
        return 1 if self.steps is not None else 2


def _readable_steps(path: Path) -> int | None:
    from vslog.log import read_run

    try:
        return read_run(path).n_steps
    except Exception:  # any failure to read it back: nothing worth keeping
        return None


def _salvage(sink, path: Path, cause: BaseException) -> LogWriteFailed:
    """After a failed write: close the file, keep it if it reads back, else remove it."""
    f = getattr(sink, "_file", None)  # begin() may have failed with the file open
    if f is not None:
        with contextlib.suppress(Exception):
            f.close()
    steps = _readable_steps(path) if path.exists() else None
    if steps is None:
        path.unlink(missing_ok=True)
    return LogWriteFailed(path, cause, steps)


def run_laws(args: argparse.Namespace, scenario, configs, paths: dict[str, Path] | None, console,
             extra_sinks=None, stop=None, backend=None, target=None, setup=None):
    """Run each config on one backend.

    robosuite allows one simulator per process: it is reset, not rebuilt, between laws.

    Args:
        args: the parsed command line (the backend's and the log's options).
        scenario: the run's scenario.
        configs: one :class:`vslog_sim.experiment.ExperimentConfig` per law, in order.
        paths: law -> MCAP file, or None for no log; each is written as ``<law>.partial.mcap``
            and renamed into place when closed (:mod:`vslog.cli._run_dir`).
        console: the ``rich`` console of the progress bars.
        extra_sinks: callable ``(config) -> list of sinks`` (e.g. the live Rerun stream).
        stop: the loop's stop callable (:func:`vslog_sim.experiment.run_experiment`); once it
            gives a reason, the laws not started yet are not run.
        backend: one already made (the caller closes it); None: one is made from ``args.backend``.
        target: the markers of a backend made here (:class:`vslog.target.Target`; None: the one
            object point).
        setup: the run's :class:`vslog.cli._experiment.RunSetup` (the start pose, the period and
            the experiment file's record for the metadata), when there is one.

    Returns:
        The runs' results, in the configs' order (fewer once ``stop`` gave a reason).

    Raises:
        LogWriteFailed: a log cannot be written (an OSError behind it).
    """
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    from vslog.cli._run_dir import PublishOnEnd, partial_path
    from vslog.errors import BadInput
    from vslog.outputs import os_error_in
    from vslog_sim.backend import releases_gil
    from vslog_sim.experiment import run_experiment

    own = backend is None
    if own:
        backend = make_backend(args.backend, scenario, getattr(args, "feature_noise", 0.0), target=target,
                               feature=getattr(args, "feature", "centroid"), period=getattr(args, "period", None),
                               integration=getattr(args, "integration", "exact"),
                               e_T_object=None if setup is None else setup.e_T_object)
    extra_metadata: RunMetadata | None = (None if setup is None or setup.experiment is None
                                          else {"experiment": setup.experiment})
    results = []
    try:
        with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                      console=console, disable=getattr(args, "no_progress", False) or not console.is_terminal,
                      transient=False) as progress:
            for cfg in configs:
                if stop is not None and stop():
                    break
                sinks: list = []
                log = None
                if paths is not None:
                    from vslog.log import McapSink

                    try:
                        log = McapSink(partial_path(paths[cfg.law]), force=getattr(args, "force", False),
                                       image_format=getattr(args, "images", "jpeg"),
                                       image_every=getattr(args, "image_every", 1),
                                       jpeg_quality=getattr(args, "jpeg_quality", 90),
                                       background=releases_gil(backend))
                    except ValueError as exc:  # the writer owns its settings
                        raise BadInput(f"{paths[cfg.law]}: {exc}") from None
                    sinks.append(PublishOnEnd(log, paths[cfg.law]))
                if extra_sinks is not None:
                    sinks.extend(extra_sinks(cfg))
                task = progress.add_task(f"{cfg.law_name:<13}", total=cfg.steps)
                try:
                    # keep_steps=False: the loop's memory stays flat on long runs
                    results.append(run_experiment(backend, scenario, cfg, sinks, stop=stop, keep_steps=False,
                                                  progress=lambda k, n, t=task: progress.update(t, completed=k,
                                                                                                 total=n),
                                                  extra_metadata=extra_metadata))
                except Exception as exc:
                    for sink in sinks:  # a live .rrd being written is removed, not left half-written
                        abort = getattr(sink, "abort", None)
                        if abort is not None:
                            with contextlib.suppress(Exception):
                                abort()
                    if log is not None and log.path.exists() and os_error_in(exc) is not None:
                        raise _salvage(log, log.path, exc) from None
                    raise
    finally:
        if own:
            backend.close()
    return results
