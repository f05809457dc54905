"""`vslog sweep` through real subprocesses on a real two-node Ray cluster on this machine, and
without ``--address`` on worker processes of this machine.

One module fixture starts a head node and a second node (`ray start --head --port P --num-cpus 1`,
`ray start --address ...`) with token authentication (a token made for the test, in the
environment: nothing is written to ~/.ray), each in its own process group, waits until the
cluster answers with both nodes' CPUs, and ends exactly those process groups at teardown (also
when a test fails).
"""

from __future__ import annotations

import json
import math
import os
import secrets
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from vslog.sweep import RandomParam, parse_sweep, sweep_text

from .conftest import one_line_exit_2, vslog, vslog_env

pytestmark = pytest.mark.slow
#: The environment of the cluster's nodes and of every `vslog sweep --address` here: token
#: authentication with a token of the test's own.
ENV = vslog_env(RAY_AUTH_MODE="token", RAY_AUTH_TOKEN=secrets.token_hex(32))
RAY = Path(sys.executable).with_name("ray")
#: A bound on waiting for the cluster that only a broken one reaches (a loaded machine takes minutes).
PATIENCE_S = 600.0

SWEEP = sweep_text({"backend": "kinematic", "calibration": "rough", "positioning_steps": 60, "secondary_steps": 60},
                   {"scenario.true.right.rotation_offset_deg[0]": [0.0, -0.5, -1.0], "run.feature_noise": [0.0, 0.5]},
                   "random", [RandomParam("scenario.true.right.position_offset_m[1]", "uniform", -0.004, 0.004)],
                   samples=4, seed=2)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start_node(args: list[str], log: Path) -> subprocess.Popen:
    out = log.open("w")
    return subprocess.Popen([str(RAY), "start", *args, "--num-cpus", "1", "--node-ip-address", "127.0.0.1",
                             "--disable-usage-stats", "--block"], stdout=out, stderr=subprocess.STDOUT,
                            env=ENV, start_new_session=True)


def _wait_for(log: Path, text: str, proc: subprocess.Popen, timeout: float = PATIENCE_S) -> None:
    t0 = time.time()
    while time.time() - t0 < timeout:
        if text in log.read_text():
            return
        if proc.poll() is not None:
            raise RuntimeError(f"ray start exited: {log.read_text()[-2000:]}")
        time.sleep(0.5)
    raise TimeoutError(f"no {text!r} in {log}")


def _stop(proc: subprocess.Popen) -> None:
    """End the node's own process group (the processes this test started, nothing else)."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=10)
            time.sleep(1)
        except subprocess.TimeoutExpired:
            pass


def _start_cluster(tmp: Path, nodes: list[subprocess.Popen], n_nodes: int, temp: str) -> str:
    """A head and ``n_nodes - 1`` more nodes, one CPU each (their processes appended to
    ``nodes``; Ray's own files in ``temp``: a short path, AF_UNIX paths are limited to 107
    bytes), answering with every CPU: its address."""
    port = _free_port()

    def start(args: list[str], log: Path) -> None:
        # Ray gives a raylet 30 s (fixed) to register: a loaded machine can miss it, so try again
        for attempt in range(3):
            nodes.append(_start_node(args, log))
            try:
                return _wait_for(log, "Ray runtime started", nodes[-1])
            except RuntimeError:
                _stop(nodes.pop())
                if attempt == 2:
                    raise

    start(["--head", "--port", str(port), "--include-dashboard=false", "--temp-dir", temp], tmp / "head.log")
    for i in range(1, n_nodes):
        start(["--address", f"127.0.0.1:{port}"], tmp / f"node{i}.log")
    address = f"127.0.0.1:{port}"
    _wait_until_answering(address, cpus=n_nodes)
    return address


def _ray_temp():
    """A short directory for Ray's own files (removed after)."""
    return tempfile.TemporaryDirectory(prefix="vslog-ray-", dir="/tmp", ignore_cleanup_errors=True)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """ADDR of a two-node cluster: a head and a second node, one CPU each."""
    if not RAY.exists():
        pytest.skip("no ray CLI in this environment (vslog[sweep])")
    nodes: list[subprocess.Popen] = []
    with _ray_temp() as temp:
        try:
            yield _start_cluster(tmp_path_factory.mktemp("ray"), nodes, 2, temp)
        finally:
            for p in reversed(nodes):
                _stop(p)


def _wait_until_answering(address: str, cpus: int) -> None:
    """Until a driver joining ``address`` sees ``cpus`` CPUs (both nodes registered): a condition,
    not a clock (a loaded machine registers a node late)."""
    code = (f"import ray; ray.init(address={address!r}, log_to_driver=False, configure_logging=False); "
            "print(int(ray.cluster_resources().get('CPU', 0)))")
    t0 = time.monotonic()
    while True:
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=ENV,
                           timeout=PATIENCE_S)
        if r.returncode == 0 and r.stdout.strip().splitlines()[-1:] == [str(cpus)]:
            return
        if time.monotonic() - t0 > PATIENCE_S:
            raise TimeoutError(f"the cluster at {address} does not answer with {cpus} CPUs: {r.stderr[-2000:]}")
        time.sleep(1)


def _wait_for_a_part(out: Path, proc: subprocess.Popen) -> None:
    """Until the sweep has stored a batch (it must still be running)."""
    t0 = time.monotonic()
    while not [x for x in (out / "parts").glob("*.parquet") if not x.name.startswith(".")]:
        assert proc.poll() is None and time.monotonic() - t0 < PATIENCE_S, proc.communicate()
        time.sleep(0.2)


@pytest.fixture()
def sweep_file(tmp_path) -> Path:
    p = tmp_path / "sweep.toml"
    p.write_text(SWEEP)
    return p


def _table(out: Path):
    return pq.read_table(out / "results.parquet").to_pylist()


def test_two_nodes_run_it_all_and_a_rerun_skips_what_is_done(cluster, sweep_file, tmp_path):
    out = tmp_path / "res"
    r = vslog("sweep", str(sweep_file), "--out", str(out), "--address", cluster, "--json", env=ENV)
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    spec = parse_sweep(SWEEP)
    assert s["runs"] == len(spec) == 48 and s["ok"] == 48 and s["failed"] == 0
    rows = _table(out)
    assert sorted(x["run_id"] for x in rows) == sorted(r.run_id for r in spec.runs())
    assert len({x["node"] for x in rows}) == 2, "both nodes ran runs"
    assert set(s["nodes"]) == {x["node"] for x in rows}
    key = "scenario.true.right.rotation_offset_deg[0]"
    by_id = {r.run_id: r for r in spec.runs()}
    for x in rows:
        assert x[key] == by_id[x["run_id"]].values[key] and x["seed"] == by_id[x["run_id"]].seed
        assert x["status"] == "ok" and x["error"] is None and x["steps"] == 120
        assert isinstance(x["phases.positioning.roll_rate_rad_s_last_100"], float)
        assert x["rank.L_st.max"] == 3
    assert (out / "sweep.toml").read_text() == SWEEP
    # a rerun does nothing; a lost part is run again
    r = vslog("sweep", str(sweep_file), "--out", str(out), "--address", cluster, "--json", env=ENV)
    assert r.returncode == 0 and json.loads(r.stdout)["skipped"] == 48 and json.loads(r.stdout)["done_now"] == 0
    part = sorted((out / "parts").glob("*.parquet"))[0]
    lost = pq.read_table(part).num_rows
    part.unlink()
    r = vslog("sweep", str(sweep_file), "--out", str(out), "--address", cluster, "--json", env=ENV)
    assert json.loads(r.stdout)["done_now"] == lost and len(_table(out)) == 48
    # a different sweep in the same DIR: refused without --force
    other = tmp_path / "other.toml"
    other.write_text(SWEEP.replace("samples = 4", "samples = 1"))
    r = vslog("sweep", str(other), "--out", str(out), "--address", cluster, env=ENV)
    assert r.returncode == 2 and "holds the results of a different sweep" in r.stderr
    assert r.stderr.count("\n") == 1 and len(_table(out)) == 48
    r = vslog("sweep", str(other), "--out", str(out), "--address", cluster, "--force", "--json", env=ENV)
    assert r.returncode == 0 and len(_table(out)) == 12
    # the sweep report of the directory
    r = vslog("report", str(out))
    assert r.returncode == 0, r.stderr
    assert (out / "report" / "sweep_report.md").is_file() and (out / "report" / "sweep_report.html").is_file()


def test_a_row_equals_vslog_run_then_vslog_report(cluster, sweep_file, tmp_path):
    text = SWEEP.replace("samples = 4", "samples = 1").replace("[0.0, -0.5, -1.0]", "[-1.0]")
    sweep_file.write_text(text)
    out = tmp_path / "res"
    r = vslog("sweep", str(sweep_file), "--out", str(out), "--address", cluster, "--keep-logs", env=ENV)
    assert r.returncode == 0, r.stderr
    rows = {x["run_id"]: x for x in _table(out)}
    spec = next(s for s in parse_sweep(text).runs() if s.options["feature_noise"] > 0)
    row = rows[spec.run_id]
    assert (out / "logs" / spec.run_id / f"{spec.law}.mcap").is_file()
    (tmp_path / "scenario.toml").write_text(spec.scenario_toml())
    from vslog_sim.sweep_tasks import command_line

    cmd = command_line(spec)[1:]
    run = subprocess.run([sys.executable, "-m", "vslog", *cmd, "--out", str(tmp_path / "single"), "--no-progress"],
                         capture_output=True, text=True, cwd=tmp_path, env=ENV, timeout=300)
    assert run.returncode == 0, run.stderr
    rep = vslog("report", str(tmp_path / "single" / f"{spec.law}.mcap"), "--json")
    from vslog.keys import flatten

    single = flatten(json.loads(rep.stdout))
    compared = 0
    for k, v in single.items():
        if k in ("source",) or "fit" in k or "time_constant" in k or "offset" in k or "angle" in k:
            continue  # the log path; fits and kernel angles: tested at their own tolerance in test_sweep_batch
        if isinstance(v, float):
            assert math.isclose(row[k], v, rel_tol=1e-9, abs_tol=1e-12), (k, row[k], v)
            compared += 1
        elif k not in ("notes",):
            assert row[k] == v, (k, row[k], v)
    assert compared > 40


def test_failed_runs_are_rows_with_their_error():
    """The task body without Ray: a drawn value that makes no valid scenario is a failed row."""
    from vslog_sim.sweep_tasks import run_kinematic_batch

    text = SWEEP.replace("samples = 4", "samples = 6") + (
        '[[random.param]]\nkey = "scenario.start.object_in_e_m[0]"\nuniform = [-1.0, 1.0]\n')
    specs = [r for r in parse_sweep(text).runs() if r.values["run.feature_noise"] == 0.5][:12]
    rows, logs = run_kinematic_batch(specs)
    assert sorted(r["run_id"] for r in rows) == sorted(s.run_id for s in specs) and logs == {}
    failed = [r for r in rows if r["status"] == "failed"]
    assert failed and len(failed) < len(rows)
    for r in failed:
        assert "outside a true camera's image" in r["error"] and "phases.positioning.steps" not in r
        assert abs(r["scenario.start.object_in_e_m[0]"]) > 0.1
    assert all(r["error"] is None and r["steps"] == 120 for r in rows if r["status"] == "ok")


def test_ctrl_c_keeps_the_finished_rows_and_a_rerun_finishes(cluster, tmp_path):
    text = SWEEP.replace("samples = 4", "samples = 40")
    p = tmp_path / "s.toml"
    p.write_text(text)
    out = tmp_path / "res"
    proc = subprocess.Popen([sys.executable, "-m", "vslog", "sweep", str(p), "--out", str(out), "--address", cluster,
                             "--workers", "1"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
    _wait_for_a_part(out, proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=PATIENCE_S)
    assert proc.returncode == 130, err
    n = len(_table(out))
    assert 0 < n < 480
    r = vslog("sweep", str(p), "--out", str(out), "--address", cluster, "--json", env=ENV)
    assert r.returncode == 0 and json.loads(r.stdout)["skipped"] >= n and len(_table(out)) == 480


def test_sigterm_stops_a_ray_sweep_like_ctrl_c(cluster, sweep_file, tmp_path):
    """SIGTERM: exit 130 with the finished rows merged (ray.init's own SIGTERM handler, which
    exits at once, does not stay), and one line on stderr."""
    sweep_file.write_text(SWEEP.replace("samples = 4", "samples = 40"))
    out = tmp_path / "res"
    proc = subprocess.Popen([sys.executable, "-m", "vslog", "sweep", str(sweep_file), "--out", str(out),
                             "--address", cluster, "--workers", "1"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=ENV)
    _wait_for_a_part(out, proc)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=PATIENCE_S)
    assert proc.returncode == 130, err
    assert err.strip().splitlines() == ["vslog sweep: interrupted; the finished runs are kept (rerun the same "
                                        "command to go on)"], err
    assert 0 < len(_table(out)) < 480


def test_a_row_is_the_same_however_it_ran(cluster, sweep_file, tmp_path):
    """In this process (the task body on the planned batches), on local worker processes and on
    the Ray cluster: the same rows, value for value (all but ``node``, which says where)."""
    from vslog_sim.sweep_runner import batch_size, plan_batches
    from vslog_sim.sweep_tasks import run_kinematic_batch

    spec = parse_sweep(SWEEP)
    rows = {}
    for where, args in (("local", []), ("ray", ["--address", cluster])):
        out = tmp_path / where
        r = vslog("sweep", str(sweep_file), "--out", str(out), "--workers", "2", *args, env=ENV)
        assert r.returncode == 0, r.stderr
        rows[where] = {x["run_index"]: x for x in _table(out)}
    here = {}
    for batch in plan_batches(spec, [], batch_size(len(spec), 2)):  # the batches both commands ran
        for x in run_kinematic_batch(batch)[0]:
            here[x["run_index"]] = x
    assert set(rows["local"]) == set(rows["ray"]) == set(here) == set(range(len(spec)))
    assert {x["node"] for x in rows["local"].values()} == {socket.gethostname()}
    assert len({x["node"] for x in rows["ray"].values()}) == 2
    compared = 0
    for i, expected in here.items():
        for where in ("local", "ray"):
            got = rows[where][i]
            assert set(got) >= set(expected) - {"node"}, (where, set(expected) - set(got))
            for k, v in expected.items():
                if k == "node":
                    continue
                same = v == got[k] or (isinstance(v, float) and math.isnan(v) and math.isnan(got[k]))
                assert same, (where, i, k, v, got[k])
                compared += 1
    assert compared > 48 * 2 * 100


def test_a_cluster_that_goes_away_stops_the_sweep_at_once_with_the_finished_rows_merged(sweep_file, tmp_path):
    """The raylet of the driver's node killed mid-sweep (a cluster of its own: this one dies):
    exit 1 at once with one line saying so; the rows finished before are merged; no run that never
    ran is recorded as failed."""
    if not RAY.exists():
        pytest.skip("no ray CLI in this environment (vslog[sweep])")
    nodes: list[subprocess.Popen] = []
    with _ray_temp() as temp:
        _sweep_on_a_cluster_that_dies(sweep_file, tmp_path, nodes, temp)


def _sweep_on_a_cluster_that_dies(sweep_file: Path, tmp_path: Path, nodes: list[subprocess.Popen], temp: str) -> None:
    try:
        address = _start_cluster(tmp_path, nodes, 1, temp)
        sweep_file.write_text(SWEEP.replace("samples = 4", "samples = 80"))
        out = tmp_path / "res"
        proc = subprocess.Popen([sys.executable, "-m", "vslog", "sweep", str(sweep_file), "--out", str(out),
                                 "--address", address, "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True, env=ENV)
        _wait_for_a_part(out, proc)
        raylets = [int(x) for x in subprocess.run(["pgrep", "-g", str(nodes[0].pid), "raylet"], capture_output=True,
                                                  text=True).stdout.split()]
        assert len(raylets) == 1
        os.kill(raylets[0], signal.SIGKILL)
        stdout, stderr = proc.communicate(timeout=PATIENCE_S)
    finally:
        for p in reversed(nodes):
            _stop(p)
    assert proc.returncode == 1 and stdout.lstrip().startswith("{"), (proc.returncode, stdout[:3000], stderr[-3000:])
    s = json.loads(stdout)
    assert s["stopped"] and "Ray" in s["stopped"] and "rows are merged" in s["stopped"] and s["failed"] == 0, s
    assert [x for x in stderr.strip().splitlines() if x.startswith("vslog sweep:")] == [
        f"vslog sweep: stopped: {s['stopped']}; rerun the same command to go on"]
    rows = _table(out)
    assert 0 < len(rows) == s["ok"] < 960 and {x["status"] for x in rows} == {"ok"}


def test_token_authentication_is_required_and_a_refused_token_is_one_line(cluster, sweep_file, tmp_path):
    home = tmp_path / "home"  # no ~/.ray/auth_token there
    home.mkdir()
    cases = [({"RAY_AUTH_MODE": "disabled"}, "RAY_AUTH_MODE=disabled: a sweep joins only a Ray cluster with token"),
             ({"RAY_AUTH_TOKEN": secrets.token_hex(32)}, "the cluster refused this machine's Ray token"),
             ({"RAY_AUTH_TOKEN": ""}, "the cluster refused this machine's Ray token")]
    for extra, message in cases:
        env = {**ENV, "HOME": str(home), **extra}
        if not env["RAY_AUTH_TOKEN"]:
            del env["RAY_AUTH_TOKEN"]
        r = vslog("sweep", str(sweep_file), "--out", str(tmp_path / "res"), "--address", cluster, env=env)
        one_line_exit_2(r, message)
        assert not (tmp_path / "res").exists()
    assert not (home / ".ray").exists() or not list((home / ".ray").iterdir())  # no token made here


@pytest.mark.parametrize("args, message", [
    (["--address", "127.0.0.1:1"], "--address 127.0.0.1:1: no Ray cluster reachable there"),
    (["--address", "ray://127.0.0.1:1"], "--address ray://127.0.0.1:1: no Ray cluster reachable there"),
    (["--address", "nowhere"], "--address nowhere: expected HOST:PORT"),
    (["--workers", "0"], "--workers must be >= 1"),
])
def test_bad_options_are_one_line_and_exit_2(sweep_file, tmp_path, args, message):
    r = vslog("sweep", str(sweep_file), "--out", str(tmp_path / "res"), *args)
    one_line_exit_2(r, message)
    assert not (tmp_path / "res").exists()


def test_bad_sweep_file_is_one_line_and_exit_2(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(SWEEP.replace("run.feature_noise", "run.feature_nois"))
    r = vslog("sweep", str(p), "--out", str(tmp_path / "res"))
    one_line_exit_2(r, "unknown run option")
    assert not (tmp_path / "res").exists()


def test_without_address_the_runs_are_local(sweep_file, tmp_path):
    sweep_file.write_text(SWEEP.replace("samples = 4", "samples = 1"))
    r = vslog("sweep", str(sweep_file), "--out", str(tmp_path / "res"), "--workers", "1", "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["ok"] == 12 and s["nodes"] == [socket.gethostname()] and len(_table(tmp_path / "res")) == 12
