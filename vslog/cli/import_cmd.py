"""``vslog import BAG --topics TOPICS.toml --out DIR``: a ROS 2 recording (rosbag2 directory or its
``.mcap``) becomes the run log ``DIR/<law>.mcap``, which every analysis command reads.
See ``docs/real-data.md``."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from vslog.cli._args import nonempty_path

if TYPE_CHECKING:
    from vslog.run_metadata import ImportedFrames


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", metavar="BAG", type=nonempty_path, help="rosbag2 directory or .mcap file")
    parser.add_argument("--topics", required=True, metavar="TOPICS.toml", type=nonempty_path,
                        help="which topics carry what")
    parser.add_argument("--out", required=True, metavar="DIR", type=nonempty_path,
                        help="output directory: DIR/<law>.mcap")
    parser.add_argument("--law", metavar="LAW", help="the law that ran: a built-in or plug-in law's name, "
                        "MODULE:CLASS or FILE.py:CLASS (else TOPICS.toml; docs/laws.md)")
    parser.add_argument("--s-star", nargs="+", type=float, metavar="PX",
                        help="desired features, px from the principal point: 2 per camera and point, "
                        "(u_l, v_l, u_r, v_r) on a stereo pair (else TOPICS.toml)")
    parser.add_argument("--p-star", nargs="+", type=float, metavar="M",
                        help="one camera only: the goal's points in F_e, m, 3 per point (else TOPICS.toml)")
    parser.add_argument("--positioning-s", type=float, metavar="S",
                        help="time from the first frame pair where the secondary phase starts (else TOPICS.toml)")
    parser.add_argument("--no-images", action="store_true", help="do not copy the camera frames into the log")
    parser.add_argument("--force", action="store_true", help="overwrite an existing DIR/<law>.mcap")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from vslog.cli._progress import progress_bar
    from vslog.ros import import_bag, load_topics

    topics = load_topics(args.topics)  # import_bag's InvalidValue names law, s_star, ...: main() says the option
    with progress_bar("import: bag messages", disabled=args.no_progress) as progress:
        res = import_bag(args.bag, topics, args.out, law=args.law, s_star=tuple(args.s_star) if args.s_star else None,
                         p_star=tuple(args.p_star) if args.p_star else None, positioning_s=args.positioning_s,
                         force=args.force, images=not args.no_images, progress=progress)
    print(f"{res.path}: {res.steps} steps from {summary(res.counts)}")
    return 0


def summary(c: ImportedFrames) -> str:
    """What an import kept and dropped, in words (a stereo pair's record or a camera list's)."""
    if "cameras" not in c:
        skipped = c["undecodable_left"] + c["undecodable_right"]
        return (f"{c['pairs_used']} frame pairs ({c['left_dropped']} left and {c['right_dropped']} right frames "
                f"unpaired, {c['pairs_before_first_twist']} pairs before the first twist dropped"
                + (f", {c['undecodable_left']} left and {c['undecodable_right']} right frames without pixels "
                   "or undecodable skipped" if skipped else "") + ")")
    cams = c["cameras"]
    unmatched = " and ".join(f"{n['dropped']} {name}" for name, n in cams.items())
    undecodable = " and ".join(f"{n['undecodable']} {name}" for name, n in cams.items())
    return (f"{c['sets_used']} frame sets ({unmatched} frames unmatched, {c['sets_before_first_twist']} sets before "
            f"the first twist dropped" + (f", {undecodable} frames without pixels or undecodable skipped"
                                          if any(n["undecodable"] for n in cams.values()) else "") + ")")
