"""sim_autopilot: a PX4-compatible MAVLink autopilot emulator for vehicles sharing a payload.

One process hosts N emulated PX4 vehicles (default 2) in one world. Vehicle i has system
id i+1, component 1, binds UDP 127.0.0.1:14580+i and sends to 127.0.0.1:14540+i and to
the last address that sent it a valid frame, like PX4 SITL instance i. MAVSDK and
pymavlink fly it as they fly PX4 (see docs/px4-mavlink.md for the behaviour reproduced).

Command line: ``tandem emulate [--scenario FILE --case NAME] [--airborne] [--lockstep]
[--coupling none|rigid] [--response ideal|lag|px4] ...`` or ``python -m sim_autopilot``;
it prints ``READY {"ports": [...], ...}`` once bound and ``DONE {...}`` (steps, CPU) on exit.

Python API
----------
    from sim_autopilot import Emulator, EmulatorConfig, VehicleConfig

    cfg = EmulatorConfig(
        vehicles=(VehicleConfig(bind_port=0, target_port=14540),
                  VehicleConfig(start_ned=(0, 2, 0), bind_port=0, target_port=14541)),
        coupling="rigid", lockstep=True)
    with Emulator(cfg) as emu:          # or emu = Emulator(cfg).start(); ...; emu.stop()
        emu.ports                       # bound UDP ports, one per vehicle
        emu.truth(0)                    # VehicleTruth: world/local position, mode, armed, ...
        emu.link_force()                # axial link force [N], tension positive
        emu.set_param(0, "COM_OBL_RC_ACT", 5)

`sim_autopilot.scenario.config_from_case(case, base)` places two vehicles where a
guidance scenario case starts them (vehicle 0 = UAV A, vehicle 1 = UAV B).

Fault injection (thread-safe, take effect at the next step):
    emu.set_telemetry(i, False)             # vehicle i goes silent (sends nothing)
    emu.set_commands(i, False)              # vehicle i ignores everything it receives
    emu.set_position_drift(i, (vn, ve, vd)) # its position estimate drifts [m/s]
    emu.set_velocity_bias(i, (vn, ve, vd))  # its velocity estimate reads this much off [m/s]
    emu.set_px4_land_detector(i)            # ground contact (and a disarm) only under a
                                            # descent setpoint >= 0.9 MPC_LAND_SPEED, as PX4
    emu.set_disturbance(i, (an, ae, ad))    # external acceleration on it [m/s^2]
    emu.set_ready(i, False)                 # pre-arm checks fail: ARM refused unless forced

Receive-path hooks (fuzzing, tests): ``emu.inject(i, datagram)`` hands one datagram to
vehicle i's receive path now; ``emu.state_digest(i)`` is a comparable string of everything
a frame could change on it; ``with emu.paused():`` keeps the world still around both.

MAVLink 2 signing (`mavwire.signing`, PX4's MAV_SIGN_CFG semantics):
    key = load_key("tandem.key")            # 32 raw bytes or 64 hex chars, mode 0600
    EmulatorConfig(..., signing_key=key, require_signing=True)  # --signing-key/--require-signing
With a key every vehicle signs all it sends. With require_signing a frame without a valid,
fresh signature is dropped silently (no ACK, no state change) unless PX4 takes its id
unsigned (RADIO_STATUS, ADSB_VEHICLE, COLLISION); emu.stats(i)["signing"] counts them.

A moving deck: ``Emulator(cfg, deck=Deck())`` with ``sim_autopilot.deck_feed.subscribe_deck``
(``--deck-listen ENDPOINT`` on the command line) carries a vehicle standing within the
deck's footprint with the platform, from the platform's own Zenoh messages; without one
the ground stands still everywhere, as PX4 SIH's.

Vehicle start: on the ground, disarmed, in Hold (AUTO.LOITER), or with ``airborne`` armed in
OFFBOARD holding the start velocity and altitude as if a client had been streaming
setpoints (without a client the offboard-loss failsafe follows after COM_OF_LOSS_T).

Real time (the default)
-----------------------
Step k happens at wall time t0 + k dt. The sockets are read once per step, just before
it, like a flight controller's fixed-rate loop: what arrived since the last step is
handled and stamped with the step's time, then the world steps. A datagram does not wake
the emulator between steps, so a client on the same host is not preempted in its
``sendto`` by the emulator's parsing (docs/performance.md, "The real-time cycle"). A reply
comes at most one step after its request; PX4's second DO_SET_MODE answer comes at the
first step at least 8 ms after the first answer (as PX4 v1.16's, ~8 ms apart).

Lockstep handshake (``lockstep=True`` / ``--lockstep``)
-------------------------------------------------------
Sim time advances only in steps of dt (default 10 ms); ``time_boot_ms`` of every message
is sim time. After every step each vehicle publishes LOCAL_POSITION_NED (every step, in
addition to the other streams on their sim-time schedule), stamped T = time_boot_ms.

1. A vehicle is a *participant* when it is in OFFBOARD, or has received a valid
   SET_POSITION_TARGET_LOCAL_NED within COM_OF_LOSS_T (a client is streaming to it), or
   — at start-up only — has not yet received any setpoint.
2. A participant is *released* when it receives a valid SET_POSITION_TARGET_LOCAL_NED
   whose ``time_boot_ms`` >= the T of the last LOCAL_POSITION_NED it published. A client
   therefore echoes the T of the state it computed from.
3. The world takes one step as soon as every participant is released, then publishes the
   new states (T + dt) and waits again. With no participant it steps at real-time pace.
4. If participants stay unreleased for ``lockstep_timeout_s`` (default 0.25 s wall) the
   world steps anyway and keeps real-time pace until a step is released normally again,
   so a dead client cannot deadlock it (the offboard-loss failsafe then runs as usual).
   While waiting, the last LOCAL_POSITION_NED is repeated every 0.1 s with the same T (a
   lost datagram cannot stall the loop; treat a repeated T as a repeat).

A client loop: wait for LOCAL_POSITION_NED of every vehicle with the same T; send any
commands (mode changes, arming) first, then one setpoint per vehicle stamped T. Messages
sent before the releasing setpoint are handled before the step, so the run is a function
of the client's decisions only: the same seeded scenario gives bit-identical telemetry
(with a deck, while a vehicle stands on a deck that accelerates, to within the deck's
extrapolation between two platform messages, well under a micrometre).
At start-up the world waits (up to the timeout) for the first setpoint of every vehicle.
"""

from mavwire.signing import LinkSigning, SigningPolicy, load_key
from sim_autopilot.config import EmulatorConfig, VehicleConfig
from sim_autopilot.emulator import Emulator, VehicleTruth
from sim_autopilot.geo import DEFAULT_ORIGIN, Origin

__all__ = [
    "DEFAULT_ORIGIN",
    "Emulator",
    "EmulatorConfig",
    "LinkSigning",
    "Origin",
    "SigningPolicy",
    "VehicleConfig",
    "VehicleTruth",
    "load_key",
]
