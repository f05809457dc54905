"""``vslog info RUN.mcap [--json]``: topics, schemas, message counts, duration, run metadata and
integrity of a log. The verdict: complete, truncated (a crashed run: how many steps it holds),
stopped early (and why); a corrupt log is an error (exit 2) naming the byte offset."""

from __future__ import annotations

import argparse
import json


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("runs", nargs="+", metavar="RUN.mcap", help="run log(s) to describe")
    parser.add_argument("--json", action="store_true", help="print JSON (a list when several runs are given)")


def run(args: argparse.Namespace) -> int:
    from vslog.log import inspect

    infos = [inspect(p) for p in args.runs]
    if args.json:
        print(json.dumps(infos[0] if len(infos) == 1 else infos, indent=2, default=str))
        return 0
    from vslog.cli._console import make_console

    console = make_console()
    for info in infos:
        _print(console, info)
    return 0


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
    from rich.table import Table

    meta = info["metadata"].get("vslog.run", {})
    # soft_wrap: scripts grep these lines, keep each on one line whatever the width
    console.print(f"[bold]{info['path']}[/]  {info['size_bytes'] / 1e6:.1f} MB", soft_wrap=True)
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
        table.add_row(t["topic"], t["schema"], str(t["messages"]))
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
