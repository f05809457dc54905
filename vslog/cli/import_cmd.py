"""``vslog import BAG --topics TOPICS.toml --out DIR``: a ROS 2 recording (rosbag2 directory or its
``.mcap``) becomes the run log ``DIR/<law>.mcap``, which every analysis command reads.
See ``docs/real-data.md``."""

from __future__ import annotations

import argparse

from vslog.cli._args import nonempty_path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", metavar="BAG", type=nonempty_path, help="rosbag2 directory or .mcap file")
    parser.add_argument("--topics", required=True, metavar="TOPICS.toml", type=nonempty_path,
                        help="which topics carry what")
    parser.add_argument("--out", required=True, metavar="DIR", type=nonempty_path,
                        help="output directory: DIR/<law>.mcap")
    parser.add_argument("--law", metavar="LAW", help="the law that ran: a built-in or plug-in law's name, "
                        "MODULE:CLASS or FILE.py:CLASS (else TOPICS.toml; docs/laws.md)")
    parser.add_argument("--s-star", nargs=4, type=float, metavar=("U_L", "V_L", "U_R", "V_R"),
                        help="desired features, px from the principal point (else TOPICS.toml)")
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
                         positioning_s=args.positioning_s, force=args.force, images=not args.no_images,
                         progress=progress)
    c = res.counts
    skipped = c["undecodable_left"] + c["undecodable_right"]
    print(f"{res.path}: {res.steps} steps from {c['pairs_used']} frame pairs "
          f"({c['left_dropped']} left and {c['right_dropped']} right frames unpaired, "
          f"{c['pairs_before_first_twist']} pairs before the first twist dropped"
          + (f", {c['undecodable_left']} left and {c['undecodable_right']} right frames without pixels "
             "or undecodable skipped" if skipped else "") + ")")
    return 0
