"""PX4's estimation error as a random process: how far a vehicle's own estimate is off.

PX4's EKF2 on SIH is off its ground truth by tenths of a metre and of a metre per second,
wandering over seconds (docs/px4-calibration.md, "Flight to flight"): that error, not the
controller, is most of what separates two PX4 flights of the same setpoints. The emulator
has no estimator; with the SIM_EST_* parameters set it adds this model's error to the state
its controller acts on and reports (LOCAL_POSITION_NED), as PX4's estimate would be.

Each axis of the position error and of the velocity error is an independent
Ornstein-Uhlenbeck process of standard deviation sigma and correlation time tau, stepped
exactly (x <- a x + sigma sqrt(1 - a^2) n, a = exp(-dt / tau)) and started from its
stationary distribution. Horizontal and vertical have their own sigma. All sigmas zero
(the default) is no error at all, and then no random number is drawn: a seed's other draws
are unchanged.
"""

from __future__ import annotations

import math
import random

from sim_autopilot.params import ParamStore

# the parameters, in order: position x/y, position z, velocity x/y, velocity z, tau
NAMES = ("SIM_EST_P_STD", "SIM_EST_PZ_STD", "SIM_EST_V_STD", "SIM_EST_VZ_STD", "SIM_EST_TAU")


class EstimatorNoise:
    """One vehicle's estimation error (position [m], velocity [m/s], local NED)."""

    def __init__(self, params: ParamStore, seed: int) -> None:
        self.params = params
        self.rng = random.Random(seed)
        self.p = [0.0, 0.0, 0.0]
        self.v = [0.0, 0.0, 0.0]
        self._started = False

    def _sigmas(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        sp, spz, sv, svz = (self.params[n] for n in NAMES[:4])
        return (sp, sp, spz), (sv, sv, svz)

    def active(self) -> bool:
        return any(self.params[n] > 0.0 for n in NAMES[:4])

    def step(self, dt: float) -> None:
        """Advance by dt [s]; on the first call with a sigma set, draw the stationary start."""
        if not self.active():
            self.p, self.v, self._started = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], False
            return
        sig_p, sig_v = self._sigmas()
        gauss = self.rng.gauss
        if not self._started:
            self.p = [s * gauss(0.0, 1.0) for s in sig_p]
            self.v = [s * gauss(0.0, 1.0) for s in sig_v]
            self._started = True
            return
        a = math.exp(-dt / self.params["SIM_EST_TAU"])
        b = math.sqrt(1.0 - a * a)
        self.p = [a * x + b * s * gauss(0.0, 1.0) for x, s in zip(self.p, sig_p, strict=True)]
        self.v = [a * x + b * s * gauss(0.0, 1.0) for x, s in zip(self.v, sig_v, strict=True)]
