"""A run killed with SIGKILL mid-way: everything but the last second of sim time reads back."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from vslog.cli import main
from vslog.log import read_run

from .conftest import SUBPROCESS_TIMEOUT_S

DT = 1 / 30

CHILD = r"""
import sys, time
from vslog.log import McapSink
from vslog.log.synthetic import synthetic_metadata, synthetic_run
sink = McapSink(sys.argv[1], image_every=1, image_format="jpeg")
sink.begin(synthetic_metadata())
for st, ob in synthetic_run(100000, with_images=True, width=320, height=240):
    sink.write_step(st, ob)
    print(st.iteration, flush=True)   # the control loop moved on: this step was handed to the log
    time.sleep(float(sys.argv[2]))
"""


@pytest.mark.parametrize("pause", [0.004, 0.0])  # paced like a fast sim, and flat out (queue full)
def test_sigkill_loses_at_most_one_second(tmp_path: Path, capsys, pause: float) -> None:
    if not hasattr(signal, "SIGKILL"):
        pytest.skip("needs SIGKILL")
    path = tmp_path / "crash.mcap"
    proc = subprocess.Popen([sys.executable, "-c", CHILD, str(path), str(pause)], stdout=subprocess.PIPE,
                            text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    assert proc.stdout is not None
    last = -1
    deadline = time.monotonic() + SUBPROCESS_TIMEOUT_S
    while last < 200:
        line = proc.stdout.readline()
        assert line, "the child died before the kill"
        last = int(line)
        assert time.monotonic() < deadline
    proc.send_signal(signal.SIGKILL)
    rest = proc.stdout.read().split()
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    if rest:
        last = int(rest[-1])

    run = read_run(path)
    assert run.truncated
    n = run.n_steps
    np.testing.assert_array_equal(run.arrays["iteration"], np.arange(n))
    lost_s = (last - (n - 1)) * DT
    assert 0 <= lost_s <= 1.0, f"lost {lost_s:.2f} s of sim time ({last + 1} steps handed over, {n} read)"
    assert run.metadata["law"] == "real_stereo"
    assert run.n_images("l") > 0 and run.image("l", run.n_images("l") - 1).shape == (240, 320, 3)

    rc = main(["info", str(path)])
    out = capsys.readouterr().out
    assert rc == 0 and f"truncated: {n} steps readable" in out
