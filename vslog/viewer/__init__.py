"""Rerun timeline viewer: the live stream of a run (``vslog run --rerun``) and the replay of
logged runs (``vslog view``). Importing this package does not import Rerun (the CLI stays light).

    from vslog.viewer import live_sink
    from vslog.viewer.replay import replay_runs

The ``--rerun`` option of ``vslog run`` is the CLI's (``vslog.cli._rerun_option``).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import InvalidValue
from .destination import MODES

if TYPE_CHECKING:
    from ..sink import RunSink

# Rerun's file writer logs a full disk itself (several ERROR lines) before the SDK raises; vslog
# says it in one line (record.save_error). Quiet those two loggers unless the user set RUST_LOG
# (read when Rerun is first imported, which is after this package is).
os.environ.setdefault("RUST_LOG", "warn,re_log_encoding::rrd=off,re_sdk::recording_stream=off")


def live_sink(mode: str, path: Path | None, cfg, *, web_port: int | None = None,
              image_every: int | None = None) -> RunSink:
    """The live Rerun stream of one run.

    Runs streamed to one viewer by one process share a recording, each law under ``/<law>``.

    Args:
        mode: "spawn" (the bundled viewer; without a display it saves to ``path`` and says so),
            "save" (write ``path``) or "serve" (web viewer on 127.0.0.1, URL printed; it keeps
            serving after the run, its pid is printed).
        path: the ``.rrd`` file of "save" and of the fallback of "spawn" (None: none).
        cfg: the run's :class:`vslog_sim.experiment.ExperimentConfig`.
        web_port: the web viewer's port of "serve" (None: Rerun's default).
        image_every: stream every Nth camera frame (None: 3, i.e. 10 Hz: the budget of 2 ms per
            iteration on two cores; 0: no images).

    Raises:
        InvalidValue: an unknown ``mode``, or "save" without a ``path``.
    """
    if mode not in MODES:
        raise InvalidValue("mode", f"must be one of {', '.join(MODES)}, got {mode!r}")
    if mode == "save" and path is None:
        raise InvalidValue("path", "must be given to save a recording (mode 'save')")
    from .live import LIVE_IMAGE_EVERY, RerunSink

    return RerunSink(mode, getattr(cfg, "law_name", cfg.law), path=None if path is None else Path(path),
                     web_port=web_port, image_every=LIVE_IMAGE_EVERY if image_every is None else image_every)


__all__ = ["MODES", "live_sink"]
