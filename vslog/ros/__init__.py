"""ROS 2 bags in and out (``rosbags``: pure Python, no ROS installation).

    from vslog.ros import import_bag, export_bag, load_topics
    import_bag("session_bag", load_topics("TOPICS.toml"), "runs/")   # -> runs/<law>.mcap
    export_bag("runs/real_stereo.mcap", "real_stereo_bag")           # rosbag2, MCAP storage

See ``docs/real-data.md`` and ``docs/export.md``.
"""

from .bag_export import EXPORT_TOPICS, export_bag
from .bag_import import FrameSets, ImportResult, import_bag, match_frames, pair_frames
from .topics import Topics, load_topics, parse_topics

__all__ = ["EXPORT_TOPICS", "FrameSets", "ImportResult", "Topics", "export_bag", "import_bag", "load_topics",
           "match_frames", "pair_frames", "parse_topics"]
