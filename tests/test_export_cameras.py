"""Export of runs on rigs of 1 and 3 cameras: the tables name each camera's blob columns; a
ROS 2 bag's topics file gives each camera's nominal pose (the round trip with frames:
tests/test_ros_cameras.py)."""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest

from vslog.cli import main
from vslog.log import read_run


@pytest.fixture(scope="module")
def three(tmp_path_factory):
    d = tmp_path_factory.mktemp("export_cameras")
    assert main(["run", "--no-progress", "--out", str(d), "--experiment", "three-cameras", "--law", "stacked_mono",
                 "--positioning-steps", "20", "--secondary-steps", "5"]) == 0
    return d / "stacked_mono.mcap"


def test_the_table_has_a_blob_column_per_camera(three, tmp_path, capsys):
    out = tmp_path / "t.parquet"
    assert main(["export", str(three), "--parquet", str(out)]) == 0
    table = pq.read_table(out)
    names = set(table.column_names)
    assert {"blob_left.u", "blob_right.u", "blob_top.u", "s.5"} <= names and "s.6" not in names
    np.testing.assert_array_equal(table.column("blob_top.v").to_numpy(), read_run(three).arrays["blob_v"][:, 2])


def test_a_ros2_bag_of_three_cameras_has_their_poses(three, tmp_path):
    from vslog.ros import load_topics

    assert main(["export", str(three), "--ros2", str(tmp_path / "bag"), "--no-progress"]) == 0
    topics = load_topics(tmp_path / "bag" / "topics.toml")
    rig = read_run(three).calibration_nominal
    assert not topics.stereo and [c.name for c in topics.cameras] == list(rig.names) == ["left", "right", "top"]
    assert topics.cameras[2].image == "/vslog/top/image/compressed"
    for cam, want in zip(topics.cameras, rig.cameras, strict=True):
        assert cam.e_T_c is not None and np.allclose(cam.e_T_c, want.e_T_c, rtol=0, atol=1e-15)
