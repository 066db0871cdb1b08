"""The power term sig and its derivative F (eq:sr, eq:fr), paper and layered variants."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from guidance.fixed_time import X_MAX, PowerTerm, dsig, exponent, sig
from guidance.gains import Gains, SmoothLayers

PAIRS = sorted({(Gains().__dict__[f"lam{i}"], Gains().__dict__[f"mu{i}"]) for i in range(1, 8)})
XS = np.concatenate([np.linspace(-10, 10, 2001), [1e-8, -1e-8, 1e-6, -1e-6, 0.5, 1.0, -1.0]])


@pytest.mark.parametrize(("lam", "mu"), PAIRS)
def test_derivative_matches_central_differences(lam: float, mu: float) -> None:
    """F(x) = d/dx sig(x) against central differences away from the jump at 0."""
    beta = 0.1
    x = XS[np.abs(XS) > 1e-3]
    h = 1e-6 * np.maximum(1.0, np.abs(x))
    fd = beta * (sig(x + h, lam, mu) - sig(x - h, lam, mu)) / (2 * h)
    F = beta * dsig(x, lam, mu)
    np.testing.assert_allclose(F, fd, rtol=1e-5, atol=1e-8)


@pytest.mark.parametrize(("lam", "mu"), PAIRS)
def test_derivative_along_a_trajectory(lam: float, mu: float) -> None:
    """d/dt beta sig(x(t)) = F(x) x_dot for x(t) = 3 sin(t) (the chain rule used in eq:sr)."""
    beta = 0.2
    t = np.linspace(0.05, 3.0, 400)
    x, x_dot, h = 3 * np.sin(t), 3 * np.cos(t), 1e-6
    fd = beta * (sig(3 * np.sin(t + h), lam, mu) - sig(3 * np.sin(t - h), lam, mu)) / (2 * h)
    np.testing.assert_allclose(beta * dsig(x, lam, mu) * x_dot, fd, rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize(("lam", "mu"), PAIRS)
def test_small_and_zero_arguments(lam: float, mu: float) -> None:
    """|x|^g -> 1 as x -> 0 (erratum, docs/errata.md): sig jumps to +-1, sig(0) = 0, F -> 0."""
    assert sig(0.0, lam, mu) == 0.0
    assert dsig(0.0, lam, mu) == 0.0
    assert sig(1e-8, lam, mu) == pytest.approx(1.0, abs=1e-12)
    assert sig(-1e-8, lam, mu) == pytest.approx(-1.0, abs=1e-12)
    assert abs(float(dsig(1e-8, lam, mu))) < 1e-5
    # F is even, sig is odd
    np.testing.assert_allclose(dsig(-XS, lam, mu), dsig(XS, lam, mu), rtol=0, atol=0)
    np.testing.assert_allclose(sig(-XS, lam, mu), -sig(XS, lam, mu), rtol=0, atol=0)


@given(st.floats(allow_nan=False, allow_infinity=False, width=64))
def test_never_nan_or_inf_for_finite_input(x: float) -> None:
    for lam, mu in PAIRS:
        for layer in (0.0, 0.1):
            p = PowerTerm(lam, mu, layer)
            assert math.isfinite(float(p.value(x)))
            assert math.isfinite(float(p.slope(x)))
            assert math.isfinite(float(exponent(x, lam, mu)))


def test_saturation_beyond_x_max_is_consistent() -> None:
    lam, mu = 3.5, 2.4
    assert sig(2 * X_MAX, lam, mu) == sig(X_MAX, lam, mu)
    assert dsig(2 * X_MAX, lam, mu) == 0.0


@pytest.mark.parametrize(("lam", "mu"), PAIRS)
@pytest.mark.parametrize("layer", [0.05, 0.1, 0.2, 0.3])
def test_layer_is_c1_and_vanishes_at_zero(lam: float, mu: float, layer: float) -> None:
    p = PowerTerm(lam, mu, layer)
    assert p.value(0.0) == 0.0
    assert p.slope_at_zero > 0.0
    eps = 1e-9
    for edge in (layer, -layer):
        # value and slope continuous across the layer's edge
        assert float(p.value(edge - eps)) == pytest.approx(float(p.value(edge + eps)), abs=1e-7)
        assert float(p.slope(edge - eps)) == pytest.approx(float(p.slope(edge + eps)), abs=1e-5)
    inner = np.linspace(-layer, layer, 201)[1:-1]
    h = 1e-7
    fd = (p.value(inner + h) - p.value(inner - h)) / (2 * h)
    np.testing.assert_allclose(p.slope(inner), fd, rtol=1e-6, atol=1e-6)
    # x * phi(x) > 0 away from 0: the reduced dynamics x_dot = -beta phi(x) converge
    xs = XS[XS != 0.0]
    assert np.all(xs * p.value(xs) > 0.0)
    # outside the layer it is the paper's term exactly
    out = XS[np.abs(XS) >= layer]
    np.testing.assert_array_equal(p.value(out), sig(out, lam, mu))


def test_default_reaching_layers_respect_the_sampling() -> None:
    """K a dt < 1 for every reaching layer at dt = 0.01 s (no sign flip every step)."""
    g, lay, dt = Gains(), SmoothLayers(), 0.01
    for K, lam, mu, width in (
        (g.K1, g.lam2, g.mu2, lay.S1),
        (g.K3, g.lam2, g.mu2, lay.S1),
        (g.K2, g.lam4, g.mu4, lay.S2),
        (g.K4, g.lam5, g.mu5, lay.S3),
        (g.K5, g.lam7, g.mu7, lay.S_xi),
    ):
        assert K * PowerTerm(lam, mu, width).slope_at_zero * dt < 1.0


def test_invalid_power_term_rejected() -> None:
    with pytest.raises(ValueError, match="lam: must be finite and > 0"):
        PowerTerm(-1.0, 1.0)
    with pytest.raises(ValueError, match="layer: must be finite and >= 0"):
        PowerTerm(2.1, 1.0, -0.1)
