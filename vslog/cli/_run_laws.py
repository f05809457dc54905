"""Shared by ``vslog run`` and ``vslog bench``: run laws on one backend with progress and sinks."""

from __future__ import annotations

import argparse
from pathlib import Path

from vslog.cli._backends import make_backend


def run_laws(args: argparse.Namespace, scenario, configs, paths: dict[str, Path] | None, console,
             extra_sinks=None):
    """Run each config on one backend (robosuite allows one simulator per process: it is reset,
    not rebuilt, between laws). ``paths``: law -> MCAP file, or None for no log.
    ``extra_sinks``: callable ``(config) -> list of sinks`` (e.g. the live Rerun stream)."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    from vslog.errors import BadInput
    from vslog_sim.experiment import run_experiment

    backend = make_backend(args.backend, scenario, getattr(args, "feature_noise", 0.0))
    results = []
    try:
        with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                      console=console, disable=getattr(args, "no_progress", False) or not console.is_terminal,
                      transient=False) as progress:
            for cfg in configs:
                sinks = []
                if paths is not None:
                    from vslog.log import McapSink

                    try:
                        sinks.append(McapSink(paths[cfg.law], force=getattr(args, "force", False),
                                              image_format=getattr(args, "images", "jpeg"),
                                              image_every=getattr(args, "image_every", 1),
                                              jpeg_quality=getattr(args, "jpeg_quality", 90)))
                    except ValueError as exc:  # the writer owns its settings
                        raise BadInput(f"{paths[cfg.law]}: {exc}") from None
                if extra_sinks is not None:
                    sinks.extend(extra_sinks(cfg))
                task = progress.add_task(f"{cfg.law:<13}", total=cfg.steps)
                results.append(run_experiment(backend, scenario, cfg, sinks,
                                              progress=lambda k, n, t=task: progress.update(t, completed=k)))
    finally:
        backend.close()
    return results
