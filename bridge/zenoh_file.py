"""`--zenoh-config FILE`: a Zenoh json5 configuration (e.g. docs/zenoh-security.md's TLS and
access-control blocks) instead of the plain loopback endpoints.

The file is parsed by Zenoh itself and judged on the *effective* values (Zenoh's defaults
for what the file leaves out), so a file that omits a key gets the default's verdict:

- `scouting.multicast.enabled` and `scouting.gossip.enabled` must be false (Zenoh's
  default is on): sessions find each other only through written endpoints. Always.
- every `listen.endpoints` and `connect.endpoints` entry (per mode if given per mode) must
  be on loopback (127.0.0.0/8, ::1, localhost, or a unix socket), unless `allow_remote`
  (`--allow-remote`): Zenoh's default listen endpoint `tcp/[::]:0` is every interface.

`ZenohConfigError` names the option, the file, the key and the rule.
"""

from __future__ import annotations

import argparse
import ipaddress
import json
import re
from pathlib import Path
from typing import Any

import zenoh

LOCAL_PROTOCOLS = ("unixsock-stream", "unixpipe", "vsock")
ENDPOINT_KEYS = ("listen/endpoints", "connect/endpoints")
SCOUTING_KEYS = {
    "scouting/multicast/enabled": "multicast scouting is off everywhere",
    "scouting/gossip/enabled": "gossip scouting is off everywhere",
}


class ZenohConfigError(ValueError):
    """A refused configuration; the text names the option, file, key and rule."""


def endpoint_host(endpoint: str) -> str | None:
    """The host part of `proto/host:port[#...]` (None for a local-only protocol)."""
    proto, _, rest = endpoint.partition("/")
    if proto in LOCAL_PROTOCOLS:
        return None
    addr = rest.split("#", 1)[0].split("?", 1)[0]
    if addr.startswith("["):
        return addr[1 : addr.find("]")] if "]" in addr else addr
    return addr.rsplit(":", 1)[0] if ":" in addr else addr


def is_loopback(endpoint: str) -> bool:
    """The endpoint stays on this host."""
    host = endpoint_host(endpoint)
    if host is None:
        return True
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _endpoints(value: Any) -> list[str]:
    """Endpoint strings of a `listen/endpoints` value: a list, or a dict per mode."""
    if isinstance(value, str):
        return [value]
    if isinstance(value, list):
        return [e for v in value for e in _endpoints(v)]
    if isinstance(value, dict):
        return [e for v in value.values() for e in _endpoints(v)]
    return []


def check_config(conf: zenoh.Config, allow_remote: bool = False) -> None:
    """Raise `ZenohConfigError` (text: `key: rule`) if `conf` breaks a rule above."""
    for key, why in SCOUTING_KEYS.items():
        value = json.loads(conf.get_json(key))
        if value is not False:
            shown = "unset (Zenoh's default is true)" if value is None else json.dumps(value)
            raise ZenohConfigError(f"{key.replace('/', '.')}: must be false ({why}; got {shown})")
    if allow_remote:
        return
    for key in ENDPOINT_KEYS:
        for ep in _endpoints(json.loads(conf.get_json(key))):
            if not is_loopback(ep):
                raise ZenohConfigError(
                    f"{key.replace('/', '.')}: {ep!r} is not loopback (127.0.0.1, ::1, "
                    "localhost); pass --allow-remote for a platform on another host"
                )


def load_config(path: str | Path, allow_remote: bool = False) -> zenoh.Config:
    """Parse and check the json5 file; `ZenohConfigError` names `--zenoh-config FILE`."""
    where = f"--zenoh-config {path}"
    try:
        conf = zenoh.Config.from_file(str(path))
    except zenoh.ZError as exc:
        text = re.sub(r" at \S+:\d+\.?$", "", " ".join(str(exc).split()))
        if not Path(path).is_file():
            text = "no such file"
        raise ZenohConfigError(f"{where}: cannot load: {text}") from None
    try:
        check_config(conf, allow_remote)
    except ZenohConfigError as exc:
        raise ZenohConfigError(f"{where}: {exc}") from None
    return conf


def add_zenoh_config_arguments(p: argparse.ArgumentParser) -> None:
    """--zenoh-config and --allow-remote (fly, platform): see bridge/zenoh_file.py."""
    p.add_argument(
        "--zenoh-config",
        metavar="FILE",
        help="Zenoh json5 configuration (TLS, ACL: docs/zenoh-security.md) instead of the "
        "endpoint options; multicast and gossip scouting must be off",
    )
    p.add_argument(
        "--allow-remote",
        action="store_true",
        help="with --zenoh-config: allow listen/connect endpoints beyond loopback",
    )


def zenoh_config_from_args(
    args: argparse.Namespace, endpoint_options: dict[str, Any]
) -> zenoh.Config | None:
    """The checked --zenoh-config (None without it); ValueError names the option and rule.

    `endpoint_options` maps the command's endpoint options to their given values: they
    cannot be combined with a file (its endpoints are the ones used)."""
    path = getattr(args, "zenoh_config", None)
    if path is None:
        if getattr(args, "allow_remote", False):
            raise ValueError("--allow-remote: needs --zenoh-config FILE")
        return None
    given = [name for name, value in endpoint_options.items() if value]
    if given:
        raise ValueError(
            f"--zenoh-config: cannot be combined with {'/'.join(given)} "
            "(write the endpoints in the file)"
        )
    return load_config(path, bool(getattr(args, "allow_remote", False)))
