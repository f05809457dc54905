"""The robosuite sweep worker (the body of the Ray actor, here without Ray): it reuses its
environment while the world stays the same and rebuilds it for another calibration."""

from __future__ import annotations

import pytest

from vslog.sweep import parse_sweep, sweep_text

pytestmark = pytest.mark.robosuite
pytest.importorskip("vslog_sim.robosuite")

SWEEP = sweep_text({"backend": "robosuite", "calibration": "rough", "positioning_steps": 8, "secondary_steps": 4,
                    "law": "stacked_mono"},
                   {"scenario.true.right.rotation_offset_deg[0]": [-0.5, -0.6], "run.gamma": [0.2, 0.3]})


def test_the_worker_reuses_its_environment_within_a_world():
    from vslog_sim.sweep_tasks import RobosuiteWorker

    runs = list(parse_sweep(SWEEP).runs())[:3]  # (tilt, gamma): (-0.5, 0.2), (-0.5, 0.3), (-0.6, 0.2)
    worker = RobosuiteWorker()
    rows = []
    try:
        for spec in runs:
            got, logs = worker.run(spec)
            assert logs == {} and len(got) == 1
            rows.append(got[0])
    finally:
        if worker.backend is not None:
            worker.backend.close()
    assert [r["status"] for r in rows] == ["ok"] * 3, [r.get("error") for r in rows]
    assert [r["env_builds"] for r in rows] == [1, 1, 2]
    assert all(r["backend"] == "robosuite" and r["steps"] == 12 for r in rows)
    assert rows[0]["run.gamma"] == 0.2 and rows[1]["run.gamma"] == 0.3
