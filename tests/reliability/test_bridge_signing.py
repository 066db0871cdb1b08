"""MAVLink 2 signing end to end: the bridge signs everything, the emulator requires it; the
bridge refuses unsigned telemetry when asked; a wrong key is refused before arming, with
the reason; the key never appears in what the bridge writes or prints."""

from __future__ import annotations

import socket
from pathlib import Path

import pytest
from bridge_helpers import STATIONARY, case_of, cli_args

from bridge.links import AutopilotLink
from bridge.platform import PlatformFeed
from bridge.service import Mission, MissionConfig
from mavwire.signing import write_key
from mavwire.zenoh_session import open_session
from sim_autopilot import Emulator, EmulatorConfig, VehicleConfig
from tandem_cli.cmd_demo import fly_emulated
from tandem_cli.procs import free_port


def _leaks(root: Path, key: bytes, text: str) -> list[str]:
    """Files (and the printed text) that contain the key as bytes or hex (either case)."""
    needles = [key, key.hex().encode(), key.hex().upper().encode()]
    found = [str(p) for p in root.rglob("*") if p.is_file() and any(n in p.read_bytes()
             for n in needles)]  # fmt: skip
    if any(n.decode("latin-1") in text for n in needles):
        found.append("<stdout/stderr>")
    return found


@pytest.mark.slow
def test_signed_demo_delivers_and_the_key_stays_out_of_the_outputs(tmp_path, capfd) -> None:
    key = write_key(tmp_path / "tandem.key")
    out = tmp_path / "run"
    out.mkdir()
    args = cli_args(
        "demo", "--signing-key", str(tmp_path / "tandem.key"), "--require-signed-telemetry",
        "--out", str(out),
    )  # fmt: skip
    oc = fly_emulated(args, STATIONARY, "thetaL-90", out)
    assert oc.delivered, oc.reason
    sig = oc.summary["signing"]
    for name in ("A", "B"):  # everything the bridge used was signed; nothing was refused
        assert sig[name]["accepted_signed"] > 1000, sig
        assert sig[name]["refused_unsigned"] == sig[name]["refused_bad_signature"] == 0, sig
    cap = capfd.readouterr()
    assert (out / "engagement.rrd").stat().st_size > 0
    assert _leaks(out, key, cap.out + cap.err) == []


def _emulator(key: bytes | None, require: bool, targets: tuple[int, int]) -> Emulator:
    case = case_of(STATIONARY, "thetaL-90")
    from sim_autopilot.scenario import config_from_case

    base = EmulatorConfig(
        vehicles=tuple(
            VehicleConfig(bind_port=0, target_port=t, start_ned=(0.0, case.link.L * i, 0.0))
            for i, t in enumerate(targets)
        ),
        coupling="rigid",
        signing_key=key,
        require_signing=require,
    )
    return Emulator(config_from_case(case, base, altitude_m=10.0)).start()


def _mission(tmp_path: Path, emu_key: bytes | None, bridge_key: bytes, require: bool) -> tuple:
    pa, pb = free_port(), free_port()
    links = (
        AutopilotLink(f"udpin:127.0.0.1:{pa}", "A"),
        AutopilotLink(f"udpin:127.0.0.1:{pb}", "B"),
    )
    for i, link in enumerate(links):
        link.enable_signing(bridge_key, require, link_id=i)
    emu = _emulator(emu_key, emu_key is not None, (pa, pb))
    zp = free_port(socket.SOCK_STREAM)
    session = open_session([f"tcp/127.0.0.1:{zp}"], [])
    feed = PlatformFeed(session)
    lines: list[str] = []
    cfg = MissionConfig(case=case_of(STATIONARY, "thetaL-90"), connect_timeout_s=1.5)
    try:
        oc = Mission(cfg, *links, feed, tmp_path, None, None, log=lines.append).run()
    finally:
        feed.close()
        session.close()
        for link in links:
            link.close()
    return oc, emu, lines


def test_a_bridge_with_the_wrong_key_is_refused_before_arming(tmp_path) -> None:
    right, wrong = bytes(range(1, 33)), bytes(range(101, 133))
    oc, emu, lines = _mission(tmp_path, right, wrong, require=False)
    try:
        assert not oc.delivered and oc.state == "ABORTED"
        assert "signed with another key" in oc.reason and "--signing-key" in oc.reason
        assert not any(emu.truth(i).armed for i in range(2))
        # the emulator refused what the bridge sent (its heartbeats at least), silently; in
        # real time it reads at its next step, so what came last may still be waiting
        assert emu.wait_until(lambda e: e.stats(0)["signing"]["refused_bad_signature"] >= 1, 1.0)
        assert emu.stats(0)["signing"]["accepted_signed"] == 0
    finally:
        emu.stop()
    assert _leaks(tmp_path, wrong, "\n".join(lines)) == []


def test_required_signed_telemetry_refuses_an_unsigned_vehicle(tmp_path) -> None:
    oc, emu, _ = _mission(tmp_path, None, bytes(range(1, 33)), require=True)
    try:
        assert oc.state == "ABORTED" and "no heartbeat" in oc.reason
        assert "unsigned frame(s) refused" in oc.reason  # says why
        assert oc.summary["signing"]["A"]["refused_unsigned"] > 10
        assert oc.summary["signing"]["A"]["accepted_signed"] == 0
        assert not emu.truth(0).armed
    finally:
        emu.stop()


def test_required_signed_telemetry_with_the_wrong_key(tmp_path) -> None:
    oc, emu, _ = _mission(tmp_path, bytes(range(1, 33)), bytes(range(7, 39)), require=True)
    try:
        assert oc.state == "ABORTED" and "no heartbeat" in oc.reason
        assert "signed with another key" in oc.reason
        assert oc.summary["signing"]["B" if "B:" in oc.reason else "A"]["refused_bad_signature"] > 0
    finally:
        emu.stop()


def test_signing_cli_errors(tmp_path, capsys) -> None:
    from tandem_cli.cli import main

    loose = tmp_path / "loose.key"
    loose.write_text("ab" * 32)
    loose.chmod(0o644)
    assert main(["fly", "--signing-key", str(loose), "--out", str(tmp_path / "o")]) == 2
    assert "--signing-key" in capsys.readouterr().err
    assert main(["fly", "--require-signed-telemetry", "--out", str(tmp_path / "o2")]) == 2
    assert "needs --signing-key" in capsys.readouterr().err
    assert main(["demo", "--signing-key", str(tmp_path / "none.key")]) == 2
    assert "not found" in capsys.readouterr().err
