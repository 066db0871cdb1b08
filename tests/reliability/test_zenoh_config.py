"""`--zenoh-config FILE` (bridge/zenoh_file.py): the TLS/ACL blocks of docs/zenoh-security.md
carry a real platform feed on loopback, and every rule refuses what breaks it."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_zenoh_security import certs, doc_block, free_tcp_port  # noqa: F401 (fixture)

from bridge.platform import PlatformFeed
from bridge.zenoh_file import ZenohConfigError, load_config
from mavwire.zenoh_session import open_session
from tandem_cli.cli import main

ROOT = Path(__file__).resolve().parents[2]
QUIET = "scouting: { multicast: { enabled: false }, gossip: { enabled: false } }"


def write_block(tmp: Path, name: str, certs_dir: Path, port: int, addr: str = "127.0.0.1") -> Path:
    text = (doc_block(name).replace("${CERTS}", str(certs_dir))
            .replace("${PLATFORM_ADDR}", addr).replace("${PORT}", str(port)))  # fmt: skip
    path = tmp / name
    path.write_text(text)
    return path


def test_the_docs_tls_configs_carry_the_platform_feed(tmp_path: Path, certs: Path) -> None:  # noqa: F811
    port = free_tcp_port()
    plat = write_block(tmp_path, "platform.json5", certs, port)
    bridge = write_block(tmp_path, "bridge.json5", certs, port)
    proc = subprocess.Popen(
        [sys.executable, "-m", "tandem_cli.cli", "platform", "--stationary", "--zenoh-config",
         str(plat), "--duration", "20"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )  # fmt: skip
    try:
        assert proc.stdout is not None and "READY" in proc.stdout.readline()
        session = open_session(config=load_config(bridge))
        feed = PlatformFeed(session)
        try:
            deadline = time.monotonic() + 15
            while feed.accepted < 3 and time.monotonic() < deadline:
                time.sleep(0.05)
            assert feed.accepted >= 3, (feed.counts(), proc.poll())
            assert feed.latest is not None and not feed.dropped
        finally:
            feed.close()
            session.close()
    finally:
        proc.terminate()
        proc.wait(10)


def test_a_remote_address_needs_allow_remote(tmp_path: Path, certs: Path) -> None:  # noqa: F811
    path = write_block(tmp_path, "bridge.json5", certs, 7447, addr="192.0.2.10")
    with pytest.raises(ZenohConfigError, match=r"connect\.endpoints: 'tls/192\.0\.2\.10:7447' "
                       r"is not loopback.*--allow-remote"):  # fmt: skip
        load_config(path)
    load_config(path, allow_remote=True)  # the same file is accepted when asked


REFUSED = [
    ("multicast", "{ connect: { endpoints: [] }, listen: { endpoints: [] }, scouting: "
     "{ multicast: { enabled: true }, gossip: { enabled: false } } }",
     r"scouting\.multicast\.enabled: must be false \(multicast scouting is off everywhere"),
    ("multicast-default", "{ listen: { endpoints: [] }, scouting: { gossip: { enabled: false } } }",
     r"scouting\.multicast\.enabled: must be false .*unset \(Zenoh's default is true\)"),
    ("gossip", "{ listen: { endpoints: [] }, scouting: { multicast: { enabled: false }, "
     "gossip: { enabled: true } } }", r"scouting\.gossip\.enabled: must be false"),
    ("listen-default", f"{{ {QUIET} }}", r"listen\.endpoints: 'tcp/\[::\]:\d+' is not loopback"),
    ("listen-any", f"{{ listen: {{ endpoints: ['tcp/0.0.0.0:7447'] }}, {QUIET} }}",  # rejected
     r"listen\.endpoints: 'tcp/0\.0\.0\.0:7447' is not loopback"),  # rejected
    ("per-mode", f"{{ listen: {{ endpoints: {{ peer: ['tcp/127.0.0.1:0'], router: "
     f"['tcp/10.1.2.3:7447'] }} }}, {QUIET} }}", r"listen\.endpoints: 'tcp/10\.1\.2\.3:7447'"),
    ("connect-name", f"{{ listen: {{ endpoints: [] }}, connect: {{ endpoints: "
     f"['tcp/platform.example:7447'] }}, {QUIET} }}", r"connect\.endpoints: 'tcp/platform"),
    ("syntax", "{ listen: ", r"cannot load: "),
]  # fmt: skip


@pytest.mark.parametrize("cmd", ["fly", "platform"])
@pytest.mark.parametrize(("name", "text", "error"), REFUSED, ids=[r[0] for r in REFUSED])
def test_cli_refuses(cmd: str, name: str, text: str, error: str, tmp_path: Path, capsys) -> None:
    path = tmp_path / f"{name}.json5"
    path.write_text(text)
    out = ["--out", str(tmp_path / "o")] if cmd == "fly" else []
    assert main([cmd, "--zenoh-config", str(path), *out]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"tandem {cmd}: --zenoh-config {path}: "), err
    assert re.search(error, err), err
    assert not (tmp_path / "o").exists()  # nothing started


@pytest.mark.parametrize(
    ("argv", "error"),
    [
        (["fly", "--allow-remote"], "tandem fly: --allow-remote: needs --zenoh-config FILE"),
        (["fly", "--zenoh-config", "x.json5", "--zenoh-connect", "tcp/127.0.0.1:1"],
         "tandem fly: --zenoh-config: cannot be combined with --zenoh-connect"),
        (["platform", "--zenoh-config", "x.json5", "--listen", "tcp/127.0.0.1:1"],
         "tandem platform: --zenoh-config: cannot be combined with --listen"),
        (["fly", "--zenoh-config", "/nonexistent/z.json5"],
         "tandem fly: --zenoh-config /nonexistent/z.json5: cannot load: no such file"),
    ],
)  # fmt: skip
def test_cli_refuses_the_combinations(argv: list[str], error: str, capsys) -> None:
    assert main(argv) == 2
    assert capsys.readouterr().err.startswith(error)


def test_a_loopback_file_is_accepted(tmp_path: Path) -> None:
    path = tmp_path / "ok.json5"
    path.write_text(f"{{ mode: 'peer', listen: {{ endpoints: ['tcp/127.0.0.1:0', "
                    f"'tcp/[::1]:0', 'unixsock-stream/{tmp_path}/z.sock'] }}, connect: "
                    f"{{ endpoints: ['tls/localhost:7447'] }}, {QUIET} }}")  # fmt: skip
    load_config(path)
