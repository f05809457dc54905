"""Export of runs on rigs of 1 and 3 cameras: the tables name each camera's blob columns; a
ROS 2 bag (a stereo pair's layout) is refused in one line."""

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


def test_a_ros2_bag_of_three_cameras_is_refused(three, tmp_path, capsys):
    code = main(["export", str(three), "--ros2", str(tmp_path / "bag")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "a rig of 3 camera(s)" in err[0]
    assert not (tmp_path / "bag").exists()
