"""How a mission is flown (`MissionConfig`): rates, altitudes, timeouts, tolerances, modes.

The scenario's `Case` says what is flown; this says how. Checked on construction: a bad
value raises ValueError naming the field and the rule, before anything connects.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from bridge import setpoints as sp
from bridge.platform import FeedRules
from guidance.gate import GateLimits
from guidance.scenarios import Case

ANGLE_TOL_DEG = 1.0  # landing-angle and link errors under 1 deg (docs/simulation.md)
TRIGGERS = ("telemetry", "tick")
POSITION_LOOPS = ("autopilot", "bridge")


@dataclass(frozen=True)
class MissionConfig:
    """How a mission is flown (the scenario's Case says what is flown)."""

    case: Case
    setpoint_mode: str = "track"
    rate_hz: float = 100.0
    altitude_m: float = 10.0  # mission height above the common origin
    climb_mps: float = 1.5
    descent_mps: float = 1.0
    end: str = "land"  # "land" | "hold"
    lockstep: bool = False
    engage_airborne: bool = False  # PIL: vehicles start airborne in OFFBOARD, engage at once
    telemetry_timeout_s: float = 0.3
    platform_timeout_s: float = 0.3
    platform_period_s: float = 0.02
    # feed rules (bridge.platform.FeedRules): implausible platform messages are dropped
    platform_max_speed_mps: float = 40.0
    platform_max_accel_mps2: float = 20.0
    platform_future_tolerance_s: float = 0.2
    link_tolerance_m: float = 0.5
    geofence_m: float = 1000.0
    ceiling_m: float = 120.0
    r_terminal_m: float | None = None  # default: the scenario's landing radius
    los_terminal_deg: float = 0.5
    # the gate's landing- and link-angle tolerance (docs/simulation.md: 1 deg; real vehicles
    # with GNSS noise are judged at 2 deg, docs/formation.md)
    gate_angle_deg: float = ANGLE_TOL_DEG
    # a stationary approach judged over its final stretch on GNSS estimates
    # (guidance.gate.ApproachWindow): its landing-angle and LOS tolerance; None: the above
    approach_tol_deg: float | None = None
    connect_timeout_s: float = 10.0
    reanchor_m: float = 3.0
    # track mode: the guidance closes its loop on the formation reference ("reference":
    # a trajectory generator PX4 tracks) or on the measured UAVs ("measured")
    track_feedback: str = "reference"
    # track mode: where each vehicle's horizontal position loop closes: "autopilot" (sent
    # position + velocity + acceleration) or "bridge" (sent velocity + acceleration, the
    # loop closed on the predicted states at `position_kp`: guidance.position_loop; for a
    # radio link whose delay varies)
    position_loop: str = "autopilot"
    position_kp: float = 0.95
    # over a moving platform: integral gain of the terminal tracking law [1/s^2]
    # (guidance.reference.TerminalIntegral; 0: the PD law alone)
    terminal_ki: float = 0.0
    set_failsafe_hold: bool = False
    check_params: bool = True
    # telemetry streams asked for: "all" (the vehicles' defaults, plus what the mission
    # needs) or "minimal" (only what it needs: a telemetry radio, bridge.links.STREAMS)
    streams: str = "all"
    # setpoints (and LOCAL_POSITION_NED) per second per vehicle when below the guidance
    # rate (a telemetry radio); None: one per cycle. In lockstep the radio is emulated (the
    # world steps on a setpoint): the held pair is re-sent each step, a new one every
    # 1/rate s, and the measured states move on at the same rate.
    setpoint_rate_hz: float | None = None
    # track mode: formation keeping (reference closed on the measured formation, link
    # feedback, drag feed-forward: guidance.keeper); "off" = the open trajectory
    # generator; "auto": on unless the vehicles are the project's emulator (exact estimates;
    # with its rigid payload the link feedback would only add internal force)
    keeper: str = "auto"
    # share of the vehicles' lateral acceleration the mission may plan with
    # (guidance.envelope.fit_limits); missions beyond it are derated
    envelope_margin: float = 0.7
    # correct each vehicle's local estimate by its raw GNSS fix (guidance.gnss); "auto": on
    # unless the vehicle is the project's emulator (it answers SIM_KDV; its estimate is its
    # state). The fix's delay behind its stamp: 0 for PX4 SIH, ~EKF2_GPS_DELAY for a receiver
    gnss_correction: str = "auto"
    gnss_delay_s: float = 0.0
    # correct each vehicle's vertical estimate by its barometer (guidance.baro), calibrated
    # on the ground before the arming; "auto" as gnss_correction
    baro_correction: str = "auto"
    # fly the mission first in the reference simulator at the vehicles' limits and refuse
    # it before the arming unless it delivers well within its time-out (guidance.rehearsal);
    # "auto": on unless the vehicles are the project's emulator (that flight is itself one)
    rehearsal: str = "auto"
    # real time: a cycle starts when the newest positions of both vehicles have arrived
    # ("telemetry"; rate-capped at twice rate_hz, the tick 1.5 periods late as fallback) or
    # on the clock's tick ("tick"); lockstep and a lowered setpoint rate always tick
    trigger: str = "telemetry"
    t_max_s: float | None = None
    # the terminal gate (guidance.gate): descent only while every check holds; a failed
    # check -> go around (climb to altitude_m over the platform) and retry; after
    # max_attempts or gate_budget_s a commanded hold away from the deck
    max_attempts: int = 3
    gate_budget_s: float = 45.0
    gate_r_m: float = 0.1  # range under which a descent may start (the touchdown range tolerance)
    gate_abort_r_m: float = 0.25  # range beyond which a descent is abandoned
    gate_fresh_s: float = 0.2  # every state younger than this during the descent
    # latency compensation (guidance.latency): TIMESYNC every timesync_period_s, each
    # state predicted to the moment the setpoint acts; beyond max_horizon_s: stale, hold
    latency_compensation: bool = True
    timesync_period_s: float = 0.5  # a 16-answer window: 8 s of the clocks' drift
    # the TIMESYNC answers the clock relation is fitted over (guidance.latency.ClockSync):
    # over a link with jitter each answer's offset is off by half the difference of its two
    # delays, so more answers (a shorter period, a longer window) give a finer clock
    timesync_window: int = 16
    max_horizon_s: float = 0.4

    def __post_init__(self) -> None:
        if self.setpoint_mode not in sp.MODES:
            raise ValueError(
                f"setpoint_mode: must be one of {sp.MODES} (got {self.setpoint_mode!r})"
            )
        if self.track_feedback not in ("reference", "measured"):
            raise ValueError(
                f"track_feedback: must be 'reference' or 'measured' (got {self.track_feedback!r})"
            )
        if self.position_loop not in POSITION_LOOPS:
            raise ValueError(
                f"position_loop: must be one of {POSITION_LOOPS} (got {self.position_loop!r})"
            )
        kp = self.position_kp
        if not (math.isfinite(kp) and 0.0 < kp <= 5.0):
            raise ValueError(f"position_kp: must be in (0, 5] 1/s (got {kp!r})")
        if not (isinstance(self.timesync_window, int) and 1 <= self.timesync_window <= 10_000):
            raise ValueError(
                f"timesync_window: must be an integer in [1, 10000] (got {self.timesync_window!r})"
            )
        tk = self.terminal_ki
        if not (math.isfinite(tk) and 0.0 <= tk < 2.0):
            raise ValueError(f"terminal_ki: must be in [0, 2) 1/s^2 (got {tk!r})")
        spr = self.setpoint_rate_hz
        if spr is not None and not (math.isfinite(spr) and 2.0 < spr <= self.rate_hz):
            raise ValueError(
                f"setpoint_rate_hz: must be above 2 Hz (PX4's offboard minimum) and at "
                f"most rate_hz = {self.rate_hz:g} (got {spr!r})"
            )
        if self.trigger not in TRIGGERS:
            raise ValueError(f"trigger: must be one of {TRIGGERS} (got {self.trigger!r})")
        if self.streams not in ("all", "minimal"):
            raise ValueError(f"streams: must be 'all' or 'minimal' (got {self.streams!r})")
        for name in ("keeper", "gnss_correction", "baro_correction", "rehearsal"):
            v = getattr(self, name)
            if v not in ("auto", "on", "off"):
                raise ValueError(f"{name}: must be 'auto', 'on' or 'off' (got {v!r})")
        m = self.envelope_margin
        if not (math.isfinite(m) and 0.0 < m <= 1.0):
            raise ValueError(f"envelope_margin: must be in (0, 1] (got {m!r})")
        g = self.gnss_delay_s
        if not (math.isfinite(g) and 0.0 <= g <= 1.0):
            raise ValueError(f"gnss_delay_s: must be in [0, 1] s (got {g!r})")
        if self.end not in ("land", "hold"):
            raise ValueError(f"end: must be 'land' or 'hold' (got {self.end!r})")
        for name in (
            "rate_hz",
            "altitude_m",
            "climb_mps",
            "descent_mps",
            "telemetry_timeout_s",
            "platform_timeout_s",
            "platform_max_speed_mps",
            "platform_max_accel_mps2",
            "link_tolerance_m",
            "los_terminal_deg",
            "gate_angle_deg",
            "geofence_m",
            "ceiling_m",
            "gate_budget_s",
            "gate_r_m",
            "gate_abort_r_m",
            "gate_fresh_s",
            "timesync_period_s",
            "max_horizon_s",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name}: must be finite and > 0 (got {v!r})")
        v = self.platform_future_tolerance_s
        if not (math.isfinite(v) and v >= 0.0):
            raise ValueError(f"platform_future_tolerance_s: must be finite and >= 0 (got {v!r})")
        for name in ("r_terminal_m", "approach_tol_deg"):
            r = getattr(self, name)
            if r is not None and not (math.isfinite(r) and r > 0.0):
                raise ValueError(f"{name}: must be finite and > 0 (got {r!r})")
        if self.altitude_m >= self.ceiling_m:
            raise ValueError(f"altitude_m: must be below ceiling_m ({self.ceiling_m})")
        if isinstance(self.max_attempts, bool) or not (
            isinstance(self.max_attempts, int) and self.max_attempts >= 1
        ):
            raise ValueError(f"max_attempts: must be an integer >= 1 (got {self.max_attempts!r})")
        if self.gate_abort_r_m < self.gate_r_m:
            raise ValueError(
                f"gate_abort_r_m: must be >= gate_r_m ({self.gate_r_m}) (got {self.gate_abort_r_m})"
            )

    @property
    def dt(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def telemetry_rate_hz(self) -> float:
        """LOCAL_POSITION_NED asked per vehicle: one per setpoint."""
        return self.setpoint_rate_hz or self.rate_hz

    @property
    def feed_rules(self) -> FeedRules:
        return FeedRules(
            self.platform_max_speed_mps,
            self.platform_max_accel_mps2,
            self.platform_future_tolerance_s,
        )

    @property
    def gate_limits(self) -> GateLimits:
        return GateLimits(
            soft_speed=self.case.sim.soft_speed,
            r_gate=self.gate_r_m,
            r_abort=self.gate_abort_r_m,
            angle_tol_deg=self.gate_angle_deg,
            link_tol_deg=self.gate_angle_deg,
            los_tol_deg=self.los_terminal_deg,
            fresh_s=self.gate_fresh_s,
            # the descent's hysteresis scales with the tolerance (2 and 5 deg at the
            # reference 1 deg): at 2 deg (real vehicles) an abort at 2 deg had none
            angle_abort_deg=max(2.0, 2.0 * self.gate_angle_deg),
            link_abort_deg=max(5.0, 2.5 * self.gate_angle_deg),
        )

    def approach_limits(self, window: bool) -> tuple[float, float, GateLimits]:
        """(landing-angle, LOS tolerance, gate limits) for a stationary approach: judged
        over its final stretch (`window`) with `approach_tol_deg` where set."""
        lim = self.gate_limits
        if not window or self.approach_tol_deg is None:
            return self.gate_angle_deg, self.los_terminal_deg, lim
        tol = self.approach_tol_deg
        lim = replace(
            lim,
            angle_tol_deg=tol,
            los_tol_deg=tol,
            angle_abort_deg=max(lim.angle_abort_deg, tol),
        )
        return tol, tol, lim

    @property
    def r_terminal(self) -> float:
        return self.case.sim.r_land if self.r_terminal_m is None else self.r_terminal_m
