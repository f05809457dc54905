"""Runs as tables: RunLog.to_arrow / to_pandas and vslog export --parquet / --csv, read back by
pyarrow's Parquet reader and Python's csv module."""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from vslog.log import McapSink, read_run
from vslog.log.synthetic import synthetic_metadata, synthetic_run

from .conftest import vslog


@pytest.fixture(scope="module")
def run_path(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("tables") / "run.mcap"
    with McapSink(path, image_format="none") as sink:
        sink.begin(synthetic_metadata("stacked_mono"))
        for step, obs in synthetic_run(320, law="stacked_mono"):
            sink.write_step(step, obs)
        sink.end({})
    return path


def test_arrow_columns(run_path: Path) -> None:
    run = read_run(run_path)
    t = run.to_arrow()
    a = run.arrays
    assert t.num_rows == run.n_steps
    names = t.column_names
    assert names[:5] == ["iteration", "sim_time", "phase", "phase_id", "valid"]
    assert [f"s.{i}" for i in range(4)] == [n for n in names if n.startswith("s.")]
    assert [f"v_cmd.{i}" for i in range(6)] == [n for n in names if n.startswith("v_cmd.")]
    assert [f"L.{i}.{j}" for i in range(4) for j in range(6)] == [n for n in names if n.startswith("L.")]
    assert np.array_equal(t["L.2.3"].to_numpy(), a["L"][:, 2, 3])
    assert np.array_equal(t["W.3.5"].to_numpy(), a["W"][:, 3, 5])
    assert np.array_equal(t["v_cmd.5"].to_numpy(), a["v_cmd"][:, 5])
    assert np.array_equal(t["blob_right.area"].to_numpy(), a["blob_area"][:, 1])
    assert set(t["phase"].to_pylist()) == {"positioning", "secondary"}
    assert json.loads(t.schema.metadata[b"vslog.run"])["law"] == "stacked_mono"


def test_pandas(run_path: Path) -> None:
    df = read_run(run_path).to_pandas()
    assert df.shape[0] == 320 and df["phase"].iloc[-1] == "secondary"
    assert df.attrs["vslog.run"]["law"] == "stacked_mono"


def test_pandas_missing_names_the_extra(run_path: Path, monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "pandas", None)  # import pandas now raises ImportError
    with pytest.raises(ImportError, match=r"vslog\[pandas\]"):
        read_run(run_path).to_pandas()


def test_export_parquet_and_csv(run_path: Path, tmp_path: Path) -> None:
    import pyarrow.parquet as pq

    run = read_run(run_path)
    pq_path, csv_path = tmp_path / "run.parquet", tmp_path / "run.csv"
    assert vslog("export", str(run_path), "--parquet", str(pq_path)).returncode == 0
    assert vslog("export", str(run_path), "--csv", str(csv_path)).returncode == 0
    t = pq.read_table(pq_path)
    assert np.array_equal(t["s.1"].to_numpy(), run.arrays["s"][:, 1])
    with open(csv_path, newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == run.n_steps
    assert float(rows[7]["v_cmd.3"]) == pytest.approx(run.arrays["v_cmd"][7, 3], rel=1e-15)
    assert rows[0]["phase"] == "positioning" and rows[0]["valid"] == "true"
    r = vslog("export", str(run_path), "--csv", str(csv_path))
    assert r.returncode == 2 and "--force" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert vslog("export", str(run_path), "--csv", str(csv_path), "--force").returncode == 0
    r = vslog("export", str(run_path), "--csv", str(tmp_path))
    assert r.returncode == 2 and "directory" in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.csv", "run.parquet"]
