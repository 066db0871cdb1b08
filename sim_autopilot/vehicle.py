"""One vehicle's flight controller and actuator response, in its local NED frame.

Input: the targets the mode logic asks for (`Targets`: per axis position / velocity /
acceleration or None) and the vehicle's estimated position and velocity. Output: the
realised thrust acceleration [m/s^2, NED, gravity compensated: (0, 0, 0) is hover] that
the world turns into force. Drag and disturbances are the world's.

Controller (PX4 `PositionControl`-like cascade): position P -> velocity setpoint (plus
velocity feed-forward, limited to MPC_XY_VEL_MAX / MPC_Z_VEL_MAX_*) -> velocity PI ->
acceleration (plus acceleration feed-forward). Axes with only an acceleration are open
loop. Limits: horizontal norm MPC_ACC_HOR_MAX, vertical MPC_ACC_UP/DOWN_MAX, and with the
px4 response the tilt limit MPC_TILTMAX_AIR. Horizontal speed is governed so that the
next step does not exceed MPC_XY_VEL_MAX.

Responses (SIM_RESPONSE): ideal (realised = demanded), lag (first order, SIM_RESP_TAU),
px4 (first-order tilt lag SIM_RESP_TAU plus a seeded Ornstein-Uhlenbeck hover-thrust bias
of standard deviation SIM_BIAS_STD; the drag SIM_KDV is applied by the world).

The px4 response also follows PX4 v1.16's PositionControl and take-off logic where they
shape a trajectory (src/modules/mc_pos_control/PositionControl/PositionControl.cpp,
Takeoff/Takeoff.cpp; calibrated against PX4 SIH in docs/px4-calibration.md):
  * velocity D term on the low-passed velocity derivative (MPC_XY_VEL_D_ACC,
    MPC_Z_VEL_D_ACC, MPC_VELD_LP);
  * horizontal acceleration limited by the tilt limit only (PX4 applies MPC_ACC_HOR_MAX to
    its own trajectory generators, not to offboard setpoints), with PX4's tracking
    anti-windup on the horizontal integrator (2 / MPC_XY_VEL_P_ACC times the saturation)
    instead of a clamp;
  * take-off from the ground: motors idle for COM_SPOOLUP_TIME after arming, then the
    climb-rate limit ramps over MPC_TKO_RAMP_T from -g / MPC_Z_VEL_P_ACC (no thrust) to
    the configured limit, as PX4's take-off ramp does.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

from sim_autopilot.params import ParamStore

G = 9.80665
YAW_P = 2.8  # PX4 MC_YAW_P
YAW_RATE_MAX = math.radians(60.0)  # PX4 MC_YAWRATE_MAX


@dataclass
class Targets:
    """What the mode logic wants this step; None per axis means not controlled that way."""

    pos: tuple[float | None, float | None, float | None] = (None, None, None)
    vel: tuple[float | None, float | None, float | None] = (None, None, None)
    acc: tuple[float | None, float | None, float | None] = (None, None, None)
    yaw: float | None = None
    yaw_rate: float | None = None
    climb_max: float | None = None  # overrides MPC_Z_VEL_MAX_UP (takeoff speed)


def wrap_pi(a: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class Vehicle:
    """Controller state, response state and yaw of one vehicle."""

    def __init__(self, params: ParamStore, seed: int, yaw: float = 0.0) -> None:
        self.params = params
        self.rng = random.Random(seed)
        self.integ = [0.0, 0.0, 0.0]
        self.a_real = [0.0, 0.0, 0.0]
        self.bias = [0.0, 0.0, 0.0]
        self.yaw = wrap_pi(yaw)
        self.yaw_rate = 0.0
        self.last_demand = [0.0, 0.0, 0.0]
        self.last_vel_sp: list[float | None] = [None, None, None]
        self.acc_est = [0.0, 0.0, 0.0]  # low-passed velocity derivative (D term)
        self.v_prev: list[float] | None = None
        self.tko: str | None = None  # px4 take-off: None (not armed yet), spoolup, ramp, flight
        self.tko_t = 0.0

    @property
    def response(self) -> str:
        return ("ideal", "lag", "px4")[int(self.params["SIM_RESPONSE"])]

    def reset(self) -> None:
        """Motors off: forget integrators and the actuator state."""
        self.integ = [0.0, 0.0, 0.0]
        self.a_real = [0.0, 0.0, 0.0]
        self.last_demand = [0.0, 0.0, 0.0]
        self.last_vel_sp = [None, None, None]
        self.acc_est = [0.0, 0.0, 0.0]
        self.v_prev = None
        self.tko = None
        self.tko_t = 0.0

    # -- controller ------------------------------------------------------------------
    def demand(
        self,
        p: list[float],
        v: list[float],
        t: Targets,
        dt: float,
        climb_limit: float | None = None,
    ) -> list[float]:
        """The acceleration the position/velocity controller asks for (limited).

        climb_limit: the px4 take-off ramp's climb-rate limit [m/s] (may be negative)."""
        prm = self.params
        px4 = self.response == "px4"
        kp = (prm["MPC_XY_P"], prm["MPC_XY_P"], prm["MPC_Z_P"])
        kv = (prm["MPC_XY_VEL_P_ACC"], prm["MPC_XY_VEL_P_ACC"], prm["MPC_Z_VEL_P_ACC"])
        ki = (prm["MPC_XY_VEL_I_ACC"], prm["MPC_XY_VEL_I_ACC"], prm["MPC_Z_VEL_I_ACC"])
        vsp: list[float | None] = [None, None, None]
        for i in range(3):
            if t.pos[i] is not None:
                vsp[i] = kp[i] * (t.pos[i] - p[i]) + (t.vel[i] or 0.0)
            elif t.vel[i] is not None:
                vsp[i] = t.vel[i]
        vmax = prm["MPC_XY_VEL_MAX"]
        if vsp[0] is not None and vsp[1] is not None:
            n = math.hypot(vsp[0], vsp[1])
            if n > vmax:
                vsp[0] *= vmax / n
                vsp[1] *= vmax / n
        if vsp[2] is not None:
            up = t.climb_max if t.climb_max is not None else prm["MPC_Z_VEL_MAX_UP"]
            if climb_limit is not None:
                up = min(up, climb_limit)
            vsp[2] = min(max(vsp[2], -up), prm["MPC_Z_VEL_MAX_DN"])
        kd = (prm["MPC_XY_VEL_D_ACC"], prm["MPC_XY_VEL_D_ACC"], prm["MPC_Z_VEL_D_ACC"])
        a = [0.0, 0.0, 0.0]
        errs = [0.0, 0.0, 0.0]
        for i in range(3):
            if vsp[i] is None:
                a[i] = t.acc[i] if t.acc[i] is not None else 0.0
                self.integ[i] = 0.0
            else:
                errs[i] = vsp[i] - v[i]
                a[i] = (t.acc[i] or 0.0) + kv[i] * errs[i] + self.integ[i]
                if px4:
                    a[i] -= kd[i] * self.acc_est[i]
        self.last_vel_sp = vsp
        lim = self._limit(a)
        saturated = a[0] ** 2 + a[1] ** 2 > lim[0] ** 2 + lim[1] ** 2
        if px4 and saturated and vsp[0] is not None and vsp[1] is not None and kv[0] > 0.0:
            # PX4's tracking anti-windup: unwind by the part of the demand not produced
            arw = 2.0 / kv[0]
            errs[0] -= arw * (a[0] - lim[0])
            errs[1] -= arw * (a[1] - lim[1])
        for i in range(3):
            if vsp[i] is None:
                continue
            self.integ[i] += ki[i] * errs[i] * dt
            if not px4 or i == 2:
                self.integ[i] = min(max(self.integ[i], -G), G)
        return lim

    def _limit(self, a: list[float]) -> list[float]:
        prm = self.params
        if self.response == "px4":  # PX4: offboard acceleration is bounded by the tilt only
            amax = G * math.tan(math.radians(prm["MPC_TILTMAX_AIR"]))
        else:
            amax = prm["MPC_ACC_HOR_MAX"]
        n = math.hypot(a[0], a[1])
        if n > amax:
            a = [a[0] * amax / n, a[1] * amax / n, a[2]]
        a[2] = min(max(a[2], -prm["MPC_ACC_UP_MAX"]), prm["MPC_ACC_DOWN_MAX"])
        return a

    # -- response --------------------------------------------------------------------
    def actuate(
        self, p: list[float], v: list[float], t: Targets, dt: float, grounded: bool = False
    ) -> list[float]:
        """Realised thrust acceleration for this step (controller, response, governor).

        grounded: the vehicle stands on the ground (the px4 response's take-off logic)."""
        resp = self.response
        climb_limit = None
        if resp == "px4":
            self._estimate_acc(v, dt)
            climb_limit = self._takeoff(p, t, dt, grounded)
            if self.tko == "spoolup":
                self.integ = [0.0, 0.0, 0.0]
                self.a_real = [0.0, 0.0, 0.0]
                self._turn(t, dt)
                return [0.0, 0.0, G]  # idling on the ground: no lift
        d = self.demand(p, v, t, dt, climb_limit)
        self.last_demand = d
        if resp == "ideal":
            self.a_real = list(d)
        else:
            tau = self.params["SIM_RESP_TAU"]
            k = 1.0 if tau <= 0.0 else 1.0 - math.exp(-dt / tau)
            self.a_real = [self.a_real[i] + k * (d[i] - self.a_real[i]) for i in range(3)]
        out = list(self.a_real)
        if resp == "px4":
            self._drift_bias(dt)
            out = [out[i] + self.bias[i] for i in range(3)]
        self._turn(t, dt)
        return self._govern(out, v, dt)

    def _estimate_acc(self, v: list[float], dt: float) -> None:
        """PX4's velocity derivative, low-passed at MPC_VELD_LP (the D term's input)."""
        if self.v_prev is not None:
            f = self.params["MPC_VELD_LP"]
            k = 1.0 if f <= 0.0 else dt / (dt + 1.0 / (2.0 * math.pi * f))
            for i in range(3):
                dv = (v[i] - self.v_prev[i]) / dt
                self.acc_est[i] += k * (dv - self.acc_est[i])
        self.v_prev = list(v)

    def _takeoff(self, p: list[float], t: Targets, dt: float, grounded: bool) -> float | None:
        """PX4's take-off state: spool-up, then a ramped climb limit; None once flying."""
        prm = self.params
        if self.tko is None:
            self.tko = "spoolup" if grounded else "flight"
            self.tko_t = 0.0
        self.tko_t += dt
        if self.tko == "spoolup":
            wants_up = (t.pos[2] is not None and t.pos[2] < p[2] - 0.2) or (
                t.vel[2] is not None and t.vel[2] < -0.1
            )
            if self.tko_t < prm["COM_SPOOLUP_TIME"] or not wants_up:
                return None
            self.tko, self.tko_t = "ramp", 0.0
        if self.tko == "ramp":
            ramp = prm["MPC_TKO_RAMP_T"]
            up = t.climb_max if t.climb_max is not None else prm["MPC_Z_VEL_MAX_UP"]
            if ramp <= 0.0 or self.tko_t >= ramp:
                self.tko = "flight"
                return None
            start = -G / max(prm["MPC_Z_VEL_P_ACC"], 1e-6)
            return start + (up - start) * self.tko_t / ramp
        return None

    def _drift_bias(self, dt: float) -> None:
        std = self.params["SIM_BIAS_STD"]
        tau = self.params["SIM_BIAS_TAU"]
        if std <= 0.0:
            self.bias = [0.0, 0.0, 0.0]
            return
        k = dt / tau
        gains = (std, std, 0.5 * std)
        for i in range(3):
            self.bias[i] += -k * self.bias[i] + gains[i] * math.sqrt(2.0 * k) * self.rng.gauss()

    def _govern(self, a: list[float], v: list[float], dt: float) -> list[float]:
        """Keep the next horizontal speed within MPC_XY_VEL_MAX (drag included)."""
        vmax = self.params["MPC_XY_VEL_MAX"]
        kdv = self.params["SIM_KDV"]
        wn = v[0] + (a[0] - kdv * v[0]) * dt
        we = v[1] + (a[1] - kdv * v[1]) * dt
        n = math.hypot(wn, we)
        if n <= vmax or n == 0.0:
            return a
        s = vmax / n
        a0 = (wn * s - v[0]) / dt + kdv * v[0]
        a1 = (we * s - v[1]) / dt + kdv * v[1]
        amax = self.params["MPC_ACC_HOR_MAX"]
        m = math.hypot(a0, a1)
        if m > amax:
            a0, a1 = a0 * amax / m, a1 * amax / m
        return [a0, a1, a[2]]

    def _turn(self, t: Targets, dt: float) -> None:
        if t.yaw is not None:
            rate = min(max(YAW_P * wrap_pi(t.yaw - self.yaw), -YAW_RATE_MAX), YAW_RATE_MAX)
        elif t.yaw_rate is not None:
            rate = min(max(t.yaw_rate, -YAW_RATE_MAX), YAW_RATE_MAX)
        else:
            rate = 0.0
        self.yaw_rate = rate
        self.yaw = wrap_pi(self.yaw + rate * dt)

    def attitude(self) -> tuple[float, float]:
        """Roll and pitch [rad] that produce the current horizontal thrust acceleration."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        fwd = c * self.a_real[0] + s * self.a_real[1]
        right = -s * self.a_real[0] + c * self.a_real[1]
        return math.atan2(right, G), -math.atan2(fwd, G)
