"""Starting and stopping the helper processes of `tandem demo` / `tandem pil` and tests.

Each helper runs in its own session (a terminal's Ctrl-C reaches only the parent, which
then holds the vehicles and stops its helpers itself). Everything binds 127.0.0.1 on free
ephemeral ports; nothing uses the PX4 default ports.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent


def free_port(kind: int = socket.SOCK_DGRAM) -> int:
    """A free 127.0.0.1 port (UDP by default, TCP with socket.SOCK_STREAM)."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Helper:
    """One child process and what it printed when it became ready."""

    name: str
    proc: subprocess.Popen[str]
    ready: dict[str, Any] = field(default_factory=dict)

    def stop(self, timeout: float = 5.0) -> int | None:
        """SIGTERM, then SIGKILL after `timeout`; returns the exit code."""
        if self.proc.poll() is None:
            try:
                self.proc.send_signal(signal.SIGTERM)
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout)
            except ProcessLookupError:
                pass
        return self.proc.returncode


def _start(name: str, argv: Sequence[str], ready_prefix: str, timeout: float) -> Helper:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [sys.executable, *argv],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=None,
        text=True,
        env=env,
        start_new_session=True,
    )
    helper = Helper(name, proc)
    deadline = time.monotonic() + timeout
    assert proc.stdout is not None
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            if proc.poll() is not None:
                raise RuntimeError(f"{name}: exited with {proc.returncode} before it was ready")
            continue
        if line.startswith(ready_prefix):
            rest = line[len(ready_prefix) :].strip()
            if rest.startswith("{"):
                helper.ready = json.loads(rest)
            return helper
    helper.stop()
    raise RuntimeError(f"{name}: not ready within {timeout} s")


def start_emulator(
    scenario: str,
    case: str,
    targets: tuple[int, int],
    response: str = "px4",
    coupling: str = "rigid",
    lockstep: bool = True,
    airborne: bool = False,
    altitude_m: float = 10.0,
    params: Sequence[str] = (),
    extra: Sequence[str] = (),
    timeout: float = 20.0,
    one_link: bool = False,
    deck_listen: str | None = None,
) -> Helper:
    """`python -m sim_autopilot` for a scenario case; sends to 127.0.0.1:targets (with
    `one_link`: both vehicles on one port, sending to targets[0]); `deck_listen`: a Zenoh
    endpoint the platform connects to, so the deck carries a vehicle standing on it."""
    argv = [
        "-m",
        "sim_autopilot",
        "--scenario",
        scenario,
        "--case",
        case,
        "--response",
        response,
        "--coupling",
        coupling,
        "--bind-ports",
        "0,0",
        "--target-ports",
        f"{targets[0]},{targets[1]}",
        "--altitude",
        str(altitude_m),
    ]
    if one_link:
        argv += ["--one-link", f"0,{targets[0]}"]
    if lockstep:
        argv.append("--lockstep")
    if deck_listen is not None:
        argv += ["--deck-listen", deck_listen]
    if airborne:
        argv.append("--airborne")
    for p in params:
        argv += ["--param", p]
    argv += list(extra)
    return _start("emulator", argv, "READY", timeout)


def start_platform(
    zenoh_port: int,
    scenario: str,
    case: str,
    clock: bool = True,
    extra: Sequence[str] = (),
    timeout: float = 20.0,
) -> Helper:
    """`tandem platform` for a scenario case, connecting to the bridge's Zenoh port."""
    argv = [
        "-m",
        "tandem_cli.cli",
        "platform",
        "--scenario",
        scenario,
        "--case",
        case,
        "--connect",
        f"tcp/127.0.0.1:{zenoh_port}",
    ]
    if clock:
        argv.append("--clock")
    argv += list(extra)
    return _start("platform", argv, "READY", timeout)
