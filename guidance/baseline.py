"""The baseline for the comparative study: conventional sliding-mode guidance (docs/metrics.md).

The paper's benchmark (doi:10.2514/1.G005098) is unavailable; docs/metrics.md fixes a
conventional law on the same engagement instead, with linear surfaces and a
constant-plus-proportional reaching law:

    S1 = r_dot + c1 r,            S1_dot = -k1 sign(S1) - q1 S1
    S2 = rho_dot + c2 rho,        S2_dot = -k2 sign(S2) - q2 S2      (stationary)
    S3 = theta_dot,               S3_dot = -k2 sign(S3) - q2 S3      (maneuvering, ours)

Solving with the exact engagement dynamics (eq:r_dynamics, eq:los_dynamics; platform
acceleration treated as the unknown disturbance, rho_dot = theta_dot for a constant
theta_d):

    a_ur     = r theta_dot^2 + c1 r_dot + k1 sign(S1) + q1 S1
    a_utheta = -2 r_dot theta_dot + c2 r rho_dot + r (k2 sign(S2) + q2 S2)

The link channel is the paper's controller (eq:s_xi, eq:alpha) with the paper's gains,
and the limits and allocation are shared (`guidance.controller.decide`), so only the
guidance law differs. `BaselineLaw` has the same methods as `guidance.laws.LawSet`.

The default `BaselineGains` are the tuned values shipped in `scenarios/baseline-gains.toml`
(the grid search of `studies.compare.tune_baseline`, rerun by `tandem compare --tune`);
a test keeps the two equal.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import numpy as np

from guidance.fixed_time import PowerTerm
from guidance.gains import Gains, SmoothLayers

# docs/metrics.md: ranges that contain good gains (the grid search stays inside them)
GAIN_RANGES: dict[str, tuple[float, float]] = {
    "c1": (0.3, 2.0),
    "c2": (0.2, 4.0),
    "k1": (0.05, 1.0),
    "q1": (0.0, 8.0),
    "k2": (0.05, 1.0),
    "q2": (0.0, 4.0),
}


@dataclass(frozen=True)
class BaselineGains:
    """Surface slopes c1, c2 (1/s) and reaching gains k (constant) and q (proportional, 1/s).

    Defaults: the tuned gains of `scenarios/baseline-gains.toml`.
    """

    c1: float = 0.8
    c2: float = 1.0
    k1: float = 1.0
    q1: float = 8.0
    k2: float = 0.2
    q2: float = 1.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ValueError(f"{f.name}: must be a finite number (got {v!r})")
            rule_ok = v >= 0.0 if f.name.startswith("q") else v > 0.0
            if not rule_ok:
                rule = ">= 0" if f.name.startswith("q") else "> 0"
                raise ValueError(f"{f.name}: must be {rule} (got {v!r})")

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def reaching(s: np.ndarray, k: float, q: float) -> np.ndarray:
    """k sign(S) + q S: minus the right-hand side of the reaching law S_dot = -k sign S - q S."""
    s = np.asarray(s, dtype=float)
    return k * np.sign(s) + q * s


@dataclass(frozen=True)
class BaselineLaw:
    """The baseline guidance with `LawSet`'s interface (range/LOS/LOS-rate/link commands)."""

    gains: Gains  # the paper's gains: used for the link controller only
    base: BaselineGains
    layers: SmoothLayers
    sig6: PowerTerm  # link surface (lam6, mu6), the paper's term
    sig7: PowerTerm  # link reaching (lam7, mu7)
    law: str = "baseline"

    @classmethod
    def build(
        cls,
        gains: Gains | None = None,
        base: BaselineGains | None = None,
        layers: SmoothLayers | None = None,
    ) -> BaselineLaw:
        g = gains or Gains()
        return cls(
            gains=g,
            base=base or BaselineGains(),
            layers=layers or SmoothLayers(),
            sig6=PowerTerm(g.lam6, g.mu6),
            sig7=PowerTerm(g.lam7, g.mu7),
        )

    @property
    def integral_range(self) -> bool:
        """The baseline has no integral action."""
        return False

    # --- range ------------------------------------------------------------------------
    def range_surface(self, r: np.ndarray, r_dot: np.ndarray) -> np.ndarray:
        """S1 = r_dot + c1 r."""
        return r_dot + self.base.c1 * r

    def range_command(
        self,
        r: np.ndarray,
        r_dot: np.ndarray,
        theta_dot: np.ndarray,
        K: float = 0.0,
        bias: np.ndarray | float = 0.0,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(a_ur, S1) with S1_dot = -k1 sign(S1) - q1 S1; `K` and `bias` are unused."""
        b = self.base
        s1 = self.range_surface(r, r_dot)
        a_ur = r * theta_dot * theta_dot + b.c1 * r_dot + reaching(s1, b.k1, b.q1)
        return a_ur, s1

    # --- LOS --------------------------------------------------------------------------
    def los_surface(self, rho: np.ndarray, rho_dot: np.ndarray) -> np.ndarray:
        """S2 = rho_dot + c2 rho."""
        return rho_dot + self.base.c2 * rho

    def los_command(
        self, r: np.ndarray, r_dot: np.ndarray, theta_dot: np.ndarray, rho: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(a_utheta, S2) with S2_dot = -k2 sign(S2) - q2 S2; rho_dot = theta_dot."""
        b = self.base
        s2 = self.los_surface(rho, theta_dot)
        a_ut = -2.0 * r_dot * theta_dot + b.c2 * r * theta_dot + r * reaching(s2, b.k2, b.q2)
        return a_ut, s2

    def los_rate_command(
        self, r: np.ndarray, r_dot: np.ndarray, theta_dot: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(a_utheta, S3), S3 = theta_dot, S3_dot = -k2 sign(S3) - q2 S3 (not tuned)."""
        b = self.base
        a_ut = -2.0 * r_dot * theta_dot + r * reaching(theta_dot, b.k2, b.q2)
        return a_ut, np.asarray(theta_dot, dtype=float)

    # --- link: the paper's controller -------------------------------------------------
    def link_command(self, e_xi: np.ndarray, omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(alpha, S_xi): eq:alpha on eq:s_xi with the paper's gains (as `LawSet`)."""
        g = self.gains
        s_xi = omega + g.beta3 * self.sig6.value(e_xi)
        F_xi = g.beta3 * self.sig6.slope(e_xi)
        alpha = -F_xi * omega - g.K5 * self.sig7.value(s_xi)
        return alpha, s_xi

    def as_dict(self) -> dict[str, object]:
        return {"law": self.law, "baseline": self.base.as_dict(), **self.gains.as_dict()}
