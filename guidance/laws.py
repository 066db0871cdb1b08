"""The four guidance laws of the paper, in the `paper` and the `smooth` variant.

Range (Thm stat_amr, man_amr; eq:sr, ch8_eq:amr, ch8_eq:amr_prime):
    S1   = r_dot + beta1 sig1(r)
    a_ur = r theta_dot^2 + r_dot F(r) + K sig2(S1)          (K = K1 or K3)
LOS angle, stationary (Thm stat_amtheta; ch8_eq:s_theta, eq:am_u_theta):
    S2      = rho_dot + beta2 sig3(rho),  rho = wrap(theta - theta_d)
    a_utheta = -2 r_dot theta_dot + r F(rho) rho_dot + K2 r sig4(S2)
LOS rate, maneuvering (Thm man_amtheta; ch8_eq:am_theta_prime):
    S3 = theta_dot,  a_utheta = -2 r_dot theta_dot + K4 r sig5(theta_dot)

Applied to the exact dynamics (eq:r_dynamics, eq:los_dynamics) each law gives the
reaching law ``S_dot = -K sig(S)`` (plus the platform's acceleration as a disturbance).

The `paper` variant is the published law with the errata of docs/errata.md fixed. Because
``|x|^g(x) -> 1`` at 0, its surface terms jump by ``2 beta`` and its reaching terms act as
``K sign(S)`` near 0: touchdown at ~beta1 = 0.1 m/s, a limit cycle of S2 and S_xi, and
bang-bang commands. We implement it faithfully and report that behaviour.

The `smooth` variant (our design, selected per run) keeps the paper's law wherever
``|x| >= layer`` and replaces every power term, surfaces and reaching terms alike, by the
C^1 odd cubic that matches it at the layer's edge (`guidance.fixed_time.PowerTerm`):
  * both kinds need it: smoothing only the surfaces leaves the chatter, smoothing only the
    reaching terms leaves the 0.1 m/s touchdown and the limit cycles;
  * outside the layers the law is the paper's, so the approach (and the 20 m/s^2 braking
    budget for r > 1 m) is unchanged; an exponent offset everywhere would steepen the range
    manifold far beyond that budget;
  * C^1 (value and slope matched) avoids a one-sample kink in S1 at the layer's edge, and
    the surface derivative F used in the law is the exact derivative of the layered term;
  * widths respect the sampling: a reaching layer with slope ``a`` needs ``K a dt < 1`` or
    it flips sign every step (`SmoothLayers` defaults give K a dt <= 0.44 at dt = 0.01 s),
    and the link-error layer (0.1 rad = 5.7 deg) is wide enough to enter within alpha_max;
  * on a maneuvering platform a memoryless continuous reaching law leaves S1 offset by
    about ``a_pr / (K3 a)`` and the range stalls where the manifold's closing speed equals
    it, so that channel gets integral action on S1, ``a_ur += b``, ``b_dot = ki S1``, with
    anti-windup (``|b| <= a_pr_max``, frozen while the radial command is saturated).
Inside the range layer the closing speed is ``beta1 a r``: touchdown speed scales with the
termination radius (about 0.014 m/s at r = 0.01 m with the default 0.1 m layer).

Every function works on scalars or numpy arrays (a batch of runs): one implementation
serves the real-time loop and the Monte Carlo engine.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from guidance.fixed_time import PowerTerm
from guidance.gains import Gains, SmoothLayers
from guidance.xp import ops

LAWS = ("paper", "smooth", "baseline")  # "baseline": guidance.baseline.BaselineLaw
LAWSET_LAWS = ("paper", "smooth")  # the variants LawSet builds


@dataclass(frozen=True)
class LawSet:
    """The power terms of every channel for one gain set and one variant."""

    gains: Gains
    law: str
    layers: SmoothLayers
    sig1: PowerTerm  # range surface (lam1, mu1)
    sig2: PowerTerm  # range reaching (lam2, mu2)
    sig3: PowerTerm  # LOS surface (lam3, mu3)
    sig4: PowerTerm  # LOS reaching (lam4, mu4)
    sig5: PowerTerm  # LOS-rate reaching (lam5, mu5)
    sig6: PowerTerm  # link surface (lam6, mu6)
    sig7: PowerTerm  # link reaching (lam7, mu7)

    @classmethod
    def build(
        cls, gains: Gains | None = None, law: str = "paper", layers: SmoothLayers | None = None
    ) -> LawSet:
        """Power terms for `law` in {"paper", "smooth"}."""
        gains = gains or Gains()
        layers = layers or SmoothLayers()
        if law not in LAWSET_LAWS:
            raise ValueError(
                f"law: must be one of {LAWSET_LAWS} (got {law!r}; "
                "'baseline' is guidance.baseline.BaselineLaw)"
            )
        smooth = law == "smooth"

        def term(lam: float, mu: float, width: float) -> PowerTerm:
            return PowerTerm(lam, mu, width if smooth else 0.0)

        g = gains
        return cls(
            gains=g,
            law=law,
            layers=layers,
            sig1=term(g.lam1, g.mu1, layers.r),
            sig2=term(g.lam2, g.mu2, layers.S1),
            sig3=term(g.lam3, g.mu3, layers.rho),
            sig4=term(g.lam4, g.mu4, layers.S2),
            sig5=term(g.lam5, g.mu5, layers.S3),
            sig6=term(g.lam6, g.mu6, layers.xi),
            sig7=term(g.lam7, g.mu7, layers.S_xi),
        )

    @property
    def integral_range(self) -> bool:
        """Whether the maneuvering range channel carries integral action (smooth only)."""
        return self.law == "smooth"

    # --- range -----------------------------------------------------------------------
    def range_surface(self, r: np.ndarray, r_dot: np.ndarray) -> np.ndarray:
        """S1 = r_dot + beta1 sig1(r) (eq:sr)."""
        return r_dot + self.gains.beta1 * self.sig1.value(r)

    def range_command(
        self,
        r: np.ndarray,
        r_dot: np.ndarray,
        theta_dot: np.ndarray,
        K: float,
        bias: np.ndarray | float = 0.0,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(a_ur, S1): ch8_eq:amr with K = K1, ch8_eq:amr_prime with K = K3 (+ bias)."""
        g = self.gains
        s1 = self.range_surface(r, r_dot)
        F_r = g.beta1 * self.sig1.slope(r)  # F(r), eq:fr
        a_ur = r * theta_dot * theta_dot + r_dot * F_r + K * self.sig2.value(s1) + bias
        return a_ur, s1

    # --- LOS ---------------------------------------------------------------------------
    def los_surface(self, rho: np.ndarray, rho_dot: np.ndarray) -> np.ndarray:
        """S2 = rho_dot + beta2 sig3(rho) (ch8_eq:s_theta)."""
        return rho_dot + self.gains.beta2 * self.sig3.value(rho)

    def los_command(
        self, r: np.ndarray, r_dot: np.ndarray, theta_dot: np.ndarray, rho: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(a_utheta, S2) of Thm stat_amtheta (eq:am_u_theta); rho_dot = theta_dot."""
        g = self.gains
        rho_dot = theta_dot
        s2 = self.los_surface(rho, rho_dot)
        F_rho = g.beta2 * self.sig3.slope(rho)
        a_ut = -2.0 * r_dot * theta_dot + r * F_rho * rho_dot + g.K2 * r * self.sig4.value(s2)
        return a_ut, s2

    def los_rate_command(
        self, r: np.ndarray, r_dot: np.ndarray, theta_dot: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(a_utheta, S3) of Thm man_amtheta (ch8_eq:am_theta_prime); S3 = theta_dot."""
        a_ut = -2.0 * r_dot * theta_dot + self.gains.K4 * r * self.sig5.value(theta_dot)
        return a_ut, theta_dot

    # --- link ---------------------------------------------------------------------------
    def link_command(self, e_xi: np.ndarray, omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(alpha, S_xi): eq:alpha on eq:s_xi, with e_xi already wrapped."""
        g = self.gains
        s_xi = omega + g.beta3 * self.sig6.value(e_xi)
        F_xi = g.beta3 * self.sig6.slope(e_xi)  # eq:f_e_xi, corrected
        alpha = -F_xi * omega - g.K5 * self.sig7.value(s_xi)
        return alpha, s_xi

    def as_dict(self) -> dict[str, object]:
        out: dict[str, object] = {"law": self.law, **self.gains.as_dict()}
        if self.law == "smooth":
            out["layers"] = self.layers.as_dict()
        return out


def update_range_bias(
    bias: np.ndarray,
    s1: np.ndarray,
    ki: float,
    bound: float,
    frozen: np.ndarray,
    dt: float,
) -> np.ndarray:
    """Integral of ki S1 with anti-windup: clamped to +-bound, frozen where saturated."""
    xp = ops(bias, s1, frozen, bound)
    step = xp.where(frozen, 0.0, ki * s1 * dt)
    return xp.clip(bias + step, -bound, bound)
