"""A private Ray head from a VOAR checkout's ``cluster/start-local.sh``, for tests and benchmarks.

Each head gets its own short directory under /tmp (Ray's socket paths live under it and Unix
sockets allow 107 bytes) and free ports, so heads never collide with each other or with a
user's own head; ``cluster/stop-local.sh`` stops only it.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

CLUSTER = Path(__file__).parents[2] / "cluster"


@dataclass(frozen=True)
class LocalHead:
    address: str  # the dashboard (Jobs API), http://127.0.0.1:PORT
    dir: Path  # the head's directory, every job's working directory
    dashboard_port: int  # the port asked of start-local.sh
    stdout: str  # what start-local.sh printed
    start_s: float


def free_ports(n: int) -> list[int]:
    """``n`` distinct TCP ports on 127.0.0.1 that were free a moment ago."""
    socks = [socket.socket() for _ in range(n)]
    for s in socks:
        s.bind(("127.0.0.1", 0))
    ports = [s.getsockname()[1] for s in socks]
    for s in socks:
        s.close()
    return ports


@contextlib.contextmanager
def local_head(cpus: int = 2) -> Iterator[LocalHead]:
    """Start a head with ``cpus`` CPUs; yield a ``LocalHead``; stop it and remove its directory."""
    head_dir = Path(tempfile.mkdtemp(prefix="voar-ray-", dir="/tmp"))
    port, dashboard, client = free_ports(3)
    env = {k: v for k, v in os.environ.items() if k not in ("RAY_ADDRESS", "RAY_API_SERVER_ADDRESS")}
    env.update(
        VOAR_RAY_DIR=str(head_dir),
        VOAR_RAY_PORT=str(port),
        VOAR_DASHBOARD_PORT=str(dashboard),
        VOAR_RAY_CLIENT_PORT=str(client),
        RAY=str(Path(sys.executable).parent / "ray"),
    )
    try:
        t0 = time.perf_counter()
        started = subprocess.run(
            ["bash", str(CLUSTER / "start-local.sh"), str(cpus)], env=env, cwd=head_dir, capture_output=True, text=True, timeout=180
        )
        if started.returncode != 0:
            raise RuntimeError(f"cluster/start-local.sh failed: {started.stdout}{started.stderr}")
        address = (head_dir / "address").read_text().strip()
        yield LocalHead(address=address, dir=head_dir, dashboard_port=dashboard, stdout=started.stdout, start_s=time.perf_counter() - t0)
    finally:
        subprocess.run(["bash", str(CLUSTER / "stop-local.sh")], env=env, capture_output=True, text=True, timeout=120)
        shutil.rmtree(head_dir, ignore_errors=True)
