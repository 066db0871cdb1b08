"""The relay on real loopback sockets: routing, measured faults, run-time control, the CLI,
and the relay in front of a running emulator (plain and lockstep)."""

from __future__ import annotations

import argparse
import itertools
import json
import math
import time
from collections.abc import Iterator

import pytest
from netem_helpers import (
    SETPOINT,
    Client,
    Collector,
    binomial_bound,
    encoder,
    heartbeat_frame,
    parse_valid,
    recv_until_quiet,
    setpoint_frame,
    udp_socket,
)
from pymavlink.dialects.v20 import common as mavlink

from sim_autopilot import Emulator, EmulatorConfig, VehicleConfig
from sim_autopilot.netem import (
    DOWN,
    UP,
    DirectionRules,
    Impairments,
    NetemConfig,
    Relay,
    balance,
)
from tandem_cli import cmd_netem

MAV = encoder()
LO = "127.0.0.1"


@pytest.fixture
def relay_pair() -> Iterator:
    """make(config, **kw) -> (relay, ground socket, autopilot socket); all closed after."""
    made: list = []

    def make(config: NetemConfig | None = None, **kw) -> tuple:
        ground, ap = udp_socket(), udp_socket()
        r = Relay((LO, 0), ap.getsockname(), config, **kw).start()
        made.append((r, ground, ap))
        return r, ground, ap

    yield make
    for r, g, a in made:
        r.stop()
        g.close()
        a.close()
        assert not r.errors, r.errors


def send_paced(sock, dest, frames: list[bytes], every: int = 50, pause: float = 0.002) -> None:
    for i, f in enumerate(frames):
        sock.sendto(f, dest)
        if i % every == every - 1:
            time.sleep(pause)


def test_clean_relay_passes_both_ways_and_learns_the_ground(relay_pair) -> None:
    r, ground, ap = relay_pair()
    frames = [setpoint_frame(MAV, i) for i in range(200)]
    send_paced(ground, r.listen_addr, frames)
    got = recv_until_quiet(ap)
    assert [d for _, d in got] == frames  # in order, intact
    # the autopilot answers its peer, the relay's upstream socket; that reaches the ground
    hb = [heartbeat_frame(MAV, i) for i in range(100)]
    send_paced(ap, r.upstream_bind_addr, hb)
    assert [d for _, d in recv_until_quiet(ground)] == hb
    c = r.counters()
    assert c[UP]["sent"] == 200 and c[DOWN]["sent"] == 100
    assert balance(c, UP) == 0 and balance(c, DOWN) == 0


def test_fixed_ground_address_for_a_listening_ground_side(relay_pair) -> None:
    bridge_sock = udp_socket()
    try:
        r, _, ap = relay_pair(ground=bridge_sock.getsockname())
        ap.sendto(heartbeat_frame(MAV, 1), r.upstream_bind_addr)  # the autopilot speaks first
        (_, data), *_ = recv_until_quiet(bridge_sock)
        assert data == heartbeat_frame(MAV, 1)
    finally:
        bridge_sock.close()


def test_down_traffic_without_a_ground_is_counted_not_lost_silently(relay_pair) -> None:
    r, _, ap = relay_pair()
    for i in range(5):
        ap.sendto(heartbeat_frame(MAV, i), r.upstream_bind_addr)
    time.sleep(0.2)
    c = r.counters()
    assert c[DOWN]["no_route"] == 5 and balance(c, DOWN) == 0


def test_measured_loss_matches_counters_and_setting(relay_pair) -> None:
    p, n = 0.2, 3000
    r, ground, ap = relay_pair(NetemConfig.symmetric(Impairments(loss=p), seed=21))
    send_paced(ground, r.listen_addr, [setpoint_frame(MAV, i % 256) for i in range(n)])
    got = recv_until_quiet(ap)
    c = r.counters()
    assert len(got) == c[UP]["sent"] == n - c[UP]["lost_bernoulli"]
    assert abs(c[UP]["lost_bernoulli"] - n * p) <= binomial_bound(n, p)
    assert balance(c, UP) == 0


def test_delay_and_jitter_measured_on_the_wire(relay_pair) -> None:
    d, j = 40.0, 30.0
    r, ground, ap = relay_pair(NetemConfig.symmetric(Impairments(delay_ms=d, jitter_ms=j)))
    sent: dict[int, float] = {}
    lat: list[float] = []
    rx = Collector(ap)
    for i in range(150):
        sent[i] = time.monotonic()
        ground.sendto(setpoint_frame(MAV, i), r.listen_addr)
        time.sleep(0.004)
    for t, data in rx.stop():
        (m,) = parse_valid(data)
        lat.append((t - sent[m.time_boot_ms]) * 1000)
    assert len(lat) == 150
    assert min(lat) >= d - 0.5  # never early
    assert max(lat) <= d + j + 25.0  # late only by scheduling (a loaded CI box)
    assert d + 0.2 * j < sorted(lat)[75] < d + j + 5.0  # the jitter is really applied


def test_duplication_and_reordering_counts_on_the_wire(relay_pair) -> None:
    n = 2000
    imp = Impairments(duplicate=0.1, reorder=0.1, reorder_hold_ms=200.0)
    r, ground, ap = relay_pair(NetemConfig.symmetric(imp, seed=22))
    send_paced(ground, r.listen_addr, [setpoint_frame(MAV, i % 256) for i in range(n)])
    seq = [parse_valid(d)[0].time_boot_ms for _, d in recv_until_quiet(ap)]
    c = r.counters()
    assert len(seq) == n + c[UP]["duplicated"]
    dups = sum(1 for a, b in itertools.pairwise(seq) if a == b)
    back = sum(1 for a, b in itertools.pairwise(seq) if (b - a) % 256 == 255)
    # a duplicate of a held segment leaves with it, so adjacent-equal pairs == duplications
    assert dups == c[UP]["duplicated"]
    assert back == c[UP]["reordered"] > 0
    assert abs(c[UP]["duplicated"] - 0.1 * n) <= binomial_bound(n, 0.1)


def test_corruption_is_rejected_by_the_receivers_crc(relay_pair) -> None:
    n = 1500
    r, ground, ap = relay_pair(NetemConfig.symmetric(Impairments(corrupt=0.25), seed=23))
    frames = [setpoint_frame(MAV, i % 256) for i in range(n)]
    send_paced(ground, r.listen_addr, frames)
    got = recv_until_quiet(ap)
    valid = [m for _, d in got for m in parse_valid(d)]
    c = r.counters()
    assert len(got) == n  # corrupted datagrams still arrive ...
    assert len(valid) == n - c[UP]["corrupted"]  # ... and the receiver's CRC rejects them
    assert abs(c[UP]["corrupted"] - 0.25 * n) <= binomial_bound(n, 0.25)


def test_blackout_interval_is_respected(relay_pair) -> None:
    r, ground, ap = relay_pair(NetemConfig.symmetric(Impairments(delay_ms=20.0)))
    t_start = time.monotonic()
    r.blackout(0.3, start_in_s=0.2)
    stamps = []
    rx = Collector(ap)
    i = 0
    while time.monotonic() - t_start < 0.8:
        ground.sendto(setpoint_frame(MAV, i % 256), r.listen_addr)
        i += 1
        time.sleep(0.005)
    for t, _ in rx.stop():
        stamps.append(t - t_start)
    assert stamps, "nothing passed at all"
    inside = [t for t in stamps if 0.2 + 0.01 < t < 0.5 - 0.01]
    assert inside == []  # nothing leaves during the window (a delayed one neither)
    assert any(t < 0.2 for t in stamps) and any(t > 0.5 for t in stamps)
    c = r.counters()
    assert c[UP]["blackout"] >= 40 and balance(c, UP) == 0


def test_run_time_updates_and_per_message_rules(relay_pair) -> None:
    r, ground, ap = relay_pair()
    r.update(UP, "SET_POSITION_TARGET_LOCAL_NED", loss=1.0)
    ground.sendto(setpoint_frame(MAV, 1), r.listen_addr)
    ground.sendto(heartbeat_frame(MAV, 2), r.listen_addr)
    got = [parse_valid(d)[0].get_type() for _, d in recv_until_quiet(ap, 0.2)]
    assert got == ["HEARTBEAT"]
    r.clear_rule(UP, SETPOINT)
    ground.sendto(setpoint_frame(MAV, 3), r.listen_addr)
    assert len(recv_until_quiet(ap, 0.2)) == 1
    r.update("both", loss=1.0)
    ground.sendto(setpoint_frame(MAV, 4), r.listen_addr)
    assert recv_until_quiet(ap, 0.2) == []
    with pytest.raises(ValueError, match="unknown impairment"):
        r.update(UP, lossy=1.0)
    with pytest.raises(ValueError, match="direction"):
        r.update("sideways", loss=0.0)
    by = r.counters()["by_msg"][UP]["SET_POSITION_TARGET_LOCAL_NED"]
    assert by == {"in": 3, "dropped": 2}


@pytest.mark.parametrize(
    "kw",
    [
        {"listen": ("0.0.0.0", 0)},  # rejected: not loopback
        {"listen": "10.1.2.3:5000"},
        {"upstream": "192.168.1.2:14580"},
        {"upstream_bind": ("255.255.255.255", 0)},  # rejected: broadcast
        {"ground": "localhost:14540"},
    ],
)
def test_non_loopback_addresses_are_refused(kw: dict) -> None:
    args = {"listen": (LO, 0), "upstream": (LO, 9), **kw}
    with pytest.raises(ValueError, match=r"only 127\.0\.0\.1 is allowed"):
        Relay(args.pop("listen"), args.pop("upstream"), **args)


def netem_main(argv: list[str]) -> int:
    """`tandem netem ARGS` with only this sub-command registered."""
    parser = argparse.ArgumentParser(prog="tandem")
    cmd_netem.register(parser.add_subparsers())
    args = parser.parse_args(argv)
    return args.func(args)


def test_cli_runs_reports_and_refuses_bad_input(capsys) -> None:
    ap = udp_socket()
    try:
        port = ap.getsockname()[1]
        argv = ["netem", "--listen", "127.0.0.1:0", "--upstream", f"127.0.0.1:{port}",
                "--listen", "127.0.0.1:0", "--upstream", f"127.0.0.1:{port}", "--seed", "4",
                "--loss", "0.1", "--jitter-ms", "5", "--burst", "0.01/0.5",
                "--rule", "up:SET_POSITION_TARGET_LOCAL_NED:loss=1,delay_ms=3",
                "--blackout", "10:1:down", "--duration", "0.3"]  # fmt: skip
        assert netem_main(argv) == 0
        out = capsys.readouterr().out.splitlines()
        ready = json.loads(out[0].removeprefix("READY "))
        done = json.loads(out[-1].removeprefix("DONE "))
        assert [x["seed"] for x in ready["relays"]] == [4000, 4001]
        assert len(done["counters"]) == 2 and done["errors"] == []
    finally:
        ap.close()
    bad = [
        (["--listen", "10.0.0.1:1", "--upstream", "127.0.0.1:2"], "only 127.0.0.1"),
        (["--listen", "127.0.0.1:0"], "in pairs"),
        (["--listen", "127.0.0.1:0", "--upstream", "127.0.0.1:x"], "127.0.0.1:PORT"),
        (["--loss", "2"], "--loss: must be a probability"),
        (["--jitter-ms", "-1"], "--jitter-ms"),
        (["--burst", "0.1"], "--burst"),
        (["--burst", "0.1/0"], "burst.r"),
        (["--rule", "up:NOPE:loss=1"], "not a MAVLink"),
        (["--rule", "left:*:loss=1"], "direction must be"),
        (["--rule", "up:*:speed=1"], "not key=value"),
        (["--rule", "up:*:loss=x"], "must be a number"),
        (["--blackout", "5"], "START:DURATION"),
        (["--blackout", "5:-1"], "duration_s"),
        (["--seed", "-1"], "--seed"),
    ]
    for extra, msg in bad:
        pair = (
            [] if "--listen" in extra else ["--listen", "127.0.0.1:0", "--upstream", "127.0.0.1:9"]
        )
        assert netem_main(["netem", *pair, *extra]) == 2, extra
        err = capsys.readouterr().err
        assert msg in err and err.startswith("tandem netem: "), (extra, err)


# -- in front of the emulator ------------------------------------------------------------


def _emulator(**kw) -> Emulator:
    vehicles = (VehicleConfig(bind_port=0, target_port=-1),)  # answers its peer: the relay
    return Emulator(EmulatorConfig(vehicles=vehicles, **kw)).start()


def test_relay_in_front_of_the_emulator_drops_only_setpoints() -> None:
    emu = _emulator()
    rules = DirectionRules(Impairments(), {SETPOINT: Impairments(loss=1.0)})
    relay = Relay((LO, 0), (LO, emu.ports[0]), NetemConfig(up=rules)).start()
    c = Client(relay.listen_addr)
    try:
        c.mav.heartbeat_send(6, 8, 0, 0, 0)
        assert c.wait(lambda m: m.get_type() == "HEARTBEAT", 3.0) is not None
        for i in range(30):
            c.mav.set_position_target_local_ned_send(i, 1, 1, 1, 0x0FF8, 0, 0, -5, *[0.0] * 8)
        c.mav.command_long_send(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
        ack = c.wait(lambda m: m.get_type() == "COMMAND_ACK", 3.0)
        assert ack is not None and ack.result == 0
        assert c.wait(lambda m: m.get_type() == "AUTOPILOT_VERSION", 3.0) is not None
        assert emu.last_setpoint(0) is None  # not one setpoint reached the vehicle
        relay.clear_rule(UP, SETPOINT)
        c.mav.set_position_target_local_ned_send(99, 1, 1, 1, 0x0FF8, 0, 0, -5, *[0.0] * 8)
        assert emu.wait_until(lambda e: e.last_setpoint(0) is not None, 2.0)
        cnt = relay.counters()
        assert cnt["by_msg"][UP]["SET_POSITION_TARGET_LOCAL_NED"] == {"in": 31, "dropped": 30}
        assert cnt[DOWN]["sent"] > 10  # telemetry flowed down through the relay
    finally:
        c.close()
        relay.stop()
        emu.stop()
    assert not emu.errors and not relay.errors


LPN = mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED


def lockstep_run(seed: int, steps: int = 150) -> tuple[list, dict]:
    """A lockstep flight through a faulty relay: the client echoes each LOCAL_POSITION_NED's
    stamp in a setpoint. Faults on streams that do not gate the handshake (so no wall-clock
    fallback fires); returns the client's received (type, stamp) sequence and counters."""
    down = DirectionRules(
        Impairments(delay_ms=1.0, jitter_ms=3.0),
        {
            mavlink.MAVLINK_MSG_ID_ATTITUDE: Impairments(loss=0.3, corrupt=0.1, duplicate=0.2),
            mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: Impairments(loss=0.2, jitter_ms=3.0),
            LPN: Impairments(duplicate=0.2, jitter_ms=3.0),
        },
    )
    up = DirectionRules(Impairments(duplicate=0.2, jitter_ms=2.0))
    vehicles = (VehicleConfig(bind_port=0, target_port=-1, start_ned=(0.0, 0.0, -10.0)),)
    emu = Emulator(
        EmulatorConfig(vehicles=vehicles, lockstep=True, lockstep_timeout_s=2.0, airborne=True)
    ).start()
    relay = Relay((LO, 0), (LO, emu.ports[0]), NetemConfig(up=up, down=down, seed=seed)).start()
    c = Client(relay.listen_addr)
    try:
        c.mav.heartbeat_send(6, 8, 0, 0, 0)  # the emulator learns its peer (the relay)
        t = 0
        for _ in range(steps):
            m = c.wait(lambda m, t=t: m.get_msgId() == LPN and m.time_boot_ms == t, 3.0)
            assert m is not None, f"no LOCAL_POSITION_NED at T={t}"
            c.mav.set_position_target_local_ned_send(
                t, 1, 1, 1, 0x0DC7, 0, 0, m.z, 0, 0, 0, 0.5, 0.0, 0.0, 0, 0
            )
            t += 10
        time.sleep(0.05)
        with c.cond:
            seq = [(m.get_type(), getattr(m, "time_boot_ms", getattr(m, "time_usec", -1)))
                   for _, m in c.got]  # fmt: skip
        return seq, relay.counters()
    finally:
        c.close()
        relay.stop()
        emu.stop()


def _upto(seq: list, t_last: int) -> list:
    """The received sequence up to the last step's LOCAL_POSITION_NED (stable prefix)."""
    idx = max(i for i, (k, t) in enumerate(seq) if k == "LOCAL_POSITION_NED" and t == t_last)
    return [x for x in seq[: idx + 1] if x[0] != "HEARTBEAT"]


def test_lockstep_through_the_relay_is_reproducible_under_a_seed() -> None:
    a, ca = lockstep_run(5)
    b, cb = lockstep_run(5)
    c, _ = lockstep_run(6)
    t_last = 149 * 10
    assert _upto(a, t_last) == _upto(b, t_last)  # the same faults on the same traffic
    assert _upto(a, t_last) != _upto(c, t_last)  # another seed: other faults
    for key in ("lost_bernoulli", "corrupted"):
        assert ca[DOWN][key] > 0
    assert ca["by_msg"][DOWN]["ATTITUDE"]["dropped"] > 0
    assert math.isclose(ca[UP]["duplicated"], cb[UP]["duplicated"], abs_tol=2)
