"""Two real PX4 vehicles behind our router (sim_autopilot.router), flown through one UDP
connection: discovery finds both system ids, each vehicle's telemetry reaches its own link,
both switch to OFFBOARD, arm and take off through the one link, and the mission's hold is
commanded and confirmed by each vehicle's own heartbeat (SIH ground truth: both airborne).
Once with PX4's default streams and 100 Hz setpoints, once with the radio setting (20 Hz
setpoints and LOCAL_POSITION_NED, every unused stream off): the guidance phase's traffic
on the one link is measured (printed), and the radio setting must fit 57,600 baud.
"""

from __future__ import annotations

import json
import socket
import threading
import time

import numpy as np
import pytest

from bridge.links import SharedLink, TrafficSnapshot
from bridge.platform import PlatformFeed
from bridge.service import Mission, MissionConfig
from guidance.scenarios import load_scenario
from mavwire.zenoh_session import open_session
from sim_autopilot.platform_sim import PlatformPublisher, Profile
from sim_autopilot.router import Router, px4_sitl
from tandem_cli.procs import free_port

HOLD_MAIN = 4  # PX4 AUTO main mode (Hold is AUTO.LOITER)
RADIO_BYTES_PER_S = 5760.0  # 57,600 baud, 8N1
PX4_DEFAULT_LPN_HZ = 30.0  # LOCAL_POSITION_NED on PX4's offboard link until asked for more


@pytest.mark.parametrize(("streams", "setpoint_rate"), [("all", None), ("minimal", 20.0)])
def test_two_px4_through_one_link(
    px4_factory, px4_instances, tmp_path, streams, setpoint_rate
) -> None:
    sitl = px4_factory([(0.0, 0.0), (0.0, 2.0)], params={"COM_OBL_RC_ACT": 5})
    sysids = tuple(n + 1 for n in px4_instances)  # PX4 instance N is MAV_SYS_ID N + 1
    case = load_scenario("scenarios/px4-stationary.toml").case("thetaL-90")
    ground, zp = free_port(), free_port(socket.SOCK_STREAM)
    shared = SharedLink(f"udpin:127.0.0.1:{ground}")
    links = (shared.vehicle("A", sysids[0]), shared.vehicle("B", sysids[1]))
    bridge_session = open_session([f"tcp/127.0.0.1:{zp}"], [])
    pub_session = open_session([], [f"tcp/127.0.0.1:{zp}"])
    pub = PlatformPublisher(pub_session, Profile.from_case(case), "tandem/platform/state", 50.0)
    threading.Thread(target=pub.run_realtime, daemon=True).start()
    feed = PlatformFeed(bridge_session)
    cfg = MissionConfig(
        case=case, lockstep=False, end="hold", altitude_m=4.0, t_max_s=4.0,
        rehearsal="off",  # 4 s of guidance, held: a mission the rehearsal would refuse
        set_failsafe_hold=True, connect_timeout_s=20.0, streams=streams,
        setpoint_rate_hz=setpoint_rate,
    )  # fmt: skip
    marks: dict[str, TrafficSnapshot] = {}

    t_streams: list[float] = []  # when the streams were set (the t_rx clock)

    def log(line: str) -> None:
        print(line)
        if "-> TAKEOFF" in line or "-> GUIDANCE" in line:
            marks["start"] = shared.traffic.snapshot()  # streams set, setpoints flowing
            t_streams[:] = [time.monotonic()]
        elif "-> HOLD" in line:
            marks.setdefault("end", shared.traffic.snapshot())

    router = Router([px4_sitl(n) for n in px4_instances], 0, ground).start()
    try:
        oc = Mission(cfg, *links, feed, tmp_path, None, None, log=log).run()
        truth = [sitl.truth.latest(i) for i in (0, 1)]
        for link in links:
            link.on_message = None  # the mission's logs are closed
        t_end = time.monotonic() + 1.0  # the hold settles; the modes PX4 itself reports
        while time.monotonic() < t_end:
            shared.poll()
            time.sleep(0.02)
        modes = [link.mode for link in links]
    finally:
        router_counts = router.counters()
        router.stop()
        pub.stop()
        feed.close()
        pub_session.close()
        bridge_session.close()
        shared.close()
    s = oc.summary
    texts = [e["text"] for e in s["events"]]
    # discovery listed both ids, each an autopilot on component 1, nobody else
    listing = next(t for t in texts if t.startswith("one link"))
    for sid in sysids:
        assert f"system {sid} component 1 (PX4" in listing, listing
    assert f"A: system {sysids[0]}," in " ".join(texts) and f"B: system {sysids[1]}," in " ".join(
        texts
    )
    # the router saw each PX4 on its own side and sent targeted frames to one side only
    systems = router_counts["systems"]  # (PX4 also forwards its GCS link's other systems)
    assert systems[str(sysids[0])] == 0 and systems[str(sysids[1])] == 1, router_counts
    assert int(router_counts["up_frames"].get("0", 0)) > 100, router_counts
    assert int(router_counts["up_frames"].get("1", 0)) > 100, router_counts
    # each vehicle's telemetry went to its own link: two boot clocks, two positions 2 m apart
    last: dict[str, dict] = {}
    boot_ms: dict[str, list[int]] = {"A": [], "B": []}  # LOCAL_POSITION_NED since the streams
    for line in (tmp_path / "telemetry.jsonl").read_text().splitlines():
        rec = json.loads(line)
        if rec["mavpackettype"] == "LOCAL_POSITION_NED":
            last[rec["vehicle"]] = rec
            if rec["t_rx"] >= t_streams[0]:
                boot_ms[rec["vehicle"]].append(int(rec["time_boot_ms"]))
    assert set(last) == {"A", "B"}
    # through the one link: both OFFBOARD, both armed, both climbed to the mission height
    assert "both in OFFBOARD" in texts, texts
    assert any(t.startswith("ARM -> TAKEOFF") and "both armed" in t for t in texts), texts
    for t in truth:  # SIH ground truth, not the vehicles' own estimates: both airborne
        assert t is not None and -t.ned[2] > 1.0, t
    # the mission ended in a commanded hold, confirmed by each vehicle's own heartbeat
    assert oc.state in ("ABORTED", "HOLD"), oc.reason
    assert s["safety"]["hold_confirmed"] == {"A": True, "B": True}, s["safety"]
    for m in modes:
        assert m is not None and m[0] == HOLD_MAIN, modes
    traffic = marks["start"].rates_to(marks["end"])  # the guidance phase (take-off: stretched)
    got = {k: round(v["bytes_per_s"]) for k, v in traffic["received"]["by_type"].items()}
    sent = {k: round(v["bytes_per_s"]) for k, v in traffic["sent"]["by_type"].items()}
    total = traffic["total_bytes_per_s"]
    print(
        f"one-link PX4 traffic, streams {streams}, setpoints {setpoint_rate or 100} Hz "
        f"[bytes/s over {traffic['seconds']:.1f} s]: total {total:.0f} "
        f"({100 * total / RADIO_BYTES_PER_S:.0f} % of 57,600 baud); received {got}; sent {sent}"
    )
    spt = traffic["sent"]["by_type"]["SET_POSITION_TARGET_LOCAL_NED"]["frames_per_s"]
    rate = setpoint_rate or cfg.rate_hz
    # PX4 streams what was asked, per vehicle, on its own clock (the mean interval of
    # time_boot_ms, the longest 5 % left out: a loaded machine's stall of a few hundred ms,
    # which also ended one CI run's guidance on a stale state, does not count; PX4 sends on
    # a 4 ms tick, 8 and 12 ms for 100 Hz): at 20 Hz within 20 %; at 100 Hz well above
    # PX4's default 30 Hz (the request took effect) and never above it
    low = 0.8 * rate if setpoint_rate else 1.5 * PX4_DEFAULT_LPN_HZ
    for name, stamps in boot_ms.items():
        assert len(stamps) > 10, (name, len(stamps))
        gaps = np.sort(np.diff(stamps))
        lpn = 1000.0 / float(np.mean(gaps[: max(1, int(0.95 * gaps.size))]))
        assert low < lpn < 1.2 * rate, (name, lpn)
    # the bridge keeps 2 x 20 Hz on any machine; 2 x 100 Hz only when it gets the CPU
    assert (1.6 * rate < spt < 2.2 * rate) if setpoint_rate else spt > 0.2 * rate, spt
    if streams == "minimal":
        assert total < 0.9 * RADIO_BYTES_PER_S, traffic


def test_px4_mission_delivers_through_one_link(px4_factory, px4_instances, tmp_path) -> None:
    """The delivering PX4 mission (px4-stationary thetaL-90, `tandem fly`, judged on SIH's
    ground truth) flown through the router's one port, judged as test_px4_missions judges
    it: delivered within issue 11's targets, the gate's refusal and a hold in the air, or
    a soft touchdown off the deck's centre the mission reports as not delivered; the true
    link within its bounds either way."""
    from missions import fly_case, judge, place_case
    from test_px4_missions import STATIONARY, _check_delivered

    c = load_scenario(STATIONARY).case("thetaL-90")
    sitl = px4_factory(place_case(c))
    ground = free_port()
    ids = [str(n + 1) for n in px4_instances]
    with Router([px4_sitl(n) for n in px4_instances], 0, ground) as router:
        f = fly_case(
            sitl, STATIONARY, "thetaL-90", tmp_path / "run",
            link_args=("--link", f"udpin:127.0.0.1:{ground}", "--a-sysid", ids[0],
                       "--b-sysid", ids[1]),
        )  # fmt: skip
        counts = router.counters()
    fig = judge(f)
    print("one link:", json.dumps(fig))
    assert counts["systems"][ids[0]] == 0 and counts["systems"][ids[1]] == 1, counts
    assert f.outcome.summary["links"]["A"]["one_link"], f.outcome.summary["links"]
    _check_delivered(f, fig)
