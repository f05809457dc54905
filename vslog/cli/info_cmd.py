"""``vslog info RUN.mcap [--json]``: topics, schemas, message counts, duration, run metadata and
integrity of a log. The verdict: complete, truncated (a crashed run: how many steps it holds),
stopped early (and why); a corrupt log is an error (exit 2) naming the byte offset. Any other MCAP
file, or a rosbag2 directory, gets its topics, schemas, counts and time range."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from vslog.cli._args import nonempty_path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("runs", nargs="+", metavar="RUN.mcap", type=nonempty_path, help="run log(s) to describe")
    parser.add_argument("--json", action="store_true", help="print JSON (a list when several runs are given)")


def run(args: argparse.Namespace) -> int:
    infos = [_describe(p) for p in args.runs]
    if args.json:
        print(json.dumps(infos[0] if len(infos) == 1 else infos, indent=2, default=str))
        return 0
    from vslog.cli._console import make_console

    console = make_console()
    for info in infos:
        if "integrity" in info:
            _print(console, info)
        else:
            _print_listing(console, info)
    return 0


def _describe(path: Path) -> dict:
    """A vslog run log: ``inspect_log``; any other MCAP file or a rosbag2 directory: its listing
    (after the same structure and CRC checks as every command's reader of run logs)."""
    from vslog.errors import BadInput
    from vslog.log import inspect_log
    from vslog.log.mcap_listing import list_recording

    try:
        listing = list_recording(path)
    except BadInput:
        if path.is_dir():  # a bag directory: its reader's error is the one to show
            raise
        return inspect_log(path)  # a truncated run log, or the reader's own error for a bad file
    return inspect_log(path) if listing["vslog_log"] else listing


def _print_listing(console, info: dict) -> None:
    from rich.table import Table

    dur = info["duration_s"]
    console.print(f"[bold]{info['path']}[/]  {info['size_bytes'] / 1e6:.1f} MB  {info['kind']}, not a vslog run log: "
                  f"{info['messages']} messages" + (f" over {dur:.3f} s" if dur is not None else ""), soft_wrap=True)
    if info["start_time_ns"] is not None:
        console.print(f"time range: {info['start_time_ns'] / 1e9:.9f} .. {info['end_time_ns'] / 1e9:.9f} s",
                      soft_wrap=True)
    table = Table()
    for col in ("topic", "schema", "encoding"):
        table.add_column(col)
    table.add_column("messages", justify="right")
    for t in info["topics"]:
        table.add_row(t["topic"], t["schema"], t["encoding"], str(t["messages"]))
    console.print(table)


def _status(info: dict) -> str:
    from rich.markup import escape

    if info["completeness"] == "truncated":
        return (f"[bold yellow]truncated: {info['steps']} steps readable[/] "
                "(the end of the log is missing: the run did not finish)")
    if info["completeness"] == "stopped_early":
        return f"[bold yellow]stopped early: {info['steps']} steps[/] ({escape(str(info['stopped_reason']))})"
    return f"[green]complete[/]: {info['steps']} steps"


class _Fields(list):
    """``key  value`` lines (not a table: a table pads each line to its longest value)."""

    def add_row(self, key: str, value: str) -> None:
        self.append((key, value))

    def print(self, console) -> None:
        from rich.markup import escape

        width = max((len(k) for k, _ in self), default=0)
        for key, value in self:
            console.print(f"[dim]{key:<{width}}[/]  {escape(value)}", soft_wrap=True)


def _print(console, info: dict) -> None:
    from rich.markup import escape  # every string from the log is text, never markup
    from rich.table import Table

    meta = info["metadata"].get("vslog.run", {})
    # soft_wrap: scripts grep these lines, keep each on one line whatever the width
    console.print(f"[bold]{escape(str(info['path']))}[/]  {info['size_bytes'] / 1e6:.1f} MB", soft_wrap=True)
    console.print(_status(info), soft_wrap=True)
    head = _Fields()
    head.add_row("duration", f"{info['duration_s']:.3f} s sim time "
                             f"({info['start_time_s']:.3f} .. {info['end_time_s']:.3f})")
    for key in ("law", "seed"):
        if key in meta:
            head.add_row(key, str(meta[key]))
    if isinstance(meta.get("scenario"), dict):
        head.add_row("scenario", str(meta["scenario"].get("name", meta["scenario"])))
    if isinstance(meta.get("backend"), dict):
        backend = dict(meta["backend"])
        name = str(backend.pop("name", "?"))
        head.add_row("backend", f"{name} ({_items(backend)})" if backend else name)
    cfg = meta.get("config")
    if isinstance(cfg, dict):
        head.add_row("config", _items(cfg))
    if "command_line" in meta:
        head.add_row("command", " ".join(map(str, meta["command_line"])))
    versions = meta.get("versions")
    if isinstance(versions, dict):
        head.add_row("versions", ", ".join(f"{k} {v}" for k, v in versions.items() if k != "platform"))
    integ = info["integrity"]
    head.add_row("integrity", f"summary {'present' if integ['summary'] else 'absent'}, "
                 f"{integ['chunks']} chunks {_codecs(integ['chunk_compression'])}, chunk CRCs {integ['chunk_crcs']}, "
                 f"data CRC {integ['data_crc']}, summary CRC {integ['summary_crc']}")
    others = [name for name in info["metadata"] if name != "vslog.run"]
    if others:
        head.add_row("metadata", ", ".join(others))
    head.print(console)
    table = Table(title=None, show_lines=False)
    table.add_column("topic")
    table.add_column("schema")
    table.add_column("messages", justify="right")
    for t in info["topics"]:
        table.add_row(escape(str(t["topic"])), escape(str(t["schema"])), str(t["messages"]))
    console.print(table)


def _codecs(d: dict) -> str:
    return "(" + ", ".join(f"{k}" for k in d) + ")" if d else ""


def _items(d: dict) -> str:
    """``k=v, ...`` in full; floats to 6 significant digits (0.0333333, not 0.03333333333333333)."""
    return ", ".join(f"{k}={_value(v)}" for k, v in d.items())


def _value(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, dict):
        return "{" + _items(v) + "}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    return str(v)
