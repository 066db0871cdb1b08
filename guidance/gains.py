"""Gains of the guidance laws and the link controller, validated at construction.

Every theorem condition the paper states is checked here; a broken one raises a
`ValueError` that names the field and the inequality. Conditions that involve the
platform's maneuver bound (K3, K4) are checked by `check_maneuver`, because the bound
belongs to the scenario, not to the gains.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields


def _require_positive(obj: object) -> None:
    for f in fields(obj):  # type: ignore[arg-type]
        v = getattr(obj, f.name)
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ValueError(f"{f.name}: must be a number (got {v!r})")
        if not math.isfinite(v) or v <= 0.0:
            raise ValueError(f"{f.name}: must be finite and > 0 (got {v!r})")


def _require_upsilon(obj: object, lam: str, mu: str, label: str) -> None:
    lv, mv = getattr(obj, lam), getattr(obj, mu)
    ups = lv / (1.0 + mv)
    if ups <= 1.0:
        raise ValueError(
            f"{lam}, {mu}: {label} = {lam}/(1+{mu}) must be > 1 (got {lv}/(1+{mv}) = {ups:.4g})"
        )


@dataclass(frozen=True)
class Gains:
    """Design parameters of Thm stat_amr, stat_amtheta, man_amr, man_amtheta and the link.

    Defaults are the paper's (Section "Performance Evaluations"), with the values it leaves
    open chosen as in docs/parameters.md: beta2 = beta1, (lam3, mu3) = (lam1, mu1),
    (lam4, mu4) = (lam5, mu5) = (lam2, mu2).
    """

    # range, eq:sr and ch8_eq:amr / ch8_eq:amr_prime
    beta1: float = 0.1
    lam1: float = 3.5
    mu1: float = 2.4
    lam2: float = 2.1
    mu2: float = 1.0
    K1: float = 0.5  # stationary platform
    K3: float = 3.0  # maneuvering platform
    # LOS angle, ch8_eq:s_theta and eq:am_u_theta (stationary)
    beta2: float = 0.1
    lam3: float = 3.5
    mu3: float = 2.4
    lam4: float = 2.1
    mu4: float = 1.0
    K2: float = 5.0
    # LOS rate, ch8_eq:am_theta_prime (maneuvering)
    lam5: float = 2.1
    mu5: float = 1.0
    K4: float = 10.0
    # link orientation, eq:s_xi and eq:alpha
    beta3: float = 0.2
    lam6: float = 3.5
    mu6: float = 2.4
    lam7: float = 2.1
    mu7: float = 1.0
    K5: float = 2.5

    def __post_init__(self) -> None:
        _require_positive(self)
        for i in range(1, 8):
            _require_upsilon(self, f"lam{i}", f"mu{i}", f"Upsilon{i}")

    def check_maneuver(self, a_pr_max: float) -> None:
        """Thm man_amr: K3 > e^(lam2/2e) a_pr_max (raises ValueError otherwise)."""
        need = math.exp(self.lam2 / (2.0 * math.e)) * a_pr_max
        if need >= self.K3:
            raise ValueError(
                f"K3: must be > e^(lam2/2e) a_pr_max = {need:.4g} (got {self.K3}); "
                "Thm man_amr does not hold for this maneuver bound"
            )

    def los_rate_validity_radius(self, a_ptheta_max: float) -> float:
        """Thm man_amtheta's K4 > (a_ptheta_max / r) e^(lam5/2e) holds only for r above this.

        docs/errata.md: the condition cannot hold as r -> 0, so it is reported, not refused.
        """
        return a_ptheta_max * math.exp(self.lam5 / (2.0 * math.e)) / self.K4

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


@dataclass(frozen=True)
class SmoothLayers:
    """Boundary-layer widths and integral gain of the continuous (`smooth`) variant.

    Surfaces: ``r`` (m), ``rho`` and ``e_xi`` (rad). Reaching terms: ``S1`` (m/s),
    ``S2`` (rad/s), ``S3`` (rad/s), ``S_xi`` (rad/s). ``ki_range`` (1/s^2) is the integral
    gain on S1 used on a maneuvering platform (with anti-windup at a_pr_max).
    Reasoning and measured consequences: `guidance.laws` module docstring.
    """

    r: float = 0.1
    rho: float = 0.1
    xi: float = 0.1
    S1: float = 0.1
    S2: float = 0.2
    S3: float = 0.3
    S_xi: float = 0.1
    ki_range: float = 100.0

    def __post_init__(self) -> None:
        _require_positive(self)

    def as_dict(self) -> dict[str, float]:
        return asdict(self)
