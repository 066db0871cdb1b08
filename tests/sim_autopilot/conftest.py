"""Fixtures: an emulator on ephemeral loopback ports talking to a fresh pymavlink client."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import replace
from typing import Any

import pytest
from sim_helpers import MavClient

from sim_autopilot import Emulator, EmulatorConfig


@pytest.fixture
def emu_factory() -> Iterator[Callable[..., tuple[Emulator, MavClient]]]:
    """Start an emulator whose vehicles all send to one fresh client; both cleaned up."""
    started: list[tuple[Emulator, MavClient]] = []

    def make(config: EmulatorConfig | None = None, **kw: Any) -> tuple[Emulator, MavClient]:
        client = MavClient()
        cfg = config or EmulatorConfig(**kw)
        vehicles = tuple(replace(v, bind_port=0, target_port=client.port) for v in cfg.vehicles)
        emu = Emulator(replace(cfg, vehicles=vehicles)).start()
        client.dest = ("127.0.0.1", emu.ports[0])
        client.routes = {node.sysid: port for node, port in zip(emu.nodes, emu.ports, strict=True)}
        started.append((emu, client))
        return emu, client

    yield make
    for emu, client in started:
        emu.stop()
        client.close()
        assert not emu.errors, emu.errors[0]
