"""A sweep's directory made without workers: the runner's own task body and files (``prepare_out_dir``,
``run_kinematic_batch``, ``write_part``, ``merge_parts``), the kept logs where ``vslog sweep
--keep-logs`` puts them (``DIR/logs/<run_id>/<law>.mcap``)."""

from __future__ import annotations

from pathlib import Path

from vslog.sweep import parse_sweep, sweep_text


def make_sweep_dir(text: str, out: Path, *, keep_logs: bool = False) -> Path:
    from vslog_sim.sweep_store import merge_parts, prepare_out_dir, write_part
    from vslog_sim.sweep_tasks import BASE_COLUMNS, run_kinematic_batch

    spec = parse_sweep(text)
    prepare_out_dir(spec, out, force=False)
    runs = list(spec.runs())
    rows, logs = run_kinematic_batch(runs, keep_logs=keep_logs)
    columns = [*BASE_COLUMNS, *spec.keys]
    write_part(out, rows, columns)
    merge_parts(out, columns)
    law = {r.run_id: r.law for r in runs}
    for run_id, data in logs.items():
        (out / "logs" / run_id).mkdir(parents=True, exist_ok=True)
        (out / "logs" / run_id / f"{law[run_id]}.mcap").write_bytes(data)
    return out


#: the right camera's tilt, the key of the small sweeps of the tests of many runs
TILT = "scenario.true.right.rotation_offset_deg[0]"


def tilt_sweep(tilts, positioning_steps: int, secondary_steps: int) -> str:
    """A sweep file of both laws over the right camera's tilt on the ideal rig."""
    return sweep_text({"calibration": "ideal", "positioning_steps": positioning_steps,
                       "secondary_steps": secondary_steps, "law": "both"}, {TILT: list(map(float, tilts))})
