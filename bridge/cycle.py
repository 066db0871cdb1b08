"""One guidance cycle, pure: measured states in, both UAVs' setpoints and the records out.

No sockets, no clocks, no files: `GuidanceCycle` takes the measured states of A, B and the
platform in the common NED frame (`Measured`, plain arrays) and returns the two
SET_POSITION_TARGET_LOCAL_NED setpoints (`bridge.setpoints`), the series row and what the
recorder draws. The mission (`bridge.service`) only gathers the states and sends.

Loop closure in track mode with `track_feedback = "reference"`: the guidance closes its
loop on the formation reference the autopilots track (`guidance.reference`), anchored
again at the measured UAVs when the larger tracking error exceeds `reanchor_m`; with
"measured" (or in accel mode) on the measured UAVs. The last word on limits before a
setpoint is built: no UAV beyond a_max, U and the link inside their envelope (`command`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import cached_property
from typing import Any, NamedTuple

import numpy as np

from bridge import setpoints as sp
from bridge.frames import CommonFrame, Geodetic, ned_to_paper
from bridge.links import Setpoint
from bridge.mission_config import MissionConfig
from guidance.controller import Decision, Guidance
from guidance.engagement import relative_state, wrap
from guidance.formation import agent_state, link_angle, link_length, link_rate
from guidance.keeper import FormationKeeper
from guidance.position_loop import velocity_setpoint
from guidance.reference import FormationReference, TerminalIntegral

# series columns taken from the guidance's Decision as they are
DECISION_COLUMNS = (
    "r", "theta", "r_dot", "theta_dot", "rho", "S1", "S_los", "S_xi", "e_xi", "a_ux", "a_uy",
    "a_ux_cmd", "a_uy_cmd", "alpha", "lim_radial", "lim_tangential", "lim_speed", "lim_alpha",
    "lim_omega",
)  # fmt: skip


@dataclass(frozen=True)
class Measured:
    """One cycle's measured states in the common NED frame (3-vectors)."""

    pa: np.ndarray  # UAV A position, velocity
    va: np.ndarray
    pb: np.ndarray  # UAV B
    vb: np.ndarray
    pp: np.ndarray  # the platform: position, velocity, acceleration
    vp: np.ndarray
    ap: np.ndarray


@dataclass(frozen=True)
class Formation:
    """The paper-frame view (X = North, Y = East; 2-vectors) of A, B, U and the platform."""

    xa: np.ndarray
    xva: np.ndarray
    xb: np.ndarray
    xvb: np.ndarray
    p_u: np.ndarray  # the equivalent agent U (ch8_eq:rau_rbu)
    v_u: np.ndarray
    xp: np.ndarray
    xvp: np.ndarray
    axp: np.ndarray

    @classmethod
    def measured(cls, m: Measured, sigma: float) -> Formation:
        xa, xva, xb, xvb = (
            ned_to_paper(m.pa),
            ned_to_paper(m.va),
            ned_to_paper(m.pb),
            ned_to_paper(m.vb),
        )
        p_u, v_u = agent_state(xa, xva, xb, xvb, sigma)
        return cls(
            xa, xva, xb, xvb, p_u, v_u, ned_to_paper(m.pp), ned_to_paper(m.vp), ned_to_paper(m.ap)
        )

    @property
    def xi(self) -> float:
        """The link angle (B to A) [rad]."""
        return link_angle(self.xa, self.xb)

    @property
    def omega(self) -> float:
        """The link's rate [rad/s] (eqn:compvab)."""
        return link_rate(self.xa, self.xva, self.xb, self.xvb)

    @property
    def length(self) -> float:
        return link_length(self.xa, self.xb)


class Engagement(NamedTuple):
    """U against the platform: range r, LOS angle theta, LOS error rho = theta - theta_d,
    relative speed |v_P - v_U| (eq:sr's quantities at this instant)."""

    r: float
    theta: float
    rho: float
    v_rel: float


def engagement(f: Formation, theta_d: float) -> Engagement:
    (xu, yu), (vxu, vyu) = f.p_u.tolist(), f.v_u.tolist()  # plain floats: the scalar path
    (xp, yp), (vxp, vyp) = f.xp.tolist(), f.xvp.tolist()
    r, theta, _r_dot, _theta_dot = relative_state(xu, yu, vxu, vyu, xp, yp, vxp, vyp)
    return Engagement(r, theta, wrap(theta - theta_d), math.hypot(vxp - vxu, vyp - vyu))


class Drawn(NamedTuple):
    """What the recorder (Rerun) logs for one cycle: positions, scalars, vectors."""

    positions: dict[str, np.ndarray]
    scalars: dict[str, float]
    vectors: dict[str, np.ndarray]


def drawn(
    L: float, m: Measured, p_u: np.ndarray, s1: float, s_los: float, s_xi: float, r: float,
    theta: float, rho: float, e_xi: float, a_u: np.ndarray, a_a: np.ndarray, a_b: np.ndarray,
) -> Drawn:  # fmt: skip
    """One cycle's recorder frame (U drawn at the UAVs' mean altitude)."""
    pa, pb = m.pa, m.pb
    u3 = np.array([p_u[0], p_u[1], 0.5 * (pa[2] + pb[2])])
    length = float(np.hypot(*(pa[:2] - pb[:2])))
    return Drawn(
        {"A": pa, "B": pb, "U": u3, "P": m.pp},
        {
            "S1": float(s1),
            "S_los": float(s_los),
            "S_xi": float(s_xi),
            "r": r,
            "theta_deg": math.degrees(theta),
            "rho_deg": math.degrees(float(rho)),
            "e_xi_deg": math.degrees(float(e_xi)),
            "link_error_m": length - L,
            "alt_m": -float(u3[2]),
        },
        {"a_U": a_u, "a_A": a_a, "a_B": a_b},
    )


def series_row(t: float, f: Formation, d: Decision) -> dict[str, float]:
    """One row of series.npz: the measured formation and the guidance's decision."""
    row: dict[str, Any] = {
        "t": t,
        "x_u": f.p_u[0], "y_u": f.p_u[1], "vx_u": f.v_u[0], "vy_u": f.v_u[1],
        "x_a": f.xa[0], "y_a": f.xa[1], "vx_a": f.xva[0], "vy_a": f.xva[1],
        "x_b": f.xb[0], "y_b": f.xb[1], "vx_b": f.xvb[0], "vy_b": f.xvb[1],
        "x_p": f.xp[0], "y_p": f.xp[1], "vx_p": f.xvp[0], "vy_p": f.xvp[1],
        "link_m": f.length,
        "xi": f.xi,
        "omega": f.omega,
    }  # fmt: skip
    for k in DECISION_COLUMNS:
        row[k] = float(getattr(d, k))
    row["a_ax"], row["a_ay"] = float(d.a_a[0]), float(d.a_a[1])
    row["a_bx"], row["a_by"] = float(d.a_b[0]), float(d.a_b[1])
    return {k: float(v) for k, v in row.items()}


class CycleOut:
    """A cycle's setpoints (A's, B's), and its records built only when asked for: the
    mission sends first, then records (nothing of the series row or the recorder's frame
    on the way to the send)."""

    def __init__(
        self, setpoints: tuple[Setpoint, Setpoint], t: float, f: Formation, d: Decision,
        draw: Callable[[], Drawn],
    ) -> None:  # fmt: skip
        self.setpoints = setpoints
        self._t, self._f, self._d, self._draw = t, f, d, draw

    @cached_property
    def row(self) -> dict[str, float]:
        """The series row (`series_row`)."""
        return series_row(self._t, self._f, self._d)

    @cached_property
    def drawn(self) -> Drawn:
        """The recorder's frame (`drawn`)."""
        return self._draw()


def clamp(a: np.ndarray, limit: float) -> tuple[np.ndarray, bool]:
    """`a` scaled into the norm `limit`; and whether it had to be."""
    a = np.asarray(a, dtype=float)
    x, y = a[:2].tolist()
    n = math.hypot(x, y)
    if n <= limit:
        return a, False
    return a * (limit / n), True


class GuidanceCycle:
    """The guidance and the formation reference between cycles; every method is pure
    computation on its arguments and this state. `notes` collects what the mission logs
    (text, level); `info` the counters the summary reports (clamped cycles, re-anchors)."""

    def __init__(self, cfg: MissionConfig) -> None:
        self.cfg, self.case = cfg, cfg.case
        self.guidance = Guidance(cfg.case, cfg.dt)
        self.reference: FormationReference | None = None
        self.frame: CommonFrame | None = None
        self.origins: tuple[Geodetic, Geodetic] | None = None
        self.info: dict[str, Any] = {}
        self.notes: list[tuple[str, str]] = []
        # formation keeping (guidance.keeper): on/off settled by the mission's preflight
        self.keeper = FormationKeeper()
        # the terminal tracking law's integral over a moving platform (cfg.terminal_ki)
        self.terminal_integral = TerminalIntegral(ki=cfg.terminal_ki)
        self.keeper_on = cfg.keeper == "on"  # "auto": the mission's preflight decides
        self.keeper_info: dict[str, float] = {}
        self.keeper_rows: list[tuple[float, ...]] = []  # per track cycle (keeper.npy)
        # each vehicle's estimate offsets (position, velocity; guidance.gnss), set by the
        # mission each cycle: a true target p is sent as p + offset
        self.offsets: tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]] = (
            (np.zeros(2), np.zeros(2)),
            (np.zeros(2), np.zeros(2)),
        )
        self.t_now = 0.0  # the mission's clock, for the keeper's rows

    def bind(self, frame: CommonFrame, origin_a: Geodetic, origin_b: Geodetic) -> None:
        """The common frame and each vehicle's local origin (known once connected)."""
        self.frame, self.origins = frame, (origin_a, origin_b)

    def drain(self) -> list[tuple[str, str]]:
        notes, self.notes = self.notes, []
        return notes

    @property
    def closes_on_reference(self) -> bool:
        return self.cfg.setpoint_mode == "track" and self.cfg.track_feedback == "reference"

    def guided(self, f: Formation) -> Formation:
        """The formation the guidance closes its loop on (see the module docstring)."""
        if not self.closes_on_reference:
            return f
        ref = self.anchor(f)
        if self.keeper_on:  # once per cycle: closed on the measured formation
            ref = self.reference = self.keeper.close(ref, f.xa, f.xva, f.xb, f.xvb, self.cfg.dt)
        ra, rb = ref.uavs(np.zeros(2), 0.0)
        return replace(
            f, xa=ra.pos, xva=ra.vel, xb=rb.pos, xvb=rb.vel, p_u=ref.p_u.copy(), v_u=ref.v_u.copy()
        )

    def anchor(self, f: Formation) -> FormationReference:
        """The formation reference, anchored (again) at the measured UAVs when off."""
        ref, case = self.reference, self.case
        if ref is not None and ref.tracking_error(f.xa, f.xb) <= self.cfg.reanchor_m:
            return ref
        if ref is not None:
            err = ref.tracking_error(f.xa, f.xb)
            self.info["reanchors"] = self.info.get("reanchors", 0) + 1
            self.notes.append((f"track reference re-anchored (tracking error {err:.2f} m)", "WARN"))
        self.reference = FormationReference.from_uavs(
            f.xa, f.xva, f.xb, f.xvb, case.link.L, case.link.sigma
        )
        return self.reference

    def step(
        self, t: float, m: Measured, f: Formation, g: Formation, eng: Engagement, down: float,
        dt: float,
    ) -> CycleOut:  # fmt: skip
        """A guidance cycle (range above the terminal radius): the paper's guidance on the
        guided formation `g`, the command built about the measured one `f`."""
        cmd = self.guidance.step(g.xa, g.xva, g.xb, g.xvb, g.xp, g.xvp)
        d = cmd.decision
        a_u = np.array([float(d.a_ux), float(d.a_uy)])
        setpoints = self.command(f, a_u, float(d.alpha), cmd.a_a, cmd.a_b, down, 0.0, dt)
        L = self.case.link.L

        def draw() -> Drawn:
            return drawn(
                L, m, g.p_u, d.S1, d.S_los, d.S_xi, eng.r, eng.theta, d.rho, d.e_xi, a_u,
                cmd.a_a, cmd.a_b,
            )  # fmt: skip

        return CycleOut(setpoints, t, f, d, draw)

    def command(
        self, f: Formation, a_u: np.ndarray, alpha: float, a_a: np.ndarray, a_b: np.ndarray,
        down: float, v_down: float, dt: float, down_b: float | None = None,
    ) -> tuple[Setpoint, Setpoint]:  # fmt: skip
        """Both setpoints for a commanded (a_U, alpha) and UAV accelerations, limits last;
        the altitude reference `down` for both, or for A with B's `down_b` (the flare).

        The guidance's speed limiter can ask more than a_max when a real vehicle's measured
        speed is already above the limit: here no UAV gets beyond a_max, U and the link
        stay inside their envelope."""
        assert self.frame is not None and self.origins is not None, "bind() first"
        fr, (oa, ob) = self.frame, self.origins
        env, a_max = self.guidance.plan.envelope, self.case.limits.a_max
        a_u, c_u = clamp(a_u, env.a_u_max)
        alpha_c = min(max(float(alpha), -env.alpha_max), env.alpha_max)
        a_a, c_a = clamp(a_a, a_max)
        a_b, c_b = clamp(a_b, a_max)
        if c_u or c_a or c_b or alpha_c != alpha:
            self.info["clamped_cycles"] = self.info.get("clamped_cycles", 0) + 1
        alpha = alpha_c
        down_b = down if down_b is None else down_b
        if self.cfg.setpoint_mode == "accel":
            return (
                sp.accel_with_altitude(fr, oa, a_a, down),
                sp.accel_with_altitude(fr, ob, a_b, down_b),
            )
        ref = self.anchor(f)
        ref.advance(a_u, alpha, dt)
        ra, rb = ref.uavs(a_u, alpha)
        if self.keeper_on:
            ra, rb = self._kept(ref, a_u, alpha, f, ra, rb, dt)
        (pa, va), (pb, vb) = self.offsets
        if self.cfg.position_loop == "bridge":  # on the predicted states (guidance.position_loop)
            kp, v_max = self.cfg.position_kp, self.case.limits.v_max
            wa = velocity_setpoint(ra.pos, ra.vel, f.xa, kp, v_max) + va
            wb = velocity_setpoint(rb.pos, rb.vel, f.xb, kp, v_max) + vb
            return (
                sp.velocity_track(fr, oa, wa, ra.acc, down, v_down),
                sp.velocity_track(fr, ob, wb, rb.acc, down_b, v_down),
            )
        return (
            sp.track(fr, oa, ra.pos + pa, ra.vel + va, ra.acc, down, v_down),
            sp.track(fr, ob, rb.pos + pb, rb.vel + vb, rb.acc, down_b, v_down),
        )

    def _kept(
        self, ref: FormationReference, a_u: np.ndarray, alpha: float, f: Formation,
        ra: Any, rb: Any, dt: float,
    ) -> tuple[Any, Any]:  # fmt: skip
        """The keeper's setpoints (link feedback, drag feed-forward) and its records."""
        kept = self.keeper.setpoints(ref, a_u, alpha, f.xa, f.xva, f.xb, f.xvb, dt, (ra, rb))
        info = self.keeper_info
        info["max_length_error_m"] = max(
            info.get("max_length_error_m", 0.0), abs(kept.length_error)
        )
        info["max_link_error_m"] = max(
            info.get("max_link_error_m", 0.0), math.hypot(*kept.link_error.tolist())
        )
        (pa, va), (pb, vb) = self.offsets
        row = np.concatenate((
            kept.link_error, kept.a.pos - ra.pos, kept.b.pos - rb.pos, pa, pb, va, vb,
            f.xa, f.xb, kept.a.pos, kept.b.pos,
        ))  # fmt: skip
        self.keeper_rows.append((self.t_now, *row.tolist()))
        return kept.a, kept.b

    def hold_formation(
        self, f: Formation, down: float, v_down: float, dt: float
    ) -> tuple[Setpoint, Setpoint]:
        """Take-off with the keeper: a still formation reference at the take-off positions
        (anchored on the first call), closed and kept as in guidance."""
        if self.reference is None:
            self.reference = FormationReference.from_uavs(
                f.xa, np.zeros(2), f.xb, np.zeros(2), self.case.link.L, self.case.link.sigma
            )
        self.reference = self.keeper.close(self.reference, f.xa, f.xva, f.xb, f.xvb, dt)
        z = np.zeros(2)
        return self.command(f, z, 0.0, z, z, down, v_down, dt)
