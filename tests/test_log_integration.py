"""The log behind ``vslog run`` with the kinematic backend: what the simulator logged reads back."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("vslog_sim.kinematic")

from vslog.cli import main  # noqa: E402
from vslog.log import read_run  # noqa: E402


def test_kinematic_run_reads_back(tmp_path: Path, capsys) -> None:
    rc = main(["run", "--backend", "kinematic", "--law", "both", "--out", str(tmp_path), "--positioning-steps", "30",
               "--secondary-steps", "30", "--no-progress"])
    assert rc == 0
    capsys.readouterr()
    for law, m in (("real_stereo", 3), ("stacked_mono", 4)):
        run = read_run(tmp_path / f"{law}.mcap")
        assert run.law == law == run.metadata["law"] and not run.truncated and run.n_steps == 60
        assert run.arrays["W"].shape == (60, m, 6)
        assert set(np.unique(run.arrays["phase"])) == {1, 2}
        np.testing.assert_allclose(run.arrays["v_ker"] + run.arrays["v_range"], run.arrays["v_cmd"], atol=1e-9)
        assert run.calibration_true is not None and run.calibration_nominal is not None
        e_T_l = np.linalg.inv(run.frames["e"]) @ run.frames["l"]
        np.testing.assert_allclose(e_T_l, np.broadcast_to(run.calibration_true.e_T_l, e_T_l.shape), atol=1e-9)
    assert main(["run", "--backend", "kinematic", "--law", "real_stereo", "--out", str(tmp_path),
                 "--positioning-steps", "3", "--secondary-steps", "3", "--no-progress"]) == 2  # no overwrite
