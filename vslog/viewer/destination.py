"""Where a recording goes: the bundled native viewer, an ``.rrd`` file, or a web viewer on 127.0.0.1.

The web viewer is served by the bundled ``rerun`` CLI (``--serve-web --bind 127.0.0.1``) in a
child process: the SDK's own ``serve_grpc`` / ``serve_web_viewer`` bind 0.0.0.0 (measured with
rerun-sdk 0.41.0) and have no host argument. So does ``rr.spawn`` for the native viewer's gRPC
server: :func:`spawn_viewer` starts the same CLI with ``--bind 127.0.0.1`` instead. Whether a
window can open at all is :func:`display_problem` (an X server that does not answer would keep
the viewer waiting forever).
"""

from __future__ import annotations

import functools
import os
import socket
import subprocess
import sys
import time
import urllib.parse
from dataclasses import dataclass
from pathlib import Path

from ..errors import BadInput

HOST = "127.0.0.1"
DEFAULT_WEB_PORT = 9090  # Rerun's defaults
DEFAULT_GRPC_PORT = 9876
MODES = ("spawn", "save", "serve")


class ViewerExited(BadInput):
    """The native viewer exited as it started (no display it can use, a broken GL)."""


class PortUnavailable(BadInput):
    """A port on 127.0.0.1 that cannot be bound (in use, or not allowed)."""


X_PROBE_TIMEOUT_S = 2.0  # an X server answers a connection setup in milliseconds


def has_display() -> bool:
    """Whether a native window can open: a Wayland socket, or an X server that answers."""
    return display_problem() is None


def display_problem() -> str | None:
    """None when a native window can open, else why not (for the fallback's message)."""
    return _display_problem(os.environ.get("DISPLAY", ""), os.environ.get("WAYLAND_DISPLAY", ""),
                            os.environ.get("XDG_RUNTIME_DIR", ""))


@functools.lru_cache(maxsize=8)
def _display_problem(display: str, wayland: str, runtime_dir: str) -> str | None:
    if wayland:
        sock = Path(wayland) if os.path.isabs(wayland) else Path(runtime_dir or "/nonexistent") / wayland
        if sock.exists():
            return None
        if not display:
            return f"WAYLAND_DISPLAY={wayland} but no Wayland socket at {sock}"
    if not display:
        return "no display (DISPLAY/WAYLAND_DISPLAY unset)"
    return _x_server_problem(display)


def _x_server_problem(display: str, timeout_s: float = X_PROBE_TIMEOUT_S) -> str | None:
    """None when the X server of a display answers a connection setup request in time, else why not.

    Any reply counts, even "authorisation required" (only the viewer has the cookie). A display
    that refuses, is absent or stays silent is reported, so that the viewer is never started
    against it (it would wait for the server forever).

    Args:
        display: ``DISPLAY``, ``[host]:N[.screen]``.
        timeout_s: how long the server may take to answer, s.
    """
    host, sep, rest = display.rpartition(":")
    number = rest.split(".", 1)[0]
    if not sep or not number.isdigit():
        return f"DISPLAY={display} is not of the form [host]:N"
    n = int(number)
    if host in ("", "unix") or host.startswith("/"):
        family = socket.AF_UNIX
        addresses: list = ([host] if host.startswith("/") else
                           [f"\0/tmp/.X11-unix/X{n}", f"/tmp/.X11-unix/X{n}"])  # abstract socket first
    else:
        family, addresses = socket.AF_INET6 if ":" in host else socket.AF_INET, [(host.strip("[]"), 6000 + n)]
    # X11 connection setup, little-endian, protocol 11.0, no authorisation: 12 bytes
    setup = b"l\0" + (11).to_bytes(2, "little") + (0).to_bytes(2, "little") + bytes(6)
    for address in addresses:
        with socket.socket(family, socket.SOCK_STREAM) as s:
            s.settimeout(timeout_s)
            try:
                s.connect(address)
                s.sendall(setup)
                if s.recv(1):
                    return None
            except TimeoutError:
                return f"DISPLAY={display} but the X server does not answer (within {timeout_s:g} s)"
            except OSError:
                continue
    return f"DISPLAY={display} but no X server answers there"


def rerun_executable() -> str:
    """The viewer binary bundled in the rerun-sdk wheel (no PATH lookup: the venv's, always)."""
    import rerun_cli

    return str(Path(rerun_cli.__file__).parent / "rerun")


def spawn_viewer(port: int = DEFAULT_GRPC_PORT, timeout_s: float = 20.0) -> subprocess.Popen | None:
    """Start the bundled native viewer, in its own session so that it outlives this process.

    ``rr.spawn`` binds 0.0.0.0 and has no bind argument, hence this.

    Args:
        port: the viewer's gRPC port on 127.0.0.1.
        timeout_s: how long it may take to listen, s.

    Returns:
        The viewer's process, or None when a viewer already listens there (it is reused, as
        ``rr.spawn`` does).

    Raises:
        BadInput: the viewer exits or does not listen within ``timeout_s``.
    """
    if _listening(port):
        return None
    env = {**os.environ, "RERUN_ANALYTICS": "off", "RERUN_APP_ONLY": "true"}
    cmd = [rerun_executable(), "--bind", HOST, "--port", str(port), "--memory-limit", "75%",
           "--server-memory-limit", "1GiB", "--expect-data-soon"]
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env=env, start_new_session=True)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise ViewerExited(f"the Rerun viewer exited at start (exit code {proc.returncode})")
        if _listening(port):
            return proc
        time.sleep(0.05)
    proc.kill()
    proc.wait()
    raise BadInput(f"the Rerun viewer did not listen on {HOST}:{port} within {timeout_s:g} s")


def check_port_free(port: int, what: str) -> None:
    """Check that a port on 127.0.0.1 can be bound.

    Args:
        port: the port.
        what: what it is for, in the message ("web viewer", "gRPC").

    Raises:
        PortUnavailable: ``port`` is out of range, in use or not allowed.
    """
    if not 0 < port < 65536:
        raise PortUnavailable(f"{what} port must be in 1..65535, got {port}")
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind((HOST, port))
        except OSError as exc:
            raise PortUnavailable(f"{what} port {port} on {HOST} is not available ({exc.strerror})") from None


def ports_for(web_port: int | None) -> tuple[int, int]:
    """(web, gRPC) ports: Rerun's defaults, or ``web_port`` and ``web_port + 1``."""
    if web_port is None:
        return DEFAULT_WEB_PORT, DEFAULT_GRPC_PORT
    return web_port, web_port + 1


@dataclass
class WebServer:
    """A ``rerun --serve-web`` child bound to 127.0.0.1: the gRPC proxy the SDK streams to, and
    the web viewer (HTTP) that a browser opens."""

    process: subprocess.Popen
    web_port: int
    grpc_port: int

    @property
    def grpc_url(self) -> str:
        return f"rerun+http://{HOST}:{self.grpc_port}/proxy"

    @property
    def url(self) -> str:
        """What to open in a browser: the web viewer, already pointed at the proxy."""
        return f"http://{HOST}:{self.web_port}/?url={urllib.parse.quote(self.grpc_url, safe='')}"

    @classmethod
    def start(cls, web_port: int | None = None, *, detach: bool = False, timeout_s: float = 20.0) -> WebServer:
        """Start the server.

        Args:
            web_port: the web viewer's port, the gRPC proxy's the next (None: Rerun's defaults,
                :func:`ports_for`).
            detach: its own session, so that it outlives this process (the live run's case).
            timeout_s: how long it may take to come up, s.

        Raises:
            BadInput: (one line) a port is taken or the server does not come up.
        """
        web, grpc = ports_for(web_port)
        check_port_free(web, "web viewer")
        check_port_free(grpc, "gRPC")
        env = {**os.environ, "RERUN_ANALYTICS": "off"}
        cmd = [rerun_executable(), "--serve-web", "--bind", HOST, "--port", str(grpc),
               "--web-viewer-port", str(web), "--server-memory-limit", "25%"]
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                env=env, start_new_session=detach)
        server = cls(proc, web, grpc)
        assert proc.stderr is not None
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            assert proc.stderr is not None  # stderr=PIPE
            if proc.poll() is not None:
                err = (proc.stderr.read() or b"").decode(errors="replace").strip().splitlines()
                last = err[-1] if err else f"exit code {proc.returncode}"
                raise BadInput(f"the Rerun web viewer did not start: {_strip_ansi(last)}")
            if _listening(grpc) and _listening(web):
                proc.stderr.close()  # nothing reads it from here on: never let it fill and block the child
                return server
            time.sleep(0.05)
        server.stop()
        raise BadInput(f"the Rerun web viewer did not come up on {HOST}:{web} within {timeout_s:g} s")

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(5)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()


def _listening(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.settimeout(0.2)
        return s.connect_ex((HOST, port)) == 0


def _strip_ansi(text: str) -> str:
    import re

    return re.sub(r"\x1b\[[0-9;]*m", "", text)


def note(message: str) -> None:
    """A one-line notice on stderr (where the stream went, fallbacks)."""
    print(f"vslog: {message}", file=sys.stderr, flush=True)
