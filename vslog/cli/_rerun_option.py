"""``vslog run --rerun [spawn | save [PATH] | serve [PORT]]``: the option, its parsing and the
live sinks it asks for (the sinks themselves are :func:`vslog.viewer.live_sink`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from vslog.defaults import BOTH_LAWS
from vslog.errors import BadInput
from vslog.viewer.destination import MODES


def add_rerun_argument(parser: argparse.ArgumentParser) -> None:
    """``--rerun [spawn | save [PATH] | serve [PORT]]`` for ``vslog run``."""
    parser.add_argument(
        "--rerun", nargs="*", default=None, metavar="MODE",
        help="stream the run live to Rerun: 'spawn' (the bundled viewer; without a display it saves "
             "instead), 'save [PATH]' (PATH: FILE.rrd, or a directory that gets <law>.rrd; default "
             "DIR/<law>.rrd next to the MCAP), 'serve [PORT]' (web viewer on 127.0.0.1, prints the URL; ports 9090 "
             "and 9876, or PORT and PORT+1). --rerun alone: spawn with a display, else save")


def parse_rerun(values: list[str], out: Path, laws: list[str]) -> tuple[str, dict[str, Path | None], int | None]:
    """What ``--rerun`` asks for.

    Args:
        values: the option's values (empty: ``--rerun`` alone, spawn with a display, else save).
        out: the run directory (``DIR/<law>.rrd`` by default).
        laws: the names of the laws that run.

    Returns:
        ``(mode, law -> .rrd path for save/spawn fallback, web port)``.

    Raises:
        BadInput: a bad mode, a bad port or a PATH.rrd given for several laws.
    """
    from vslog.viewer.destination import has_display

    if not values:
        values = ["spawn" if has_display() else "save"]
    mode, rest = values[0], values[1:]
    if mode not in MODES:
        raise BadInput(f"--rerun: unknown mode {mode!r} (choose spawn, save [PATH] or serve [PORT])")
    if len(rest) > 1 or (rest and mode == "spawn"):
        raise BadInput(f"--rerun {mode}: unexpected argument(s) {' '.join(rest)}")
    web_port = None
    default = {law: out / f"{law}.rrd" for law in laws}
    paths: dict[str, Path | None] = dict(default)
    if mode == "serve" and rest:
        try:
            web_port = int(rest[0])
        except ValueError:
            raise BadInput(f"--rerun serve: PORT must be an integer, got {rest[0]!r}") from None
        if not 0 < web_port < 65535:
            raise BadInput(f"--rerun serve: PORT must be in 1..65534, got {web_port}")
    if mode == "save" and rest:
        p = Path(rest[0])
        if not rest[0].strip():
            raise BadInput("--rerun save: an empty PATH (give FILE.rrd or a directory)")
        if p.suffix != ".rrd" and not p.is_dir() and (p.suffix or p.exists()):
            # x.txt would become a directory named x.txt: PATH is FILE.rrd or a directory
            raise BadInput(f"--rerun save {p}: neither FILE.rrd nor a directory (an .rrd name, or a directory "
                           "name without a suffix, which is created)")
        if p.suffix == ".rrd":
            if len(laws) > 1:
                raise BadInput(f"--rerun save {p}: one file for {len(laws)} laws; give a directory instead")
            paths = {laws[0]: p}
        else:
            paths = {law: p / f"{law}.rrd" for law in laws}
    return mode, paths, web_port


def live_sinks_from_args(args: argparse.Namespace, laws: list[str] | None = None):
    """The live sinks of ``--rerun``, for ``run_laws(extra_sinks=...)``.

    ``--rerun`` is checked (and a serve port being free) before anything runs.

    Args:
        args: the parsed command line.
        laws: the names of the laws that run (None: from ``--law``).

    Returns:
        None without ``--rerun``, else ``cfg -> [sink]``.

    Raises:
        BadInput: a bad ``--rerun``, a port taken, or an ``.rrd`` that exists without ``--force``.
    """
    values = getattr(args, "rerun", None)
    if values is None:
        return None
    if laws is None:
        laws = list(BOTH_LAWS) if args.law == "both" else [args.law]
    mode, paths, web_port = parse_rerun(values, Path(args.out), laws)
    from vslog.viewer.destination import has_display

    if mode == "serve":
        from vslog.viewer.destination import check_port_free, ports_for

        web, grpc = ports_for(web_port)
        check_port_free(web, "web viewer")
        check_port_free(grpc, "gRPC")
    if mode == "save" or (mode == "spawn" and not has_display()):
        existing = sorted(str(p) for p in paths.values() if p is not None and p.exists())
        if existing and not getattr(args, "force", False):
            raise BadInput(f"{', '.join(existing)} already {'exist' if len(existing) > 1 else 'exists'} "
                           "(use --force to overwrite)")
    from vslog.viewer import live_sink

    return lambda cfg: [live_sink(mode, paths.get(cfg.law_name), cfg, web_port=web_port)]
