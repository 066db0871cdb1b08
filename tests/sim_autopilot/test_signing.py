"""MAVLink 2 signing: key files, the emulator's refusals (PX4 MAV_SIGN_CFG semantics), signed
telemetry checked with pymavlink's own verifier, and the key kept out of every output.

Refused frames get no answer at all (no COMMAND_ACK, no STATUSTEXT), as PX4's parser drops a
frame that fails its signature check before any handler sees it."""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink
from sim_helpers import MavClient

from mavwire.signing import (
    TICKS_PER_S,
    KeyFileError,
    LinkSigning,
    SigningPolicy,
    Verdict,
    load_key,
    now_ticks,
    write_key,
)
from sim_autopilot import EmulatorConfig, VehicleConfig

M = mavlink
ROOT = Path(__file__).resolve().parents[2]
ACCEPTED = 0
OFFBOARD_MODE = (6, 0)
POSITION = 0b1101_1111_1000
KEY = bytes(range(101, 133))  # 32 bytes; distinctive so a leak would be found
OTHER_KEY = bytes(range(1, 33))


def _sign(client: MavClient, key: bytes, link_id: int = 1, timestamp: int | None = None) -> None:
    """Let pymavlink (not our code) sign what the client sends."""
    s = client.mav.signing
    s.secret_key = key
    s.sign_outgoing = True
    s.link_id = link_id
    s.timestamp = now_ticks() if timestamp is None else timestamp


def _one(required: bool = True, key: bytes | None = KEY) -> EmulatorConfig:
    return EmulatorConfig(vehicles=(VehicleConfig(),), signing_key=key, require_signing=required)


def _counters(emu) -> dict[str, int]:
    return emu.stats(0)["signing"]


def _wait_counter(emu, name: str, value: int, timeout: float = 2.0) -> None:
    assert emu.wait_until(lambda e: _counters(e)[name] >= value, timeout), _counters(emu)


def _no_ack(client: MavClient, timeout: float = 0.4) -> None:
    with pytest.raises(AssertionError):
        client.wait("COMMAND_ACK", timeout=timeout)


def _arm_frame(client: MavClient, arm: float = 1.0) -> bytes:
    """A COMMAND_LONG ARM/DISARM frame packed (and signed) by the client's pymavlink."""
    msg = client.mav.command_long_encode(
        1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, arm, 0, 0, 0, 0, 0, 0
    )
    return msg.pack(client.mav)


# -- key files -------------------------------------------------------------------------
def _key_file(tmp_path: Path, data: bytes, mode: int = 0o600, name: str = "k") -> Path:
    p = tmp_path / name
    p.write_bytes(data)
    p.chmod(mode)
    return p


def test_load_key_raw_and_hex(tmp_path):
    assert load_key(_key_file(tmp_path, KEY, name="raw")) == KEY
    assert load_key(_key_file(tmp_path, KEY.hex().encode() + b"\n", 0o400, "hex")) == KEY
    assert load_key(_key_file(tmp_path, KEY.hex().upper().encode(), name="HEX")) == KEY
    p = tmp_path / "new"
    k = write_key(p)
    assert (p.stat().st_mode & 0o777) == 0o600 and load_key(p) == k and len(k) == 32
    with pytest.raises(FileExistsError):
        write_key(p)


@pytest.mark.parametrize("mode", [0o644, 0o640, 0o604, 0o660, 0o601])
def test_load_key_refuses_loose_permissions(tmp_path, mode):
    p = _key_file(tmp_path, KEY.hex().encode(), mode)
    with pytest.raises(KeyFileError) as err:
        load_key(p)
    text = str(err.value)
    assert str(p) in text and f"{mode:04o}" in text and "0600" in text and "group" in text
    assert KEY.hex() not in text


@pytest.mark.parametrize(
    "data",
    [
        KEY[:31],
        KEY + b"\x01",
        KEY.hex()[:63].encode(),
        (KEY.hex() + "a").encode(),
        b"z" * 64,
        b"",
        KEY * 2,  # 64 raw bytes are not 64 hex characters
    ],
)
def test_load_key_refuses_wrong_length_or_form(tmp_path, data):
    p = _key_file(tmp_path, data)
    with pytest.raises(KeyFileError) as err:
        load_key(p)
    text = str(err.value)
    assert str(p) in text and "32 raw bytes or 64 hexadecimal characters" in text
    assert KEY.hex()[:16] not in text and repr(KEY[:8])[2:-1] not in text


def test_load_key_refuses_zero_key_missing_file_and_directory(tmp_path):
    with pytest.raises(KeyFileError, match="all-zero"):
        load_key(_key_file(tmp_path, bytes(32)))
    with pytest.raises(KeyFileError, match="not found"):
        load_key(tmp_path / "missing")
    d = tmp_path / "dir"
    d.mkdir(mode=0o700)
    with pytest.raises(KeyFileError, match="regular file"):
        load_key(d)


def test_key_not_in_reprs():
    cfg = _one()
    link = LinkSigning(KEY)
    for text in (repr(cfg), str(cfg), repr(link), repr(link.policy)):
        assert KEY.hex() not in text and repr(KEY) not in text and "101, 102" not in text
    with pytest.raises(ValueError, match="needs a signing_key"):
        EmulatorConfig(require_signing=True)
    with pytest.raises(ValueError, match="32 bytes"):
        EmulatorConfig(signing_key=KEY[:16])


def test_policy_follows_px4():
    p = SigningPolicy(require=True)
    assert p.allows_unsigned(M.MAVLINK_MSG_ID_RADIO_STATUS)
    assert p.allows_unsigned(M.MAVLINK_MSG_ID_ADSB_VEHICLE)
    assert p.allows_unsigned(M.MAVLINK_MSG_ID_COLLISION)
    for mid in (
        M.MAVLINK_MSG_ID_HEARTBEAT,
        M.MAVLINK_MSG_ID_COMMAND_LONG,
        M.MAVLINK_MSG_ID_COMMAND_INT,
        M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED,
        M.MAVLINK_MSG_ID_SET_MODE,
        M.MAVLINK_MSG_ID_PARAM_SET,
        M.MAVLINK_MSG_ID_SETUP_SIGNING,
    ):
        assert not p.allows_unsigned(mid)
    assert SigningPolicy(require=False).allows_unsigned(M.MAVLINK_MSG_ID_COMMAND_LONG)


# -- the emulator ----------------------------------------------------------------------
def test_signed_client_arms_and_flies(emu_factory):
    emu, c = emu_factory(_one())
    _sign(c, KEY)
    for _ in range(60):
        c.setpoint(1, POSITION, pos=(0.0, 0.0, -3.0))
        time.sleep(0.02)
    assert c.command(1, M.MAV_CMD_DO_SET_MODE, 1, 6, 0).result == ACCEPTED
    assert c.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ACCEPTED
    end = time.monotonic() + 5.0
    while time.monotonic() < end and emu.truth(0).pos_local[2] > -2.0:
        c.setpoint(1, POSITION, pos=(0.0, 0.0, -3.0))
        time.sleep(0.02)
    t = emu.truth(0)
    assert t.armed and t.mode == OFFBOARD_MODE and t.pos_local[2] < -2.0
    n = _counters(emu)
    assert n["accepted_signed"] > 60 and n["accepted_signed"] == emu.stats(0)["received"]
    assert n["refused_unsigned"] == n["refused_bad_signature"] == n["refused_replay"] == 0


def test_unsigned_commands_and_setpoints_refused(emu_factory):
    emu, c = emu_factory(_one())
    c.heartbeat(1)  # telemetry flows to the client regardless
    c.route(1)
    c.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    c.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 4, 6, 0, 0, 0, 0)  # Land
    for _ in range(10):
        c.setpoint(1, POSITION, pos=(0.0, 0.0, -3.0))
    c.mav.set_mode_send(1, 1, 6 << 16)
    c.mav.heartbeat_send(6, 8, 0, 0, 0)  # PX4 does not take an unsigned HEARTBEAT either
    c.mav.radio_status_send(200, 190, 100, 90, 80, 0, 0)  # ... but takes RADIO_STATUS
    _wait_counter(emu, "refused_unsigned", 14)
    _no_ack(c)
    t = emu.truth(0)
    assert not t.armed and t.mode == (4, 3) and emu.last_setpoint(0) is None
    n = _counters(emu)
    assert n == {
        "accepted_signed": 0,
        "accepted_unsigned": 1,
        "refused_unsigned": 14,
        "refused_bad_signature": 0,
        "refused_replay": 0,
    }
    assert emu.stats(0)["received"] == 1  # only RADIO_STATUS got past the check


def test_refused_frames_do_not_redirect_telemetry(emu_factory):
    emu, c = emu_factory(_one())
    other = MavClient(sysid=250)
    try:
        other.dest = c.dest
        other.mav.ping_send(0, 0, 0, 0)  # unsigned: must not make `other` the peer
        _wait_counter(emu, "refused_unsigned", 1)
        time.sleep(0.3)
        assert other.count("LOCAL_POSITION_NED") == 0
        _sign(other, KEY)
        other.mav.ping_send(0, 0, 0, 0)  # signed: the emulator now answers `other` too
        other.wait("LOCAL_POSITION_NED", timeout=1.0)
    finally:
        other.close()


def test_optional_signing_accepts_unsigned_like_mav_sign_cfg_0(emu_factory):
    emu, c = emu_factory(_one(required=False))
    assert c.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ACCEPTED
    assert emu.truth(0).armed and _counters(emu)["accepted_unsigned"] >= 1


def test_wrong_key_refused_and_cannot_poison_the_stream(emu_factory, caplog):
    caplog.set_level(logging.DEBUG)
    emu, c = emu_factory(_one())
    # Forged with another key and a timestamp far ahead: refused, and it must not make the
    # genuine stream (same link id, system, component) look like a replay afterwards.
    _sign(c, OTHER_KEY, link_id=1, timestamp=now_ticks() + 1000 * TICKS_PER_S)
    c.route(1)
    c.raw(_arm_frame(c))
    for _ in range(5):
        c.setpoint(1, POSITION, pos=(0.0, 0.0, -3.0))
    _wait_counter(emu, "refused_bad_signature", 6)
    _no_ack(c)
    assert not emu.truth(0).armed and emu.last_setpoint(0) is None
    _sign(c, KEY, link_id=1)
    assert c.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ACCEPTED
    assert emu.truth(0).armed
    n = _counters(emu)
    assert n["refused_bad_signature"] == 6 and n["accepted_signed"] == 1
    assert n["refused_unsigned"] == n["refused_replay"] == 0
    assert KEY.hex() not in caplog.text and OTHER_KEY.hex() not in caplog.text


def test_replayed_frame_refused(emu_factory):
    emu, c = emu_factory(_one())
    _sign(c, KEY)
    arm = _arm_frame(c)
    c.route(1)
    c.raw(arm)
    assert c.wait("COMMAND_ACK", lambda m: m.command == 400).result == ACCEPTED
    assert emu.truth(0).armed
    assert c.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == ACCEPTED
    assert not emu.truth(0).armed
    c.clear("COMMAND_ACK")
    c.raw(arm)  # the same bytes again: would re-arm the vehicle
    _wait_counter(emu, "refused_replay", 1)
    _no_ack(c)
    assert not emu.truth(0).armed
    # A new stream (other link id) whose clock is 2 min behind: refused as too old.
    late = MavClient()
    try:
        late.dest = c.dest
        _sign(late, KEY, link_id=9, timestamp=now_ticks() - 120 * TICKS_PER_S)
        late.raw(_arm_frame(late))
        _wait_counter(emu, "refused_replay", 2)
        assert not emu.truth(0).armed
    finally:
        late.close()
    n = _counters(emu)
    assert n["accepted_signed"] == 2 and n["refused_replay"] == 2


def _timestamp(frame: bytes) -> int:
    return int.from_bytes(frame[-12:-6], "little")


def test_telemetry_signed_and_verifies_with_the_key(emu_factory):
    _, c = emu_factory(_one())
    time.sleep(1.2)  # at least one of every stream, HEARTBEAT included
    with c.cond:
        frames = [bytes(m.get_msgbuf()) for lst in c.msgs.values() for m in lst]
    kinds = set(c.msgs)
    assert {"HEARTBEAT", "LOCAL_POSITION_NED", "ATTITUDE", "SYS_STATUS"} <= kinds
    assert len(frames) > 100
    frames.sort(key=_timestamp)  # one sender: signing timestamps give the send order
    assert all(f[0] == M.PROTOCOL_MARKER_V2 and f[2] & M.MAVLINK_IFLAG_SIGNED for f in frames)

    right = mavlink.MAVLink(None)  # pymavlink's own verifier, strict (no callback)
    right.signing.secret_key = KEY
    right.robust_parsing = True
    wrong = mavlink.MAVLink(None)
    wrong.signing.secret_key = OTHER_KEY
    wrong.robust_parsing = True
    ours = LinkSigning(KEY, SigningPolicy(require=True))
    for f in frames:
        (good,) = right.parse_buffer(f)
        assert good.get_type() != "BAD_DATA" and good._signed
        (bad,) = wrong.parse_buffer(f)
        assert bad.get_type() == "BAD_DATA"
        assert ours.check(f) is Verdict.SIGNED
    assert right.signing.goodsig_count == len(frames) and wrong.signing.badsig_count == len(frames)
    assert ours.check(frames[-1]) is Verdict.REPLAY  # and the stamps strictly increase


# -- command line ----------------------------------------------------------------------
def _emulate(*args: str) -> list[str]:
    return [sys.executable, "-m", "sim_autopilot", "--vehicles", "1", "--bind-ports", "0", *args]


def _leaks(out: bytes, key: bytes) -> bool:
    return any(s in out for s in (key, key.hex().encode(), key.hex().upper().encode()))


def test_cli_signing_counts_refusals_and_never_prints_the_key(tmp_path):
    key_path = tmp_path / "tandem.key"
    key = write_key(key_path)
    client = MavClient()
    proc = subprocess.Popen(
        _emulate(f"--target-ports={client.port}", "--signing-key", str(key_path),
                 "--require-signing", "--duration", "2.0"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        cwd=ROOT,
    )  # fmt: skip
    try:
        assert proc.stdout is not None
        first = proc.stdout.readline()
        ready = json.loads(first.decode().removeprefix("READY "))
        assert ready["signing"] == "required"
        client.dest = ("127.0.0.1", ready["ports"][0])
        client.heartbeat(1)
        client.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        _no_ack(client)
        _sign(client, key)
        assert client.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ACCEPTED
        out, err = proc.communicate(timeout=15)
    finally:
        client.close()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    done = json.loads(out.decode().strip().splitlines()[-1].removeprefix("DONE "))
    (counts,) = done["signing"]
    assert counts["refused_unsigned"] >= 1 and counts["accepted_signed"] >= 1
    assert not _leaks(first + out + err, key)


def test_cli_refuses_loose_key_file_and_require_without_key(tmp_path):
    key_path = tmp_path / "loose.key"
    key = write_key(key_path)
    key_path.chmod(0o644)
    res = subprocess.run(
        _emulate("--signing-key", str(key_path), "--duration", "0.1"),
        capture_output=True,
        timeout=30,
        cwd=ROOT,
    )
    err = res.stderr.decode()
    assert res.returncode == 2 and str(key_path) in err and "0644" in err and "0600" in err
    assert not _leaks(res.stdout + res.stderr, key)
    res = subprocess.run(
        _emulate("--require-signing", "--duration", "0.1"), capture_output=True, timeout=30
    )
    assert res.returncode == 2 and b"needs --signing-key" in res.stderr


def test_key_file_permissions_checked_on_the_file_not_the_name(tmp_path):
    target = _key_file(tmp_path, KEY.hex().encode(), 0o644, "target")
    link = tmp_path / "link"
    os.symlink(target, link)
    with pytest.raises(KeyFileError, match="0644"):
        load_key(link)


def test_one_mavlink_object_signs_and_passes_frames_up_for_check():
    """The bridge's shape: one pymavlink object sends and parses (as mavutil does)."""
    sent: list[bytes] = []

    class Sink:
        def write(self, buf: bytes) -> None:
            sent.append(bytes(buf))

    link = LinkSigning(KEY, SigningPolicy(require=True))
    mav = mavlink.MAVLink(Sink(), srcSystem=245, srcComponent=190)
    mav.robust_parsing = True
    link.sign_outgoing(mav, link_id=3)
    for _ in range(3):
        link.before_send(mav)
        mav.heartbeat_send(6, 8, 0, 0, 0)
    assert all(f[2] & M.MAVLINK_IFLAG_SIGNED and f[-13] == 3 for f in sent)
    assert [LinkSigning(KEY).check(f) for f in sent] == [Verdict.SIGNED] * 3
    plain = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    unsigned = plain.heartbeat_encode(2, 12, 0, 0, 0).pack(plain)
    other = LinkSigning(OTHER_KEY)
    forged_mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    other.sign_outgoing(forged_mav)
    forged = forged_mav.heartbeat_encode(2, 12, 0, 0, 0).pack(forged_mav)
    for frame, verdict in ((unsigned, Verdict.UNSIGNED), (forged, Verdict.BAD_SIGNATURE)):
        (msg,) = mav.parse_buffer(frame)  # pymavlink hands it up instead of dropping it ...
        assert msg.get_type() == "HEARTBEAT"
        assert link.check(msg.get_msgbuf()) is verdict  # ... and the check refuses it
    assert link.counters.refused == 2
