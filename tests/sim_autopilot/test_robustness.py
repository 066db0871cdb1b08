"""1e4 random and mutated frames into a running emulator: nothing escapes, nothing changes,
telemetry keeps flowing."""

from __future__ import annotations

import math
import random
import time

from pymavlink.dialects.v20 import common as mavlink
from sim_helpers import two_vehicles

M = mavlink
BAD = (math.nan, math.inf, -math.inf, 1e30, -1e30)


def _packer():
    return mavlink.MAVLink(None, srcSystem=245, srcComponent=190)


def valid_frames(mav, sysid):
    """Well-formed frames that would change the vehicle's state if they were accepted."""
    return [
        mav.command_long_encode(
            sysid, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 21196, 0, 0, 0, 0, 0
        ),
        mav.command_long_encode(sysid, 1, M.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0),
        mav.set_position_target_local_ned_encode(
            0, sysid, 1, 1, 0x0DF8, 1, 2, -3, 0, 0, 0, 0, 0, 0, 0, 0
        ),
        mav.param_set_encode(sysid, 1, b"MPC_XY_VEL_MAX", 7.0, 9),
        mav.command_long_encode(
            sysid, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 32, 1e6, 0, 0, 0, 0, 0
        ),
        mav.set_mode_encode(sysid, 1, 0x06040000 | 1),
    ]


def absurd_frames(mav, sysid, rng):
    """Well-formed frames addressed to the vehicle whose values are invalid."""
    b = rng.choice(BAD)
    return [
        mav.set_position_target_local_ned_encode(
            0,
            sysid,
            1,
            rng.choice((1, 8)),
            rng.choice((0, 0x0DF8, 0x0DC7, 0x0C3F, 2048, 2363)),
            b,
            b,
            b,
            b,
            b,
            b,
            b,
            b,
            b,
            0,
            0,
        ),
        mav.set_position_target_local_ned_encode(
            0, sysid, 1, rng.randrange(9, 256), 0x0DC7, 0, 0, 0, 1, 1, 0, 0, 0, 0, 0, 0
        ),
        mav.command_long_encode(
            sysid,
            1,
            M.MAV_CMD_COMPONENT_ARM_DISARM,
            0,
            rng.choice((*BAD, 0.5, 7.0)),
            0,
            0,
            0,
            0,
            0,
            0,
        ),
        mav.command_long_encode(
            sysid, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, rng.choice((*BAD, 99.0, 393216.0)), 0, 0, 0, 0, 0
        ),
        mav.command_long_encode(
            sysid, 1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, rng.choice(BAD[1:])
        ),
        mav.command_long_encode(
            sysid,
            1,
            M.MAV_CMD_SET_MESSAGE_INTERVAL,
            0,
            rng.choice((*BAD, 32.0)),
            rng.choice((*BAD, -5.0)),
            0,
            0,
            0,
            0,
            0,
        ),
        mav.command_long_encode(sysid, 1, M.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, 0, b, b, b),
        mav.param_set_encode(sysid, 1, b"MPC_XY_VEL_MAX", rng.choice((*BAD, -1.0, 1e4)), 9),
        mav.param_set_encode(sysid, 1, b"COM_OBL_RC_ACT", rng.choice((*BAD, 3.5)), 9),
        mav.set_mode_encode(sysid, 1, (rng.choice((0, 8, 9, 200)) << 16) | 1),
    ]


def fuzz_datagrams(sysid, n, seed):
    rng = random.Random(seed)
    mav = _packer()
    out = []
    for _ in range(n):
        kind = rng.randrange(6)
        if kind == 0:
            out.append(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300))))
            continue
        if kind == 4:
            msg = rng.choice(absurd_frames(mav, sysid, rng))
            out.append(msg.pack(mav, force_mavlink1=rng.random() < 0.2))
            continue
        if kind == 5:  # well-formed but for someone else
            wrong = rng.choice([s for s in (0, 3, 7, 200) if s != sysid] + [99])
            msg = rng.choice(valid_frames(mav, wrong if wrong else 77))
            out.append(msg.pack(mav))
            continue
        frame = bytearray(rng.choice(valid_frames(mav, sysid)).pack(mav))
        if kind == 1:  # truncated
            out.append(bytes(frame[: rng.randrange(1, len(frame))]))
        elif kind == 2:  # 1-3 distinct bit flips: CRC-16 detects them all
            for bit in rng.sample(range(8 * len(frame)), rng.randrange(1, 4)):
                frame[bit // 8] ^= 1 << (bit % 8)
            out.append(bytes(frame))
        else:  # CRC bytes damaged, or garbage appended to a damaged frame
            frame[-1] ^= 0xFF
            out.append(bytes(frame) + bytes(rng.randrange(256) for _ in range(rng.randrange(5))))
    return out


def snapshot(emu, i):
    node, ep = emu.nodes[i], emu.endpoints[i]
    c = node.commander
    return (
        c.armed,
        c.mode,
        c.failsafe,
        c.setpoint,
        tuple(c.home),
        node.home_global,
        tuple(sorted(node.params.snapshot().items())),
        tuple(sorted(ep.interval_us.items())),
    )


def test_random_and_mutated_frames(emu_factory):
    emu, c = emu_factory(vehicles=two_vehicles())
    time.sleep(0.1)
    before = [snapshot(emu, i) for i in range(2)]
    pos0 = [emu.truth(i).pos_world for i in range(2)]
    frames = [(i, f) for i in range(2) for f in fuzz_datagrams(i + 1, 5000, seed=11 + i)]
    random.Random(5).shuffle(frames)
    c.clear()
    t0 = time.monotonic()
    for k, (i, data) in enumerate(frames):
        c.dest = ("127.0.0.1", emu.ports[i])
        c.raw(data)
        if k % 100 == 99:
            time.sleep(0.01)  # stay below the socket buffer: every frame is handled
    time.sleep(0.2)
    wall = time.monotonic() - t0
    assert not emu.errors, emu.errors[0]
    assert emu.running
    assert [snapshot(emu, i) for i in range(2)] == before
    assert [emu.truth(i).pos_world for i in range(2)] == pos0
    stats = [emu.stats(i) for i in range(2)]
    assert sum(s["received"] + s["rejected"] for s in stats) > 9000  # frames did arrive
    assert sum(sum(s["setpoints_rejected"].values()) for s in stats) > 250
    # Telemetry kept flowing throughout.
    for sysid in (1, 2):
        assert c.count("LOCAL_POSITION_NED", sysid) >= 0.5 * 50 * wall
        assert c.count("HEARTBEAT", sysid) >= int(wall) - 1
    # ... and the vehicles still answer a valid command.
    assert c.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
    assert c.command(2, M.MAV_CMD_REQUEST_MESSAGE, 148).result == 0
