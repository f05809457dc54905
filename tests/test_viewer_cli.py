"""``vslog view`` as a user runs it (subprocess): the headless default, the web viewer on
127.0.0.1, and bad input (one line, exit 2)."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from argparse import Namespace
from pathlib import Path

import pytest

from vslog.cli._rerun_option import live_sinks_from_args
from vslog.errors import BadInput
from vslog.log import McapSink
from vslog.scenario import load_scenario
from vslog.viewer.rrd import read_rrd
from vslog_sim.experiment import ExperimentConfig, run_experiment
from vslog_sim.kinematic import KinematicBackend

from .conftest import SUBPROCESS_TIMEOUT_S, vslog, vslog_env


def free_port_pair() -> int:
    """A port P on 127.0.0.1 with P and P + 1 free (web viewer and gRPC)."""
    for _ in range(50):
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            p = s.getsockname()[1]
        if p < 65000:
            with socket.socket() as s2:
                try:
                    s2.bind(("127.0.0.1", p + 1))
                    return p
                except OSError:
                    continue
    raise RuntimeError("no free port pair")


def listen_addresses(port: int) -> set[str]:
    """Local addresses (hex, as in /proc/net/tcp) of sockets listening on ``port``."""
    out = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        if not os.path.exists(table):
            continue
        for line in Path(table).read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            addr, p = local.rsplit(":", 1)
            if int(p, 16) == port and state == "0A":  # LISTEN
                out.add(addr)
    return out


@pytest.fixture(scope="module")
def mcaps(tmp_path_factory):
    d = tmp_path_factory.mktemp("viewcli")
    scenario = load_scenario("rough")
    out = []
    for law in ("stacked_mono", "real_stereo"):
        cfg = ExperimentConfig(law=law, positioning_steps=15, secondary_steps=15)
        path = d / f"{law}.mcap"
        run_experiment(KinematicBackend(scenario), scenario, cfg, [McapSink(path)])
        out.append(path)
    return out


def test_headless_default_saves_next_to_the_first_run(mcaps):
    r = vslog("view", str(mcaps[0]), str(mcaps[1]))
    assert r.returncode == 0, r.stderr
    expected = mcaps[0].with_name("stacked_mono+real_stereo.rrd")
    assert "no display" in r.stderr and str(expected) in r.stderr
    rrd = read_rrd(expected)
    assert rrd["/stacked_mono/series/error"].count() == 30 and rrd["/real_stereo/series/error"].count() == 30


def test_save_to_a_file(mcaps, tmp_path):
    out = tmp_path / "sub" / "one.rrd"
    r = vslog("view", str(mcaps[1]), "--save", str(out), "--no-analysis")
    assert r.returncode == 0, r.stderr
    rrd = read_rrd(out)
    assert {p.split("/")[1] for p in rrd.entities} == {"real_stereo"}
    assert not any("/analysis/" in p for p in rrd.entities)


@pytest.mark.parametrize("case", ["missing", "junk", "suffix", "port"])
def test_bad_input_is_one_line_exit_2(mcaps, tmp_path, case):
    blocker = None
    if case == "missing":
        args = [str(tmp_path / "nope.mcap")]
    elif case == "junk":
        junk = tmp_path / "junk.mcap"
        junk.write_bytes(b"definitely not an mcap file")
        args = [str(junk)]
    elif case == "suffix":
        args = [str(mcaps[0]), "--save", str(tmp_path / "x.txt")]
    else:  # a serve port in use on 127.0.0.1
        blocker = socket.socket()
        blocker.bind(("127.0.0.1", 0))
        blocker.listen(1)
        args = [str(mcaps[0]), "--serve", str(blocker.getsockname()[1])]
    try:
        r = vslog("view", *args)
    finally:
        if blocker is not None:
            blocker.close()
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("vslog view: "), r.stderr
    assert "Traceback" not in r.stderr
    if case == "port":
        assert "not available" in lines[0]


@pytest.mark.slow
def test_serve_binds_loopback_prints_url_and_stops_on_ctrl_c(mcaps):
    port = free_port_pair()
    proc = subprocess.Popen([sys.executable, "-m", "vslog", "view", str(mcaps[0]), str(mcaps[1]), "--serve",
                             str(port)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=vslog_env())
    try:
        line = proc.stdout.readline()  # printed once the recording is served
        m = re.search(r"(http://127\.0\.0\.1:(\d+)/\?url=\S+)", line)
        assert m, (line, proc.poll())
        assert int(m.group(2)) == port and f"127.0.0.1%3A{port + 1}" in m.group(1)
        for p in (port, port + 1):
            addrs = listen_addresses(p)
            assert addrs and addrs <= {"0100007F"}, (p, addrs)  # 127.0.0.1 only
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=SUBPROCESS_TIMEOUT_S) as resp:
            assert b"<html" in resp.read(4096).lower()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(SUBPROCESS_TIMEOUT_S) == 0
        assert f"kill {proc.pid})" in proc.stderr.read()  # how to stop it, with the pid to stop
        deadline = time.monotonic() + SUBPROCESS_TIMEOUT_S
        while listen_addresses(port) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not listen_addresses(port) and not listen_addresses(port + 1)  # the server went with it
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_live_serve_port_in_use_is_bad_input(tmp_path):
    with socket.socket() as blocker:
        blocker.bind(("127.0.0.1", 0))
        blocker.listen(1)
        port = blocker.getsockname()[1]
        args = Namespace(rerun=["serve", str(port)], law="both", out=tmp_path)
        with pytest.raises(BadInput, match="not available"):
            live_sinks_from_args(args)
    assert live_sinks_from_args(Namespace(rerun=None, law="both", out=tmp_path)) is None


def test_live_serve_streams_to_a_loopback_server(tmp_path, capsys):
    """``--rerun serve``: the server is detached (it outlives the run), bound to 127.0.0.1, and
    both laws of one process share it (one recording, one root each)."""
    from vslog.viewer import live_sink
    from vslog.viewer.live import _SESSIONS

    port = free_port_pair()
    scenario = load_scenario("ideal")
    _SESSIONS.pop("serve", None)
    try:
        sinks = []
        for law in ("stacked_mono", "real_stereo"):
            cfg = ExperimentConfig(law=law, positioning_steps=5, secondary_steps=5)
            sink = live_sink("serve", None, cfg, web_port=port)
            run_experiment(KinematicBackend(scenario), scenario, cfg, [sink])
            sinks.append(sink)
        server = _SESSIONS["serve"].server
        assert sinks[0].opened.server is sinks[1].opened.server is server  # one server for both laws
        assert sinks[0].rec.get_recording_id() == sinks[1].rec.get_recording_id()
        err = capsys.readouterr().err
        assert err.count(server.url) == 1 and f"kill {server.process.pid}" in err
        for p in (port, port + 1):
            assert listen_addresses(p) and listen_addresses(p) <= {"0100007F"}, p
        assert server.process.poll() is None
    finally:
        session = _SESSIONS.pop("serve", None)
        if session is not None and session.server is not None:
            session.server.stop()  # the server this test started, by its own handle


def test_an_existing_recording_is_kept_unless_forced(mcaps, tmp_path):
    out = tmp_path / "kept.rrd"
    out.write_bytes(b"precious")
    r = vslog("view", str(mcaps[1]), "--save", str(out), "--no-analysis")
    assert r.returncode == 2 and "kept.rrd already exists (use --force" in r.stderr and out.read_bytes() == b"precious"
    r = vslog("view", str(mcaps[1]), "--save", str(out), "--no-analysis", "--force")
    assert r.returncode == 0, r.stderr
    assert "/real_stereo/series/error" in read_rrd(out).entities


def test_an_unwritable_recording_path_is_bad_input(mcaps):
    r = vslog("view", str(mcaps[1]), "--save", "/proc/vslog-test.rrd")
    assert r.returncode == 2 and r.stderr.startswith("vslog view: cannot write /proc/vslog-test.rrd"), r.stderr
    assert "Traceback" not in r.stderr
