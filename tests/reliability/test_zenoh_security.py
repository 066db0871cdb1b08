"""Zenoh over mTLS on loopback with certificates made here, and the access-control rule that
lets the bridge only subscribe to the platform state. The configurations are the JSON5
blocks of docs/zenoh-security.md, loaded from that file."""

from __future__ import annotations

import re
import shutil
import socket
import subprocess
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import zenoh

DOC = Path(__file__).resolve().parents[2] / "docs" / "zenoh-security.md"
STATE = "tandem/platform/state"
OTHER = "tandem/platform/other"

pytestmark = pytest.mark.skipif(
    shutil.which("openssl") is None, reason="needs the openssl CLI to make the certificates"
)


def _openssl(*args: str, cwd: Path) -> None:
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True, timeout=30)


def _ca(d: Path, name: str) -> None:
    _openssl("req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1",
             "-nodes", "-keyout", f"{name}-key.pem", "-out", f"{name}.pem", "-days", "2",
             "-subj", f"/CN={name}", "-addext", "basicConstraints=critical,CA:TRUE",
             "-addext", "keyUsage=critical,keyCertSign,cRLSign", cwd=d)  # fmt: skip


def _leaf(d: Path, name: str, cn: str, ca: str) -> None:
    _openssl("req", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes",
             "-keyout", f"{name}-key.pem", "-out", f"{name}.csr", "-subj", f"/CN={cn}",
             cwd=d)  # fmt: skip
    (d / f"{name}.ext").write_text(
        "basicConstraints=critical,CA:FALSE\nkeyUsage=critical,digitalSignature\n"
        "extendedKeyUsage=serverAuth,clientAuth\nsubjectAltName=IP:127.0.0.1,DNS:localhost\n"
    )
    _openssl("x509", "-req", "-in", f"{name}.csr", "-CA", f"{ca}.pem", "-CAkey",
             f"{ca}-key.pem", "-CAcreateserial", "-out", f"{name}.pem", "-days", "2",
             "-extfile", f"{name}.ext", cwd=d)  # fmt: skip
    (d / f"{name}-key.pem").chmod(0o600)


@pytest.fixture(scope="module")
def certs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """ca (the deployment's), wrongca; platform, bridge and intruder from ca; rogue
    (CN=bridge) from wrongca."""
    d = tmp_path_factory.mktemp("pki")
    _ca(d, "ca")
    _ca(d, "wrongca")
    _leaf(d, "platform", "platform", "ca")
    _leaf(d, "bridge", "bridge", "ca")
    _leaf(d, "intruder", "intruder", "ca")
    _leaf(d, "rogue", "bridge", "wrongca")
    return d


def doc_block(name: str) -> str:
    """The ```json5 NAME block of docs/zenoh-security.md."""
    m = re.search(rf"```json5 {re.escape(name)}\n(.*?)```", DOC.read_text(), re.S)
    assert m, f"{DOC} has no json5 block named {name}"
    return m.group(1)


def free_tcp_port() -> int:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def config(name: str, certs: Path, port: int, **overrides: str) -> zenoh.Config:
    """A doc block with its placeholders filled; overrides: key path -> JSON5 value."""
    text = (doc_block(name).replace("${CERTS}", str(certs))
            .replace("${PLATFORM_ADDR}", "127.0.0.1").replace("${PORT}", str(port)))  # fmt: skip
    assert "${" not in text
    conf = zenoh.Config.from_json5(text)
    for key, value in overrides.items():
        conf.insert_json5(key, value)
    return conf


class Inbox:
    """Payloads received by subscribers, thread-safe."""

    def __init__(self) -> None:
        self.items: list[tuple[str, bytes]] = []
        self.lock = threading.Lock()

    def sink(self, tag: str) -> Callable[[zenoh.Sample], None]:
        def on(sample: zenoh.Sample) -> None:
            with self.lock:
                self.items.append((tag, sample.payload.to_bytes()))

        return on

    def of(self, tag: str, prefix: bytes = b"") -> list[bytes]:
        with self.lock:
            return [p for t, p in self.items if t == tag and p.startswith(prefix)]


@pytest.fixture
def sessions() -> Iterator[Callable[[zenoh.Config], zenoh.Session]]:
    opened: list[zenoh.Session] = []

    def open_(conf: zenoh.Config) -> zenoh.Session:
        s = zenoh.open(conf)
        opened.append(s)
        return s

    yield open_
    for s in reversed(opened):
        s.close()


def publish_until(pub: zenoh.Session, key: str, done: Callable[[], bool], limit_s: float) -> int:
    """Put numbered payloads every 20 ms until done() or limit_s; returns how many."""
    end = time.monotonic() + limit_s
    n = 0
    while time.monotonic() < end and not done():
        pub.put(key, b"p%d" % n)
        n += 1
        time.sleep(0.02)
    return n


def test_mtls_round_trip_with_the_right_ca(certs: Path, sessions) -> None:
    port = free_tcp_port()
    plat = sessions(config("platform.json5", certs, port, access_control="{enabled: false}"))
    bridge = sessions(config("bridge.json5", certs, port))
    box = Inbox()
    bridge.declare_subscriber(STATE, box.sink("bridge"))
    publish_until(plat, STATE, lambda: len(box.of("bridge")) >= 5, 10.0)
    assert len(box.of("bridge", b"p")) >= 5


@pytest.mark.parametrize(
    ("what", "overrides"),
    [
        ("bridge trusts another CA", {"transport/link/tls/root_ca_certificate": "wrongca.pem"}),
        ("bridge's certificate from another CA", {
            "transport/link/tls/connect_certificate": "rogue.pem",
            "transport/link/tls/connect_private_key": "rogue-key.pem",
        }),
    ],
)  # fmt: skip
def test_mtls_refuses_a_wrong_ca(certs: Path, sessions, what: str, overrides: dict) -> None:
    port = free_tcp_port()
    plat = sessions(config("platform.json5", certs, port, access_control="{enabled: false}"))
    full = {k: f'"{certs / v}"' for k, v in overrides.items()}
    bad = sessions(config("bridge.json5", certs, port, **full))
    box = Inbox()
    bad.declare_subscriber(STATE, box.sink("bad"))
    publish_until(plat, STATE, lambda: False, 1.5)
    assert box.of("bad") == [], what
    # control: the platform was publishing all along; a correct bridge receives it
    good = sessions(config("bridge.json5", certs, port))
    good.declare_subscriber(STATE, box.sink("good"))
    publish_until(plat, STATE, lambda: len(box.of("good")) >= 3, 10.0)
    assert len(box.of("good")) >= 3
    assert box.of("bad") == [], what


@pytest.mark.parametrize("acl", [True, False])
def test_access_control_lets_the_bridge_only_subscribe_to_the_state(
    certs: Path, sessions, acl: bool
) -> None:
    port = free_tcp_port()
    extra = {} if acl else {"access_control": "{enabled: false}"}
    plat = sessions(config("platform.json5", certs, port, **extra))
    bridge = sessions(config("bridge.json5", certs, port))
    intruder = sessions(config("bridge.json5", certs, port, **{
        "transport/link/tls/connect_certificate": f'"{certs / "intruder.pem"}"',
        "transport/link/tls/connect_private_key": f'"{certs / "intruder-key.pem"}"',
    }))  # fmt: skip
    box = Inbox()
    plat.declare_subscriber(STATE, box.sink("platform"))
    bridge.declare_subscriber(STATE, box.sink("bridge-state"))
    bridge.declare_subscriber(OTHER, box.sink("bridge-other"))
    intruder.declare_subscriber(STATE, box.sink("intruder"))

    def enough() -> bool:
        return len(box.of("bridge-state", b"p")) >= 10

    end = time.monotonic() + 10.0
    n = 0
    while time.monotonic() < end and not (enough() and n >= 40):
        plat.put(STATE, b"p%d" % n)
        plat.put(OTHER, b"o%d" % n)
        bridge.put(STATE, b"b%d" % n)  # the bridge trying to publish the platform state
        n += 1
        time.sleep(0.02)
    time.sleep(0.2)
    assert len(box.of("bridge-state", b"p")) >= 10  # allowed: the state reaches the bridge
    if acl:
        assert box.of("platform", b"b") == []  # the bridge's put was denied
        assert box.of("bridge-other") == []  # its subscription elsewhere was denied
        assert box.of("intruder") == []  # another identity gets nothing
    else:  # control: without the rules all three do flow
        assert len(box.of("platform", b"b")) >= 10
        assert len(box.of("bridge-other", b"o")) >= 10
        assert len(box.of("intruder", b"p")) >= 10
