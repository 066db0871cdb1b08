"""Zenoh sessions the way every part of tandem-lift opens them: peer mode, explicit
endpoints (loopback by default in every caller), multicast and gossip scouting off, so
nothing is found that was not named."""

from __future__ import annotations

import json

import zenoh


def zenoh_config(listen: list[str] | None = None, connect: list[str] | None = None) -> zenoh.Config:
    """A peer configuration with explicit endpoints and scouting off."""
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("listen/endpoints", json.dumps(list(listen or [])))
    conf.insert_json5("connect/endpoints", json.dumps(list(connect or [])))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    return conf


def open_session(
    listen: list[str] | None = None,
    connect: list[str] | None = None,
    config: zenoh.Config | None = None,
) -> zenoh.Session:
    """A peer session on `listen`/`connect`, or on `config` (`bridge.zenoh_file`) as is."""
    if config is not None:
        return zenoh.open(config)
    check_endpoints(listen, connect)
    return zenoh.open(zenoh_config(listen, connect))


def check_endpoints(listen: list[str] | None = None, connect: list[str] | None = None) -> None:
    """ValueError naming an endpoint that is not `proto/address`."""
    for ep in [*(listen or []), *(connect or [])]:
        proto, _, addr = ep.partition("/")
        if not proto or not addr:
            raise ValueError(f"zenoh endpoint {ep!r}: must look like tcp/127.0.0.1:7447")
