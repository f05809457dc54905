"""Commands that take many runs (``report``, ``view``, ``export``): run paths, directories and
``--where EXPR`` (:mod:`vslog.log.runs`, :mod:`vslog.log.where`)."""

from __future__ import annotations

import argparse

WHERE_HELP = ("keep the runs whose configuration EXPR selects, e.g. \"law == 'stacked_mono' and "
              "scenario.true.right.rotation_offset_deg[0] < -0.5\" (keys as in sweep files: law, run.<option>, "
              "scenario.<path>, target.name, run_id)")


def add_where(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--where", metavar="EXPR", help=WHERE_HELP)


def select_runs(paths, where: str | None):
    """:func:`vslog.log.runs.read_runs`.

    Args:
        paths: the files, run directories or a sweep's directory given.
        where: the ``--where`` expression (None: every run); its errors are said as ``--where``
            by the CLI's error translation, ``vslog.cli._errors``.
    """
    from vslog.log.runs import read_runs

    return read_runs(paths, where)
