"""The ``vslog`` command line: one entry point, one module per command (imported lazily so that
``vslog --help`` and the light commands never import robosuite, MuJoCo or Rerun).

Exit codes: 0 ok, 1 a check failed, 2 bad input (one line on stderr, no traceback); 130 after
Ctrl-C or SIGTERM (nothing half-written is left); 141 when the reader of stdout closed the pipe
early (``| head``), quietly.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys

#: command -> (module, one-line help). Each module has ``add_arguments(parser)`` and ``run(args) -> int``.
COMMANDS: dict[str, tuple[str, str]] = {
    "run": ("vslog.cli.run_cmd", "simulate the two-phase experiment and log it to MCAP (one file per law)"),
    "info": ("vslog.cli.info_cmd", "what a log holds: topics, counts, duration, run metadata, integrity; "
             "any MCAP or rosbag2: its topics, counts, time range (--json)"),
    "report": ("vslog.cli.report_cmd",
               "offline null-space report of one or more runs (Markdown/HTML + figures; --json)"),
    "view": ("vslog.cli.view_cmd", "stream logged runs to Rerun: viewer, .rrd file, or web viewer on 127.0.0.1"),
    "check": ("vslog.cli.check_cmd", "CI gate: assert rules (default: the paper's claims) on runs; JUnit XML"),
    "compare": ("vslog.cli.compare_cmd", "step-aligned differences of two runs with tolerances; metadata changes"),
    "import": ("vslog.cli.import_cmd", "a ROS 2 recording (rosbag2 / .mcap) -> a run log DIR/<law>.mcap"),
    "export": ("vslog.cli.export_cmd", "a run log -> a ROS 2 bag (--ros2) or a table of steps (--parquet, --csv)"),
    "replay": ("vslog.cli.replay_cmd", "what another law would have commanded at every step of a run (open loop): "
               "DIR/<law>.mcap"),
    "bench": ("vslog.cli.bench_cmd", "per-stage cost of the loop and its real-time factor"),
    "sweep": ("vslog.cli.sweep_cmd",
              "run a sweep file (grid x Monte Carlo) here or on Ray: one table, DIR/results.parquet"),
}


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2 (argparse's default prints usage too)
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    from vslog import __version__

    parser = _Parser(prog="vslog", description="Record-and-replay analysis of stereo visual servoing "
                     "(Martinet & Cervera, ICRA 2001: stacking Jacobians properly).")
    parser.add_argument("--version", action="version", version=f"vslog {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, (module, help_) in COMMANDS.items():
        p = sub.add_parser(name, help=help_, description=help_)
        p.set_defaults(_module=module, _parser=p)
        importlib.import_module(module).add_arguments(p)
    return parser


def main(argv: list[str] | None = None) -> int:
    from vslog.cli._errors import message
    from vslog.errors import BadInput, InvalidValue

    parser = build_parser()
    args = parser.parse_args(argv)
    args._argv = list(sys.argv[1:] if argv is None else argv)  # which options were given (vslog run --from)
    if args.command is None:
        parser.print_help(sys.stderr)
        print("vslog: error: a command is needed (see the list above; vslog COMMAND --help)", file=sys.stderr)
        return 2
    from vslog.cli._stop_signals import interrupt_on

    try:
        with interrupt_on(signal.SIGINT, signal.SIGTERM):  # ``kill PID`` as Ctrl-C: nothing half-written is left
            status = int(importlib.import_module(args._module).run(args) or 0)
        sys.stdout.flush()  # a closed pipe shows here, not in the interpreter's exit
        return status
    except BrokenPipeError:
        # The reader stopped (``vslog info --json | head``): not an error of ours; no traceback.
        # Point stdout at /dev/null so that the interpreter's final flush does not raise again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141  # 128 + SIGPIPE, what a shell reports for a command killed by the closed pipe
    except (BadInput, InvalidValue) as exc:
        print(f"vslog {args.command}: {message(exc, args)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"vslog {args.command}: interrupted", file=sys.stderr)
        return 130


def entry() -> None:
    """The ``vslog`` program: :func:`main`, then the process's exit.

    A Rerun stream whose file writer died (a full disk) cannot be closed: rerun 0.41's
    ``disconnect`` and its exit hook wait for that thread for ever. Its file is already
    discarded and the error reported, so the process then ends without the interpreter's
    shutdown (streams flushed first)."""
    status = main()
    live = sys.modules.get("vslog.viewer.live")
    if live is not None and live.stuck_streams():
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(status)
    sys.exit(status)


if __name__ == "__main__":
    entry()
