"""The viewer under faults: the spawned native viewer listens on 127.0.0.1 only; a DISPLAY
without an X server that answers falls back to saving (no hang); ``view --serve`` stops its
``rerun --serve-web`` child on SIGTERM and SIGHUP as on Ctrl-C (real subprocesses, loopback)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from tests.test_run_faults import vslog
from vslog.viewer.destination import _x_server_problem, spawn_viewer

from .conftest import SUBPROCESS_TIMEOUT_S

pytestmark = pytest.mark.slow  # subprocess-heavy: `uv run pytest --all` (CI) runs it


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def free_port_pair() -> int:
    """A port P with P and P + 1 free on 127.0.0.1 (web viewer and gRPC)."""
    for _ in range(100):
        p = free_port()
        try:
            with socket.socket() as a, socket.socket() as b:
                a.bind(("127.0.0.1", p))
                b.bind(("127.0.0.1", p + 1))
            return p
        except OSError:
            continue
    pytest.skip("no two adjacent free ports")


def listening_addresses(port: int) -> list[str]:
    """Local addresses (hex, as /proc/net/tcp* write them) of sockets listening on ``port``."""
    out = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            f = line.split()
            addr, state = f[1], f[3]
            if state == "0A" and addr.endswith(f":{port:04X}"):
                out.append(addr.rsplit(":", 1)[0])
    return out


class SilentX:
    """A TCP 'X server' that accepts connections (the kernel does) and never answers: what made
    the viewer wait forever. DISPLAY=127.0.0.1:N points at port 6000 + N."""

    def __init__(self) -> None:
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(16)
        port = self.sock.getsockname()[1]
        if port <= 6000:
            self.sock.close()
            pytest.skip("the ephemeral port is below 6000")
        self.display = f"127.0.0.1:{port - 6000}"

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def silent_x():
    x = SilentX()
    yield x
    x.close()


@pytest.fixture(scope="module")
def run_log(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("runs")
    out = vslog("run", "--backend", "kinematic", "--law", "real_stereo", "--positioning-steps", "60",
                "--secondary-steps", "0", "--no-progress", "--out", d)
    assert out.returncode == 0, out.stderr
    return d / "real_stereo.mcap"


def test_x_probe_tells_a_silent_or_absent_server_from_one_that_answers(silent_x):
    assert "does not answer" in _x_server_problem(silent_x.display, timeout_s=0.3)
    closed = free_port()  # nothing listens there
    assert "no X server" in _x_server_problem(f"127.0.0.1:{closed - 6000}", timeout_s=0.3)
    assert "no X server" in _x_server_problem(":" + str(9000 + os.getpid() % 1000), timeout_s=0.3)
    assert "not of the form" in _x_server_problem("nonsense")

    answering = socket.socket()
    answering.bind(("127.0.0.1", 0))
    answering.listen(1)

    def answer() -> None:  # replies like a server refusing a client without the cookie: still a server
        conn, _ = answering.accept()
        conn.recv(12)
        conn.sendall(b"\x00")
        conn.close()

    t = threading.Thread(target=answer, daemon=True)
    t.start()
    assert _x_server_problem(f"127.0.0.1:{answering.getsockname()[1] - 6000}", timeout_s=60) is None
    t.join(5)
    answering.close()


def test_view_with_a_display_but_no_x_server_saves_instead_of_hanging(tmp_path, run_log, silent_x):
    env = {**os.environ, "DISPLAY": silent_x.display}
    env.pop("WAYLAND_DISPLAY", None)
    out = subprocess.run([sys.executable, "-m", "vslog", "view", str(run_log), "--no-analysis"],
                         capture_output=True, text=True, timeout=SUBPROCESS_TIMEOUT_S, env=env)
    assert out.returncode == 0, out.stderr
    assert "does not answer" in out.stderr and "saving to" in out.stderr
    assert run_log.with_suffix(".rrd").is_file()


def test_the_spawned_viewer_listens_on_loopback_only(silent_x, monkeypatch):
    monkeypatch.setenv("DISPLAY", silent_x.display)  # the viewer waits for this X server: it stays up
    port = free_port()
    proc = spawn_viewer(port, timeout_s=SUBPROCESS_TIMEOUT_S)
    assert proc is not None
    try:
        addrs = listening_addresses(port)
        assert addrs and all(a == "0100007F" for a in addrs), addrs  # 127.0.0.1, no 0.0.0.0 or ::
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(SUBPROCESS_TIMEOUT_S)


def wait_until(cond, timeout: float = SUBPROCESS_TIMEOUT_S) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline
        time.sleep(0.05)


def pid_alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT])
def test_serve_stops_its_web_viewer_child_on_a_signal(run_log, sig):
    web = free_port_pair()
    proc = subprocess.Popen([sys.executable, "-m", "vslog", "view", str(run_log), "--no-analysis", "--serve",
                             str(web)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert "Rerun web viewer: http://127.0.0.1:" in line, (line, proc.stderr.read() if proc.poll() else "")
        children = [int(p) for p in Path(f"/proc/{proc.pid}/task/{proc.pid}/children").read_text().split()]
        assert children and listening_addresses(web) == ["0100007F"]
        proc.send_signal(sig)
        proc.wait(SUBPROCESS_TIMEOUT_S)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 0, proc.stderr.read() if proc.stderr else ""
    wait_until(lambda: not any(pid_alive(c) for c in children))
    assert listening_addresses(web) == [] and listening_addresses(web + 1) == []
