"""Both vehicles on one MAVLink connection (a router's endpoint, a radio), told apart by
system id: the paper's missions delivered through it, discovery's refusals (an id missing,
the same id twice, an id claimed by a third autopilot: from another address, or behind the
same router with another boot clock), one silent vehicle on the busy link -> hold, and
each vehicle with its own signing key on the shared link."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time

import pytest
from bridge_helpers import MANEUVERING, STATIONARY, at_time, case_of, cli_args, fly_in_process

from bridge.links import CLOCK_LEAK, SharedLink
from sim_autopilot import Emulator, EmulatorConfig, VehicleConfig
from sim_autopilot.netem import Blackout, Impairments, NetemConfig
from sim_autopilot.router import Router, VehicleSide
from sim_autopilot.router import main as router_main
from tandem_cli.cmd_demo import fly_emulated
from tandem_cli.procs import ROOT, free_port

HOLD = (4, 3)


@pytest.mark.parametrize(("scenario", "case"), [(STATIONARY, "thetaL-90"), (MANEUVERING, "M1")])
def test_one_link_demo_delivers(tmp_path, scenario, case):
    """`tandem demo --one-link`: the emulator's two vehicles on one UDP port, the bridge on
    one connection; the same tolerances as the two-port demo."""
    args = cli_args("demo", "--one-link", "--no-rrd", "--out", str(tmp_path))
    # a starved machine must not let the world run ahead of the bridge (offboard loss)
    oc = fly_emulated(args, scenario, case, tmp_path, emulator_extra=("--lockstep-timeout", "5"))
    s = oc.summary
    assert oc.delivered, oc.reason
    assert oc.state == "DONE"
    assert s["soft"] and s["v_rel_final_mps"] < 0.2
    assert abs(s["landing_angle_error_deg"]) < 1.0
    assert abs(s["link_error_deg"]) < 1.0
    if case.startswith("theta"):
        assert abs(s["los_error_deg"]) < 0.5
    assert s["terminal"]["touchdown_range_m"] < 0.1
    links = s["links"]
    assert links["A"]["one_link"] and links["A"]["vehicles"] == {"A": 1, "B": 2}
    assert links["A"]["url"] != links["B"]["url"]  # "... system 1" / "... system 2"
    assert links["A"]["unrouted_frames"] == {}  # nobody else on the link
    # each vehicle's telemetry went to its own link: the log names both, each with its own
    # boot clock stream of LOCAL_POSITION_NED
    seen = {"A": 0, "B": 0}
    for line in (tmp_path / "telemetry.jsonl").read_text().splitlines():
        if '"LOCAL_POSITION_NED"' in line:
            seen["A" if '"vehicle": "A"' in line else "B"] += 1
    assert min(seen.values()) > 1000, seen
    assert abs(seen["A"] - seen["B"]) < 0.05 * seen["A"], seen
    # the one connection's traffic: both vehicles' setpoints went out on it
    sent = links["A"]["traffic"]["sent"]["by_type"]
    assert sent["SET_POSITION_TARGET_LOCAL_NED"]["frames_per_s"] > 0
    events = [e["text"] for e in s["events"]]
    assert any("autopilots heard: system 1 component 1 (PX4" in t for t in events), events


def _emulator_one_link(
    target: int, sysids: tuple[int, ...] = (1, 2), bind: int = 0, **kw
) -> Emulator:
    cfg = EmulatorConfig(
        vehicles=tuple(
            VehicleConfig(bind_port=0, start_ned=(0.0, 2.0 * i, 0.0), sysid=s)
            for i, s in enumerate(sysids)
        ),
        one_link_bind_port=bind,
        one_link_target_port=target,
        **kw,
    )
    return Emulator(cfg)  # started by `with` or .start()


def _discover(link: SharedLink, ids: tuple[int, int], timeout: float = 3.0):
    link.vehicle("A", ids[0])
    link.vehicle("B", ids[1])
    return link.discover(timeout)


def test_discovery_lists_both_and_passes():
    port = free_port()
    link = SharedLink(f"udpin:127.0.0.1:{port}", discovery_s=1.2)
    with _emulator_one_link(port):
        d = _discover(link, (1, 2))
    link.close()
    assert d.problem is None, d.problem
    assert "system 1 component 1 (PX4, QUADROTOR" in d.listing
    assert "system 2 component 1 (PX4, QUADROTOR" in d.listing


def test_discovery_refuses_a_missing_id_naming_what_it_heard():
    port = free_port()
    link = SharedLink(f"udpin:127.0.0.1:{port}", discovery_s=1.2)
    with _emulator_one_link(port):
        t0 = time.monotonic()
        d = _discover(link, (1, 3), timeout=2.0)
        waited = time.monotonic() - t0
    link.close()
    assert d.problem is not None
    assert "no autopilot with system id 3 (vehicle B)" in d.problem
    assert "system 1 component 1" in d.problem and "system 2 component 1" in d.problem
    assert 2.0 <= waited < 3.0  # the connect timeout, not forever


def test_same_id_twice_is_refused():
    link = SharedLink(f"udpin:127.0.0.1:{free_port()}")
    link.vehicle("A", 1)
    with pytest.raises(ValueError, match="system 1 is already vehicle A"):
        link.vehicle("B", 1)
    link.close()
    # and on the command line, before anything is opened
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    argv = [sys.executable, "-m", "tandem_cli.cli", "fly", "--link", "udpin:127.0.0.1:1"]
    r = subprocess.run(
        [*argv, "--a-sysid", "4", "--b-sysid", "4"],
        cwd=ROOT, capture_output=True, text=True, env=env, timeout=60,
    )  # fmt: skip
    assert r.returncode == 2
    assert "--b-sysid: must differ from --a-sysid (both 4)" in r.stderr
    r = subprocess.run(
        [*argv, "--a", "udpin:127.0.0.1:2"], cwd=ROOT, capture_output=True, text=True,
        env=env, timeout=60,
    )  # fmt: skip
    assert r.returncode == 2 and "--link: both vehicles are on it" in r.stderr


def test_discovery_refuses_an_id_claimed_from_a_second_address():
    """A third autopilot (another emulator, system id 1 too) sends to the same port."""
    port = free_port()
    link = SharedLink(f"udpin:127.0.0.1:{port}", discovery_s=1.5)
    with _emulator_one_link(port), _emulator_one_link(port, sysids=(1,)):
        d = _discover(link, (1, 2))
    link.close()
    assert d.problem is not None
    assert "system id 1 (vehicle A) is claimed by more than one autopilot" in d.problem
    assert "heartbeats from 2 addresses" in d.problem
    assert "system 2" not in d.problem.split("claimed")[1]  # B is not the one named


def test_discovery_refuses_an_id_claimed_behind_one_router():
    """Behind a router every frame comes from one address: the impostor (system id 2,
    booted 3 s later) shows as a second boot clock interleaving with B's."""
    port = free_port()
    link = SharedLink(f"udpin:127.0.0.1:{port}", discovery_s=1.5)
    emu_ports, side_ports = (free_port(), free_port()), (free_port(), free_port())
    first = _emulator_one_link(side_ports[0], bind=emu_ports[0]).start()
    time.sleep(3.0)
    second = _emulator_one_link(side_ports[1], sysids=(2,), bind=emu_ports[1]).start()
    sides = [VehicleSide(b, t) for b, t in zip(side_ports, emu_ports, strict=True)]
    with Router(sides, 0, port):
        d = _discover(link, (1, 2))
    first.stop()
    second.stop()
    link.close()
    assert d.problem is not None, d.listing
    assert "system id 2 (vehicle B) is claimed by more than one autopilot" in d.problem
    assert "boot clock jumped back" in d.problem
    assert "addresses" not in d.problem  # one router: one address


def test_one_vehicle_silent_on_a_busy_link_holds(tmp_path):
    """B goes silent while A keeps the shared link busy: B's own telemetry ages, the hold
    comes within its timeout and both vehicles end in Hold."""
    case = case_of(STATIONARY, "thetaL-90")
    fl = fly_in_process(
        case, tmp_path, one_link=True, inject=at_time(1.5, lambda e: e.set_telemetry(1, False))
    )
    oc = fl.outcome
    assert oc.state == "ABORTED", oc.reason
    assert "B: telemetry" in oc.reason
    latency = oc.summary["safety"]["t_detect_s"] - fl.injected["t_s"]
    assert 0.0 <= latency <= 0.3 + 0.01 + 1e-6, latency
    for i in (0, 1):
        assert fl.emu.truth(i).mode == HOLD
    # A kept the shared link busy after B's last frame (lockstep: the world waits for B,
    # A repeats its latest state), and still B's silence was caught
    last_rx: dict[str, list[float]] = {"A": [], "B": []}
    for line in (tmp_path / "telemetry.jsonl").read_text().splitlines():
        rec = json.loads(line)
        last_rx[rec["vehicle"]].append(rec["t_rx"])
    b_last = max(last_rx["B"])
    a_after = [t for t in last_rx["A"] if t > b_last + 0.5]
    assert len(a_after) >= 5, (len(a_after), b_last)


def test_commands_reach_only_their_vehicle(tmp_path):
    """On one link B is not ready to arm: the arm command addressed to B is refused and the
    mission stops naming B, while A (its own command, its own heartbeat) armed."""
    case = case_of(STATIONARY, "thetaL-90")
    fl = fly_in_process(
        case, tmp_path, one_link=True, airborne=False,
        inject=at_time(0.0, lambda e: e.set_ready(1, False)),
    )  # fmt: skip
    oc = fl.outcome
    assert oc.state == "ABORTED"
    assert oc.reason.startswith("B: arming refused (temporarily rejected)"), oc.reason
    texts = [e["text"] for e in oc.summary["events"]]
    assert "both in OFFBOARD" in texts  # each confirmed from its own heartbeat
    assert fl.emu.truth(0).armed or fl.emu.truth(0).mode == HOLD  # A did arm (then held)
    assert not fl.emu.truth(1).armed


def test_router_command_line_refuses_bad_instances(capsys):
    assert router_main(["--px4", "12"]) == 2
    assert "instance: must be in [0, 9] (got 12)" in capsys.readouterr().err


def test_fault_relay_on_the_one_link(tmp_path):
    """One netem relay in front of the one link (as a radio would be): with jitter both
    ways the mission engages; a 3 s blackout of everything the vehicles send, from 1.5 s
    of engagement, ends in the hold within the telemetry timeout; the relay counted it."""
    imp = Impairments(delay_ms=3.0, jitter_ms=3.0)
    cfg = NetemConfig.symmetric(imp, seed=3, blackouts=(Blackout(1.5, 3.0, ("down",)),))
    case = case_of(STATIONARY, "thetaL-90")
    fl = fly_in_process(case, tmp_path, one_link=True, netem=cfg)
    oc = fl.outcome
    assert oc.state == "ABORTED", oc.reason
    assert "telemetry" in oc.reason, oc.reason
    assert oc.summary["safety"]["state"] == "GUIDANCE"
    assert 1.5 - 0.05 <= oc.summary["safety"]["t_detect_s"] <= 1.5 + 0.3 + 0.05, oc.summary
    assert fl.relay is not None
    c = fl.relay.counters()
    assert c["down"]["blackout"] > 0 and c["up"]["sent"] > 100, c
    for i in (0, 1):  # the hold went up the relay (only the down direction was dark)
        assert fl.emu.truth(i).mode == HOLD


def test_each_vehicle_its_own_key_on_one_link(tmp_path):
    """A and B sign with different keys on one connection, both require signing: the
    mission engages and holds as asked; each vehicle refused the other's frames."""
    ka, kb = os.urandom(32), os.urandom(32)
    case = case_of(STATIONARY, "thetaL-90")
    fl = fly_in_process(
        case, tmp_path, one_link=True, vehicle_keys=(ka, kb), bridge_keys=(ka, kb),
        require_signing=True, t_max_s=2.0,
    )  # fmt: skip
    oc = fl.outcome
    assert "time-out" in oc.reason, oc.reason  # flew 2 s of guidance, then the time-out
    sig = oc.summary["signing"]
    for name in ("A", "B"):
        assert sig[name]["accepted_signed"] > 100, sig
        assert sig[name]["refused_bad_signature"] == sig[name]["refused_unsigned"] == 0, sig
    for i in (0, 1):  # the emulated vehicle refused what was signed for the other one
        c = fl.emu.stats(i)["signing"]
        assert c["accepted_signed"] > 100 and c["refused_bad_signature"] > 100, c


def test_swapped_keys_on_one_link_are_refused_before_arming(tmp_path):
    ka, kb = os.urandom(32), os.urandom(32)
    case = case_of(STATIONARY, "thetaL-90")
    fl = fly_in_process(
        case, tmp_path, one_link=True, airborne=False, vehicle_keys=(ka, kb),
        bridge_keys=(kb, ka), require_signing=True, connect_timeout_s=3.0,
    )  # fmt: skip
    oc = fl.outcome
    assert oc.state == "ABORTED" and not oc.delivered
    assert "A" in oc.reason and "signing" in oc.reason, oc.reason
    for i in (0, 1):
        assert not fl.emu.truth(i).armed


def test_router_routes_by_target_system():
    """Frames from each autopilot reach the ground unchanged; a ground frame addressed to
    one system goes to that autopilot's link only, one without a target to every link."""
    from pymavlink.dialects.v20 import common as mav

    def sock() -> socket.socket:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        s.settimeout(1.0)
        return s

    aps, ground = [sock(), sock()], sock()
    sides = [VehicleSide(free_port(), ap.getsockname()[1]) for ap in aps]
    with Router(sides, 0, ground.getsockname()[1]) as r:
        for sysid, ap, side in zip((7, 8), aps, sides, strict=True):
            hb = mav.MAVLink(None, srcSystem=sysid, srcComponent=1).heartbeat_encode(2, 12, 0, 0, 3)
            frame = bytes(hb.pack(mav.MAVLink(None, srcSystem=sysid, srcComponent=1)))
            ap.sendto(frame, ("127.0.0.1", side.bind))
            got, _ = ground.recvfrom(65535)
            assert got == frame  # byte for byte
        enc = mav.MAVLink(None, srcSystem=245, srcComponent=191)
        cmd = bytes(enc.command_long_encode(8, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(enc))
        ground.sendto(cmd, ("127.0.0.1", r.listen_port))
        assert aps[1].recvfrom(65535)[0] == cmd
        aps[0].settimeout(0.3)
        with pytest.raises(TimeoutError):
            aps[0].recvfrom(65535)
        hb = bytes(enc.heartbeat_encode(18, 8, 0, 0, 0).pack(enc))
        ground.sendto(hb, ("127.0.0.1", r.listen_port))
        assert aps[0].recvfrom(65535)[0] == hb and aps[1].recvfrom(65535)[0] == hb
        assert r.counters()["systems"] == {"7": 0, "8": 1}
    for s in (*aps, ground):
        s.close()


def test_clock_offset_ignores_queueing_and_follows_drift():
    """The vehicle-clock offset is the least-delayed sample's: a sample that waited in a
    queue does not move it, a reboot resets it, a clock drifting slower is followed."""
    link = SharedLink(f"udpin:127.0.0.1:{free_port()}").vehicle("A", 1)
    link._track_clock(1000, 10.0 + 0.002)  # 2 ms in flight
    link._track_clock(1050, 10.05 + 0.040)  # 40 ms in a queue
    assert 9.002 <= link.clock_offset_s <= 9.002 + CLOCK_LEAK * 0.088 + 1e-9  # leak only
    link._track_clock(1100, 10.10 + 0.001)  # a faster one lowers it
    assert link.clock_offset_s == pytest.approx(9.001, abs=1e-9)
    for k in range(1, 101):  # the vehicle's clock runs 2.4 % slow (PX4 SIH) for 100 s
        link._track_clock(1100 + round(k * 1000 * 0.976), 10.10 + 0.001 + k)
    assert link.clock_offset_s == pytest.approx(9.001 + 2.4, abs=2e-3)
    link._track_clock(5, 200.0)  # rebooted: its clock starts again
    assert link.clock_offset_s == pytest.approx(200.0 - 0.005, abs=1e-9)
    link.close()
