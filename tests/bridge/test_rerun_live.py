"""`--connect URL` against a real Rerun gRPC server: the engagement arrives live.

The test starts the `rerun` executable that rerun-sdk installs as a headless gRPC server on
127.0.0.1 (`rerun --serve-grpc --bind 127.0.0.1 --port P --save FILE`: no window, and the
server writes everything it receives to FILE), flies `tandem demo --connect URL`, stops the
server and checks that every entity of the engagement arrived with one row per guidance
cycle, the same as in the run's own engagement.rrd. Analytics are switched off in a
private HOME first, so nothing leaves the machine. `--spawn` (a native viewer window) needs
a display and is documented in docs/zenoh-rerun.md, not tested here.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rerun.chunk import RrdReader

RERUN = Path(sys.executable).with_name("rerun")
PER_CYCLE = ("/world/A", "/world/B", "/world/U", "/world/P", "/world/link", "/series/S1",
             "/series/S_los", "/series/S_xi", "/series/r", "/series/a_U")  # fmt: skip


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait_listening(port: int, proc: subprocess.Popen, timeout: float = 20.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            pytest.fail(f"rerun server exited with {proc.returncode}")
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.1)
    pytest.fail(f"rerun server not listening on 127.0.0.1:{port} after {timeout} s")


def _wait_group_gone(pgid: int, timeout: float = 20.0) -> None:
    """Every process of the server's group has exited (else SIGKILL, then fail)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return
        time.sleep(0.1)
    os.killpg(pgid, signal.SIGKILL)
    pytest.fail(f"rerun server's process group {pgid} still running {timeout} s after SIGINT")


def _rows(path: Path) -> dict[str, int]:
    rows: dict[str, int] = {}
    for chunk in RrdReader(path).stream():
        rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    return rows


@pytest.mark.filterwarnings("ignore:RRD file has no footer")
def test_connect_streams_the_engagement_to_a_real_server(tmp_path: Path) -> None:
    if not RERUN.exists():
        pytest.skip(f"no rerun executable beside {sys.executable}")
    home = tmp_path / "home"
    env = {
        **os.environ,
        "HOME": str(home),
        "XDG_CONFIG_HOME": str(home / ".config"),
        "XDG_DATA_HOME": str(home / ".local" / "share"),
        "XDG_CACHE_HOME": str(home / ".cache"),
    }
    subprocess.run([str(RERUN), "analytics", "disable"], env=env, check=True,
                   capture_output=True, timeout=30)  # fmt: skip
    port = _free_port()
    received = tmp_path / "received.rrd"
    server = subprocess.Popen(
        [str(RERUN), "--serve-grpc", "--bind", "127.0.0.1", "--port", str(port),
         "--save", str(received)],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True,
    )  # fmt: skip
    try:
        _wait_listening(port, server)
        out = tmp_path / "run"
        tandem = Path(sys.executable).with_name("tandem")
        demo = subprocess.run(
            [str(tandem), "demo", "--connect", f"rerun+http://127.0.0.1:{port}/proxy",
             "--out", str(out)],
            env={**env, "MPLBACKEND": "Agg"}, capture_output=True, text=True, timeout=600,
        )  # fmt: skip
        assert demo.returncode == 0, demo.stdout + demo.stderr
    finally:
        # `rerun` beside the interpreter is a wrapper that runs the rerun_cli binary as its
        # child: signal the whole group, or the binary outlives the test (it did, saving)
        os.killpg(server.pid, signal.SIGINT)  # it finishes writing --save, then exits
        try:
            server.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(server.pid, signal.SIGKILL)
            server.wait()
        _wait_group_gone(server.pid)
    got = _rows(received)
    rrds = sorted(out.rglob("engagement.rrd"))
    assert len(rrds) == 1, rrds
    own = _rows(rrds[0])
    assert "/world/U" in own, (rrds[0], sorted(own))
    cycles = own["/world/U"]
    assert cycles > 1000  # a whole engagement at 100 Hz
    for entity in PER_CYCLE:
        assert got.get(entity) == own[entity], entity
    assert {"/events", "/provenance", "/world/trail/U"} <= set(got)
    shutil.rmtree(home, ignore_errors=True)
