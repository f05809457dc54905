"""``vslog view``: send logged runs to Rerun (the bundled viewer, an ``.rrd`` file, or a web viewer
on 127.0.0.1), in the paper's figure layout, with the offline analysis as extra series."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from vslog.cli._args import nonempty_path, port_pair
from vslog.errors import BadInput

#: ``--serve`` without PORT (argparse does not pass ``const`` through ``type``, so no PORT a user
#: types can equal it).
DEFAULT_PORTS = "default"


def add_arguments(p: argparse.ArgumentParser) -> None:
    from vslog.cli._runs import add_where

    p.add_argument("runs", nargs="+", type=Path, metavar="RUN",
                   help="run logs or directories (every *.mcap under them: a sweep's kept logs, ...); two runs (e.g. "
                        "the two laws) go side by side in one recording, three or more are overlaid")
    target = p.add_mutually_exclusive_group()
    target.add_argument("--save", type=nonempty_path, metavar="FILE.rrd", help="write a Rerun recording file")
    target.add_argument("--serve", nargs="?", type=port_pair, const=DEFAULT_PORTS, default=None, metavar="PORT",
                        help="serve a web viewer on 127.0.0.1, print its URL and keep serving until Ctrl-C. "
                             "It takes two ports: without PORT, 9090 (the page) and 9876 (the data stream, "
                             "gRPC); with PORT, PORT and PORT+1")
    target.add_argument("--spawn", action="store_true",
                        help="open the bundled Rerun viewer (the default when there is a display; "
                             "without one the recording is saved next to the first run instead)")
    p.add_argument("--force", action="store_true", help="overwrite an existing .rrd")
    p.add_argument("--no-analysis", action="store_true",
                   help="leave out the recomputed series (vslog_analysis.recompute) of the report")
    p.add_argument("--overlay", action="append", metavar="FIELD",
                   help="plot this step field for every run in one view of an 'overlay' tab, one colour per run "
                        "(a column of vslog export's table: v_cmd.5 is W_z, s.1 is v_l; repeatable; default with "
                        "three runs or more: v_cmd.5)")
    add_where(p)


def default_rrd(runs: list[Path]) -> Path:
    """Next to the first run: ``RUN.rrd``, ``RUN+RUN2.rrd`` for two runs, ``RUN+N_more.rrd`` for more."""
    first = runs[0]
    if len(runs) > 2:
        return first.with_name(f"{first.stem}+{len(runs) - 1}_more.rrd")
    return first.with_name("+".join(p.stem for p in runs) + ".rrd")


def run(args: argparse.Namespace) -> int:
    runs, labels = _runs(args)
    if args.save is not None and args.save.suffix != ".rrd":
        raise BadInput(f"--save {args.save}: the file name must end in .rrd (the viewer recognises it by that)")
    if args.serve is not None:
        mode = "serve"
    elif args.save is not None:
        mode = "save"
    else:
        mode = "spawn"  # without a display open_recording saves instead, and says so
    web_port = None if args.serve in (None, DEFAULT_PORTS) else args.serve
    if mode == "serve":
        from vslog.viewer.destination import check_port_free, ports_for

        web, grpc = ports_for(web_port)  # before reading anything: a taken port is the user's to fix first
        check_port_free(web, "web viewer")
        check_port_free(grpc, "gRPC")
    save_path = args.save or default_rrd(runs)
    _check_save_path(save_path, mode, args.force)

    import signal

    from vslog.cli._stop_signals import interrupt_on
    from vslog.viewer.replay import replay_runs

    # kill PID / a closed terminal stop it as Ctrl-C does: the web viewer's child is never left behind
    with interrupt_on(signal.SIGTERM, signal.SIGHUP):
        try:  # the .rrd is written under a temporary name and renamed when whole (Opened.commit)
            opened = replay_runs(runs, mode, save_path=save_path, web_port=web_port, analysis=not args.no_analysis,
                                 overlay_fields=args.overlay, labels=labels)
        except OSError as exc:
            from vslog.outputs import write_error

            raise write_error(save_path, exc) from None
        if opened.mode == "serve":
            _serve(opened.server)
            return 0
    _say_where(opened)
    return 0


def _runs(args: argparse.Namespace) -> tuple[list[Path], list[str] | None]:
    """The run logs to show (directories and ``--where`` selected) and their labels (None: the
    viewer's own); each one a regular file, checked before any port is taken or file written."""
    runs = [Path(r) for r in args.runs]
    labels = None
    if args.where is not None or any(r.is_dir() for r in runs):  # directories, a selection
        from vslog.cli._runs import select_runs

        selected = select_runs(runs, args.where)
        runs, labels = selected.paths, selected.labels
    for r in runs:
        if not r.exists():
            raise BadInput(f"{r}: no such file")
        if not r.is_file():  # checked before any port is taken or file written
            raise BadInput(f"{r}: {'is a directory' if r.is_dir() else 'not a regular file'}, not a run log")
    return runs, labels


def _check_save_path(save_path: Path, mode: str, force: bool) -> None:
    """A recording to be saved (``--save``, or spawn without a display) does not overwrite a file
    unless forced, and ``--save``'s directory takes a file, before the (long) replay."""
    from vslog.viewer.destination import has_display

    if (mode == "save" or (mode == "spawn" and not has_display())) and save_path.exists() and not force:
        raise BadInput(f"{save_path} already exists (use --force to overwrite, or --save FILE.rrd)")
    if mode == "save":
        from vslog.outputs import temporary_name, write_error

        probe = temporary_name(save_path)
        try:  # probe the directory before the (long) replay; the .rrd is written there under this name
            save_path.parent.mkdir(parents=True, exist_ok=True)
            with open(probe, "ab"):
                pass
            probe.unlink()
        except OSError as exc:
            raise write_error(save_path, exc) from None


def _say_where(opened) -> None:
    """Where the recording went: the file saved, or the viewer it was sent to."""
    from vslog.viewer.destination import DEFAULT_GRPC_PORT, note

    if opened.mode == "save":
        note(f"wrote {opened.path} (open it with: uv run rerun {opened.path})")
    elif opened.mode == "spawn":
        pid = f"pid {opened.viewer_pid}, " if opened.viewer_pid else "already running, "
        note(f"sent to the Rerun viewer ({pid}listening on 127.0.0.1:{DEFAULT_GRPC_PORT})")


def _serve(server) -> None:
    """Print the URL, serve until Ctrl-C, SIGTERM or SIGHUP (or the server ends), stop the server."""
    from vslog.viewer.destination import note

    try:
        print(f"Rerun web viewer: {server.url}", flush=True)
        note(f"serving on 127.0.0.1 until Ctrl-C (or kill {os.getpid()})")
        server.process.wait()
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
