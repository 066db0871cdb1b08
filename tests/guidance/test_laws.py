"""Closed-loop identities: each law on the exact kinematics gives its reaching law.

The heart of every theorem (Thm stat_amr, stat_amtheta, man_amr, man_amtheta, the link):
with the law's acceleration held, S_dot (by central differences of the *Cartesian*
relative motion, independent of the law's derivation) equals -K sig(S) (+ the platform's
acceleration as a disturbance on a maneuvering platform).
"""

from __future__ import annotations

import numpy as np
import pytest

from guidance.engagement import from_los, relative_state, to_los, wrap
from guidance.gains import Gains
from guidance.laws import LawSet

H = 1e-5


def _random_states(rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
    return {
        "r": rng.uniform(0.3, 150.0, n),
        "theta": rng.uniform(-np.pi, np.pi, n),
        "r_dot": rng.uniform(-20.0, 20.0, n),
        "theta_dot": rng.uniform(-0.6, 0.6, n),
        "theta_d": rng.uniform(-np.pi, np.pi, n),
        "a_p": rng.uniform(-1.0, 1.0, (n, 2)),
    }


def _cartesian(s: dict[str, np.ndarray], i: int) -> tuple[np.ndarray, np.ndarray]:
    r, th = s["r"][i], s["theta"][i]
    e_r = np.array([np.cos(th), np.sin(th)])
    e_t = np.array([-np.sin(th), np.cos(th)])
    return r * e_r, s["r_dot"][i] * e_r + r * s["theta_dot"][i] * e_t


def _engagement_at(d0, w0, a_rel, t):
    d = d0 + w0 * t + 0.5 * a_rel * t * t
    w = w0 + a_rel * t
    return relative_state(0.0, 0.0, 0.0, 0.0, d[0], d[1], w[0], w[1])


def _far_from_kinks(x: float, laws: LawSet, layer: float) -> bool:
    ok = abs(x) > 2e-3
    if laws.law == "smooth":
        ok = ok and abs(abs(x) - layer) > 1e-3
    return ok


@pytest.mark.parametrize("law", ["paper", "smooth"])
@pytest.mark.parametrize("kind", ["stationary", "maneuvering"])
def test_range_law_gives_reaching_law(law: str, kind: str) -> None:
    laws = LawSet.build(Gains(), law)
    g = laws.gains
    K = g.K1 if kind == "stationary" else g.K3
    rng = np.random.default_rng(1)
    s = _random_states(rng, 300)
    checked = 0
    for i in range(300):
        d0, w0 = _cartesian(s, i)
        a_p = s["a_p"][i] if kind == "maneuvering" else np.zeros(2)
        bias = 0.3 if (kind == "maneuvering" and law == "smooth") else 0.0
        a_ur, s1 = laws.range_command(s["r"][i], s["r_dot"][i], s["theta_dot"][i], K, bias)
        if not (_far_from_kinks(float(s1), laws, laws.layers.S1) and
                _far_from_kinks(s["r"][i], laws, laws.layers.r)):  # fmt: skip
            continue
        a_u = np.array(from_los(a_ur, 0.0, s["theta"][i]))
        a_rel = a_p - a_u
        S = []
        for t in (-H, H):
            r, _, r_dot, _ = _engagement_at(d0, w0, a_rel, t)
            S.append(float(laws.range_surface(r, r_dot)))
        s1_dot = (S[1] - S[0]) / (2 * H)
        a_pr = float(to_los(a_p[0], a_p[1], s["theta"][i])[0])
        expected = -K * float(laws.sig2.value(s1)) + a_pr - bias
        assert s1_dot == pytest.approx(expected, rel=1e-5, abs=1e-5 * (1 + abs(a_ur)))
        checked += 1
    assert checked > 200


@pytest.mark.parametrize("law", ["paper", "smooth"])
def test_los_law_gives_reaching_law(law: str) -> None:
    """Thm stat_amtheta: S2_dot = -K2 sig4(S2) on a stationary platform."""
    laws = LawSet.build(Gains(), law)
    g = laws.gains
    rng = np.random.default_rng(2)
    s = _random_states(rng, 300)
    checked = 0
    for i in range(300):
        d0, w0 = _cartesian(s, i)
        rho = float(wrap(s["theta"][i] - s["theta_d"][i]))
        a_ut, s2 = laws.los_command(s["r"][i], s["r_dot"][i], s["theta_dot"][i], rho)
        if not (
            _far_from_kinks(float(s2), laws, laws.layers.S2)
            and _far_from_kinks(rho, laws, laws.layers.rho)
            and abs(abs(rho) - np.pi) > 1e-3
        ):
            continue  # fmt: skip
        a_u = np.array(from_los(0.0, a_ut, s["theta"][i]))
        S = []
        for t in (-H, H):
            _, theta, _, theta_dot = _engagement_at(d0, w0, -a_u, t)
            S.append(float(laws.los_surface(wrap(theta - s["theta_d"][i]), theta_dot)))
        s2_dot = (S[1] - S[0]) / (2 * H)
        expected = -g.K2 * float(laws.sig4.value(s2))
        assert s2_dot == pytest.approx(expected, rel=1e-5, abs=1e-5 * (1 + abs(a_ut) / s["r"][i]))
        checked += 1
    assert checked > 200


@pytest.mark.parametrize("law", ["paper", "smooth"])
def test_los_rate_law_gives_reaching_law(law: str) -> None:
    """Thm man_amtheta: S3_dot = -K4 sig5(S3) + a_ptheta / r."""
    laws = LawSet.build(Gains(), law)
    rng = np.random.default_rng(3)
    s = _random_states(rng, 300)
    checked = 0
    for i in range(300):
        d0, w0 = _cartesian(s, i)
        a_ut, s3 = laws.los_rate_command(s["r"][i], s["r_dot"][i], s["theta_dot"][i])
        if not _far_from_kinks(float(s3), laws, laws.layers.S3):
            continue
        a_u = np.array(from_los(0.0, a_ut, s["theta"][i]))
        a_p = s["a_p"][i]
        S = [float(_engagement_at(d0, w0, a_p - a_u, t)[3]) for t in (-H, H)]
        s3_dot = (S[1] - S[0]) / (2 * H)
        a_pt = float(to_los(a_p[0], a_p[1], s["theta"][i])[1])
        expected = -laws.gains.K4 * float(laws.sig5.value(s3)) + a_pt / s["r"][i]
        assert s3_dot == pytest.approx(expected, rel=1e-5, abs=1e-5 * (1 + abs(a_ut) / s["r"][i]))
        checked += 1
    assert checked > 200


@pytest.mark.parametrize("law", ["paper", "smooth"])
def test_link_law_gives_reaching_law(law: str) -> None:
    """eq:alpha on eq:s_xi: S_xi_dot = -K5 sig7(S_xi), including across the +-pi wrap."""
    laws = LawSet.build(Gains(), law)
    rng = np.random.default_rng(4)
    xi_d = np.pi / 2
    checked = 0
    for _ in range(400):
        xi, omega = rng.uniform(-4 * np.pi, 4 * np.pi), rng.uniform(-1.0, 1.0)
        e = float(wrap(xi - xi_d))
        alpha, s_xi = laws.link_command(e, omega)
        if not (
            _far_from_kinks(float(s_xi), laws, laws.layers.S_xi)
            and _far_from_kinks(e, laws, laws.layers.xi)
            and abs(abs(e) - np.pi) > 1e-3
        ):
            continue  # fmt: skip
        S = []
        for t in (-H, H):
            x, w = xi + omega * t + 0.5 * alpha * t * t, omega + alpha * t
            S.append(float(laws.link_command(wrap(x - xi_d), w)[1]))
        expected = -laws.gains.K5 * float(laws.sig7.value(s_xi))
        assert (S[1] - S[0]) / (2 * H) == pytest.approx(expected, rel=1e-5, abs=1e-6)
        checked += 1
    assert checked > 250


def test_paper_surface_terms_do_not_vanish_at_zero_but_smooth_ones_do() -> None:
    """docs/errata.md: S1 -> r_dot + beta1 as r -> 0+ for the paper law; -> r_dot for smooth."""
    paper, smooth = LawSet.build(law="paper"), LawSet.build(law="smooth")
    assert float(paper.range_surface(1e-9, 0.0)) == pytest.approx(0.1, rel=1e-6)
    assert abs(float(smooth.range_surface(1e-9, 0.0))) < 1e-8
    assert abs(float(paper.link_command(1e-9, 0.0)[1])) == pytest.approx(0.2, rel=1e-6)
    assert abs(float(smooth.link_command(1e-9, 0.0)[1])) < 1e-8


def test_unknown_law_rejected() -> None:
    with pytest.raises(ValueError, match="law: must be one of"):
        LawSet.build(law="bogus")
