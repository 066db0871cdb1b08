"""The fixed-time power term and its derivative (eq:sr, eq:fr, ch8_eq:s_theta, eq:s_xi).

The paper's term is ``sig(x) = |x|^g(x) sign(x)`` with ``g(x) = lam x^2 / (1 + mu x^2)``.
Its derivative (eq:fr, with ``beta`` factored out) is

    sig'(x) = lam |x|^(g+1) (2 ln|x| + 1 + mu x^2) / (1 + mu x^2)^2,

an even function of ``x``.

Erratum (docs/errata.md): the paper's remarks claim ``|x|^g(x) -> 0`` as ``x -> 0``. It
tends to 1, because ``g(x) ln|x| -> 0``. So ``sig`` jumps from -1 to +1 at 0; we take
``sig(0) = 0`` and ``sig'(0) = 0`` (the limit of the formula). eq:f_e_xi has two further
misprints (lambda_3 for lambda_6, and e_xi^(...) for |e_xi|^(...)); the formula above is
the correct one for every channel.

The continuous variant (``layer > 0``) replaces ``sig`` on ``|x| < layer`` by the odd cubic
``a x + b x^3`` that matches ``sig`` in value and slope at ``|x| = layer`` (a C^1 boundary
layer), so the term vanishes at 0, is continuous, and has a finite positive slope ``a`` there.
Outside the layer it is the paper's term exactly. Inside it the convergence is exponential
(rate ``beta a``) instead of finite-time; see `guidance.laws` for the reasoning and widths.

Numerics: ``ln 0`` is never evaluated (``ln 1`` is substituted and the result masked),
``|x|`` is saturated at ``X_MAX`` and the exponent at ``EXP_CAP`` so that every finite input
gives a finite output.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from guidance.xp import ops

X_MAX = 1.0e6  # |x| beyond this saturates (far beyond any range, angle or rate we meet)
EXP_CAP = 600.0  # exp() argument cap: keeps |x|^g and its slope finite in float64

ArrayLike = float | np.ndarray


def exponent(x: ArrayLike, lam: float, mu: float) -> ArrayLike:
    """g(x) = lam x^2 / (1 + mu x^2), the state-dependent exponent of eq:sr."""
    xp = ops(x)
    ax = xp.minimum(xp.abs(xp.asfloat(x)), X_MAX)
    x2 = ax * ax
    return lam * x2 / (1.0 + mu * x2)


def _power_parts(x: ArrayLike, lam: float, mu: float, xp: Any) -> tuple[ArrayLike, ...]:
    """|x| (saturated), ln|x| (0 where x = 0), x^2, and |x|^g(x) (1 where x = 0)."""
    ax = xp.minimum(xp.abs(x), X_MAX)
    safe = xp.where(ax > 0.0, ax, 1.0)
    log_ax = xp.log(safe)
    x2 = ax * ax
    g = lam * x2 / (1.0 + mu * x2)
    mag = xp.exp(xp.minimum(g * log_ax, EXP_CAP))
    return ax, log_ax, x2, mag


def sig(x: ArrayLike, lam: float, mu: float) -> ArrayLike:
    """|x|^g(x) sign(x) with sig(0) = 0 (the paper's term; discontinuous at 0)."""
    xp = ops(x)
    x = xp.asfloat(x)
    _, _, _, mag = _power_parts(x, lam, mu, xp)
    return xp.sign(x) * mag


def dsig(x: ArrayLike, lam: float, mu: float) -> ArrayLike:
    """d sig / dx = lam |x|^(g+1) (2 ln|x| + 1 + mu x^2) / (1 + mu x^2)^2 (eq:fr / beta)."""
    xp = ops(x)
    x = xp.asfloat(x)
    ax, log_ax, x2, mag = _power_parts(x, lam, mu, xp)
    d = 1.0 + mu * x2
    slope = lam * (mag * ax) * (2.0 * log_ax + 1.0 + mu * x2) / (d * d)
    return xp.where(xp.abs(x) >= X_MAX, 0.0, slope)


def _scalar_sig(x: float, lam: float, mu: float) -> float:
    return float(sig(x, lam, mu))


def _scalar_dsig(x: float, lam: float, mu: float) -> float:
    return float(dsig(x, lam, mu))


@dataclass(frozen=True)
class PowerTerm:
    """One power term ``|x|^(lam x^2/(1+mu x^2)) sign(x)``, optionally with a C^1 layer.

    ``layer = 0`` is the paper's term; ``layer > 0`` the continuous variant. ``value`` and
    ``slope`` accept scalars or arrays of any shape.
    """

    lam: float
    mu: float
    layer: float = 0.0
    _a: float = field(init=False, repr=False, default=0.0)
    _b: float = field(init=False, repr=False, default=0.0)

    def __post_init__(self) -> None:
        for name in ("lam", "mu"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name}: must be finite and > 0 (got {v!r})")
        if not (math.isfinite(self.layer) and self.layer >= 0.0):
            raise ValueError(f"layer: must be finite and >= 0 (got {self.layer!r})")
        if self.layer > 0.0:
            d = self.layer
            s_d = _scalar_sig(d, self.lam, self.mu)
            ds_d = _scalar_dsig(d, self.lam, self.mu)
            a = (3.0 * s_d - ds_d * d) / (2.0 * d)
            b = (ds_d * d - s_d) / (2.0 * d**3)
            if a <= 0.0:
                raise ValueError(
                    f"layer: the C^1 layer of width {d} has a non-positive slope at 0 "
                    f"(a = {a:.4g}); choose a smaller layer"
                )
            object.__setattr__(self, "_a", a)
            object.__setattr__(self, "_b", b)

    @property
    def upsilon(self) -> float:
        """Upsilon = lam / (1 + mu); the theorems need Upsilon > 1."""
        return self.lam / (1.0 + self.mu)

    @property
    def slope_at_zero(self) -> float:
        """d value / dx at x = 0: 0 for the paper's term (jump), ``a`` inside a layer."""
        return self._a

    def value(self, x: ArrayLike) -> ArrayLike:
        """The term at x."""
        xp = ops(x)
        x = xp.asfloat(x)
        out = sig(x, self.lam, self.mu)
        if self.layer > 0.0:
            xc = xp.clip(x, -self.layer, self.layer)
            inner = xc * (self._a + self._b * xc * xc)
            out = xp.where(xp.abs(x) < self.layer, inner, out)
        return out

    def slope(self, x: ArrayLike) -> ArrayLike:
        """d value / dx at x (consistent with `value`, also inside the layer)."""
        xp = ops(x)
        x = xp.asfloat(x)
        out = dsig(x, self.lam, self.mu)
        if self.layer > 0.0:
            xc = xp.clip(x, -self.layer, self.layer)
            inner = self._a + 3.0 * self._b * xc * xc
            out = xp.where(xp.abs(x) < self.layer, inner, out)
        return out


def reaching_bound(K: float, lam: float, mu: float, disturbance: float = 0.0) -> float:
    """Time to reach S = 0 under S_dot = -K sig(S) + d, |d| <= disturbance (Thm stat_amr).

    ``1/((K - d)(Upsilon - 1)) + 1/(K M - d)`` with ``M = e^(-lam/2e)``; with ``d = 0`` this
    is the printed bound. Returns ``inf`` when the gain does not dominate the disturbance.
    """
    ups = lam / (1.0 + mu)
    m = math.exp(-lam / (2.0 * math.e))
    if ups <= 1.0 or K - disturbance <= 0.0 or K * m - disturbance <= 0.0:
        return math.inf
    return 1.0 / ((K - disturbance) * (ups - 1.0)) + 1.0 / (K * m - disturbance)


def sliding_bound(beta: float, lam: float, mu: float) -> float:
    """Time to reach x = 0 along x_dot = -beta sig(x): 1/(beta(Ups-1)) + 1/(beta M)."""
    return reaching_bound(beta, lam, mu)
