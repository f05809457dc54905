"""Where a recording goes: the bundled native viewer, an ``.rrd`` file, or a web viewer on 127.0.0.1.

The web viewer is served by the bundled ``rerun`` CLI (``--serve-web --bind 127.0.0.1``) in a
child process: the SDK's own ``serve_grpc`` / ``serve_web_viewer`` bind 0.0.0.0 (measured with
rerun-sdk 0.41.0) and have no host argument.
"""

from __future__ import annotations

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


def has_display() -> bool:
    """Whether a native window can open (X11 or Wayland)."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def rerun_executable() -> str:
    """The viewer binary bundled in the rerun-sdk wheel (no PATH lookup: the venv's, always)."""
    import rerun_cli

    return str(Path(rerun_cli.__file__).parent / "rerun")


def check_port_free(port: int, what: str) -> None:
    """BadInput when ``port`` on 127.0.0.1 cannot be bound (in use, or not allowed)."""
    if not 0 < port < 65536:
        raise BadInput(f"{what} port must be in 1..65535, got {port}")
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind((HOST, port))
        except OSError as exc:
            raise BadInput(f"{what} port {port} on {HOST} is not available ({exc.strerror}): "
                           f"pick another with --serve PORT") from None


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
        """Start the server; BadInput (one line) when a port is taken or it does not come up.
        ``detach``: its own session, so that it outlives this process (the live run's case)."""
        web, grpc = ports_for(web_port)
        check_port_free(web, "web viewer")
        check_port_free(grpc, "gRPC")
        env = {**os.environ, "RERUN_ANALYTICS": "off"}
        cmd = [rerun_executable(), "--serve-web", "--bind", HOST, "--port", str(grpc),
               "--web-viewer-port", str(web), "--server-memory-limit", "25%"]
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                env=env, start_new_session=detach)
        server = cls(proc, web, grpc)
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
