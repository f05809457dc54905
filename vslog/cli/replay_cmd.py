"""``vslog replay``: the commands another law would have given at every step of a logged run
(open loop), written as ``DIR/<law>.mcap`` with the run log's schema (:mod:`vslog.replay`)."""

from __future__ import annotations

import argparse

from vslog.cli._args import nonempty_path
from vslog.errors import BadInput, InvalidValue

#: replay_run's option -> the option that sets it, for error messages.
OPTION_OF = {"lam": "--lambda", "gamma": "--gamma", "law": "--law", "interaction": "--interaction",
             "depth": "--depth", "s_star": "--s-star", "projector": "--projector",
             "projector_switch": "--projector-switch", "rtol": "--pinv-threshold", "out_dir": "--out"}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("run_log", type=nonempty_path, metavar="RUN.mcap",
                   help="the run to replay: a vslog run, an imported ROS 2 recording (vslog import) or a replay")
    p.add_argument("--law", required=True, metavar="LAW",
                   help="the law to evaluate: real_stereo, stacked_mono, an installed plug-in, MODULE:CLASS or "
                        "FILE.py:CLASS (docs/laws.md)")
    p.add_argument("--out", type=nonempty_path, required=True, metavar="DIR", help="writes DIR/<law>.mcap")
    p.add_argument("--lambda", dest="lam", type=float, default=None, help="primary-task gain, 1/s (default: the log's)")
    p.add_argument("--gamma", type=float, default=None, help="secondary-task gain (default: the log's)")
    p.add_argument("--s-star", type=float, nargs="+", default=None, metavar="PX",
                   help="desired features, 4 per point, px (default: the log's)")
    p.add_argument("--interaction", choices=("desired", "current", "mean"), default=None,
                   help="where the law's matrices are evaluated (default: the log's)")
    p.add_argument("--depth", choices=("estimated", "true"), default=None,
                   help="depth at the current features (default: the log's; true needs the log's ground truth)")
    p.add_argument("--projector", choices=("classic", "large"), default=None,
                   help="the secondary task's projection operator (default: the log's; docs/laws.md)")
    p.add_argument("--projector-switch", type=float, nargs=2, default=None, metavar=("E0", "E1"),
                   help="the large operator's switch, in e1's units (default: the log's)")
    p.add_argument("--pinv-threshold", type=float, default=None, metavar="X",
                   help="W+ drops singular values below X times the largest (default: the log's)")
    p.add_argument("--force", action="store_true", help="overwrite DIR/<law>.mcap")
    p.add_argument("--json", action="store_true", help="print what was written as JSON")


def run(args: argparse.Namespace) -> int:
    import json
    import sys

    from vslog.replay import replay_run

    given = {"lam": args.lam, "gamma": args.gamma, "interaction": args.interaction, "depth": args.depth,
             "s_star": args.s_star, "projector": args.projector, "projector_switch": args.projector_switch,
             "pinv_threshold": args.pinv_threshold}
    try:
        res = replay_run(args.run_log, args.law, args.out, force=args.force, **given)
    except (InvalidValue, BadInput):
        raise  # the library's own words: main() names the options (vslog.cli._errors)
    except ValueError as exc:  # the law's own checks of s* (a positive disparity, the number of features)
        raise BadInput(f"--s-star: {exc}" if args.s_star else f"{args.run_log}: the log's s*: {exc}") from None
    if args.json:
        json.dump({"path": str(res.path), "law": res.law, "steps": res.steps, "source": str(res.source),
                   "options": res.options}, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        print(f"vslog replay: {res.steps} steps of {res.source} with law {res.law} -> {res.path}")
    return 0
