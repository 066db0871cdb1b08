"""guidance.keeper: one formation reference for two uncoupled vehicles, kept closed.

The closed-loop tests fly two point-mass vehicles, each behind a PX4-like cascaded
position (P) / velocity (PI) controller with its tilt-limited acceleration, linear drag
and its own constant bias (PX4 v1.16 defaults: MPC_XY_P 0.95, MPC_XY_VEL_P_ACC 1.8,
MPC_XY_VEL_I_ACC 0.4; SIH drag 1 /s, 45 deg tilt), along a reference that accelerates to
5 m/s while the link rotates: the situation that stretched the link on real PX4.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from guidance.allocation import uav_positions
from guidance.keeper import (
    FormationKeeper,
    KeeperGains,
    close_reference,
    drag_feedforward,
    link_correction,
    split,
)
from guidance.reference import FormationReference

L, SIGMA, DT = 2.0, 0.4, 0.02
KP, KV, KI, A_LAT, DRAG = 0.95, 1.8, 0.4, 9.80665, 1.0


class Px4Like:
    """A point mass behind a P position / PI velocity loop with acceleration feed-forward."""

    def __init__(self, p: np.ndarray, bias: np.ndarray) -> None:
        self.p, self.v, self.i = p.astype(float), np.zeros(2), np.zeros(2)
        self.bias = bias

    def step(self, pos: np.ndarray, vel: np.ndarray, acc: np.ndarray) -> None:
        v_sp = vel + KP * (pos - self.p)
        e_v = v_sp - self.v
        self.i += KI * e_v * DT
        a_cmd = acc + KV * e_v + self.i
        n = float(np.hypot(*a_cmd))
        if n > A_LAT:
            a_cmd *= A_LAT / n
        a = a_cmd - DRAG * self.v + self.bias
        self.p = self.p + self.v * DT + 0.5 * a * DT * DT
        self.v = self.v + a * DT


def _inputs(t: float) -> tuple[np.ndarray, float]:
    """U accelerates north to 5 m/s; the link spins up to ~0.3 rad/s and back."""
    a_u = np.array([1.5 if t < 10.0 / 3.0 else 0.0, 0.0])
    alpha = 0.15 if 2.0 <= t < 4.0 else (-0.15 if 9.0 <= t < 11.0 else 0.0)
    return a_u, alpha


def _fly(keeper: FormationKeeper | None, close: bool, t_end: float = 16.0) -> dict[str, float]:
    ref = FormationReference(np.zeros(2), np.zeros(2), 0.3, 0.0, L, SIGMA)
    pa, pb = uav_positions(ref.p_u, ref.xi, L, SIGMA)
    va_ = Px4Like(pa, np.array([0.2, -0.1]))
    vb_ = Px4Like(pb, np.array([-0.15, 0.25]))
    worst = rms = lag = 0.0
    n = 0
    for k in range(round(t_end / DT)):
        t = k * DT
        a_u, alpha = _inputs(t)
        if keeper is not None and close:
            ref = keeper.close(ref, va_.p, va_.v, vb_.p, vb_.v, DT)
        ref.advance(a_u, alpha, DT)
        if keeper is None:
            ra, rb = ref.uavs(a_u, alpha)
        else:
            out = keeper.setpoints(ref, a_u, alpha, va_.p, va_.v, vb_.p, vb_.v, DT)
            ra, rb = out.a, out.b
        va_.step(ra.pos, ra.vel, ra.acc)
        vb_.step(rb.pos, rb.vel, rb.acc)
        err = abs(float(np.hypot(*(va_.p - vb_.p))) - L)
        worst = max(worst, err)
        rms += err * err
        n += 1
        pu = (1 - SIGMA) * va_.p + SIGMA * vb_.p
        lag = max(lag, float(np.hypot(*(ref.p_u - pu))))
    return {"worst": worst, "rms": math.sqrt(rms / n), "lag": lag}


def test_keeper_holds_the_link_that_a_plain_reference_lets_stretch() -> None:
    plain = _fly(None, close=False)
    ff_only = _fly(FormationKeeper(KeeperGains(k_p=0.0, k_i=0.0, k_v=0.0), DRAG, DRAG), False)
    kept = _fly(FormationKeeper(KeeperGains(), DRAG, DRAG), close=True)
    # the plain reference: metres of lag and a link off by a decimetre (PX4 adds its
    # estimators' wander on top: 0.4-0.65 m measured)
    assert plain["lag"] > 1.5 and plain["worst"] > 0.08
    # drag feed-forward alone removes the lag
    assert ff_only["lag"] < 0.5 * plain["lag"]
    # link feedback on top: the link held to a few centimetres
    assert kept["worst"] < 0.5 * plain["worst"] and kept["worst"] < 0.05
    assert kept["rms"] < 0.5 * plain["rms"]
    assert kept["lag"] <= KeeperGains().max_offset_m + 1e-9


def test_closed_reference_never_runs_away_from_stuck_vehicles() -> None:
    # vehicles that do not move at all (e.g. a vehicle that cannot follow)
    ref = FormationReference(np.zeros(2), np.zeros(2), 0.0, 0.0, L, SIGMA)
    g = KeeperGains()
    for _ in range(500):
        ref.advance(np.array([3.0, 0.0]), 0.5, DT)
        ref = close_reference(ref, np.zeros(2), np.zeros(2), 0.0, 0.0, g, DT)
    assert float(np.hypot(*ref.p_u)) <= g.max_offset_m + 1e-9
    assert float(np.hypot(*ref.v_u)) <= g.max_v_offset_mps + 1e-9
    assert abs(ref.xi) <= g.max_xi_offset + 1e-9


def test_close_reference_pulls_at_its_rate_and_wraps_the_angle() -> None:
    g = KeeperGains(k_pull=0.5)
    ref = FormationReference(np.array([0.5, 0.0]), np.zeros(2), math.pi - 0.05, 0.0, L, SIGMA)
    out = close_reference(ref, np.zeros(2), np.zeros(2), -math.pi + 0.05, 0.0, g, 1.0)
    assert out.p_u[0] == pytest.approx(0.5 * math.exp(-0.5))
    # 0.1 rad apart across the +-pi cut, not 2 pi - 0.1
    d = (out.xi - (-math.pi + 0.05) + math.pi) % (2 * math.pi) - math.pi
    assert d == pytest.approx(-0.1 * math.exp(-0.5))
    assert (out.L, out.sigma) == (L, SIGMA)
    with pytest.raises(ValueError, match="dt"):
        close_reference(ref, np.zeros(2), np.zeros(2), 0.0, 0.0, g, 0.0)


def test_split_keeps_u_and_realises_the_relative_shift() -> None:
    x = np.array([0.3, -0.7])
    for sigma in (0.0, 0.25, 0.5, 1.0):
        da, db = (np.array(v) for v in split(x, sigma))
        np.testing.assert_allclose((1 - sigma) * da + sigma * db, 0.0, atol=1e-15)
        np.testing.assert_allclose(da - db, x)


def test_link_correction_pi_and_its_bounds() -> None:
    g = KeeperGains(k_p=1.0, k_i=0.5, k_v=0.2, i_max_m=0.3, shift_max_m=1.0)
    d_ref, z = np.array([2.0, 0.0]), np.zeros(2)
    c = link_correction(d_ref, z, d_ref, z, z, g, DT)
    np.testing.assert_allclose(c.shift, 0.0)
    # a steady 0.1 m error: the integral grows until its share is 0.3 m, then stops
    integ = z
    for _ in range(2000):
        c = link_correction(d_ref, z, np.array([1.9, 0.0]), np.array([0.0, 0.1]), integ, g, DT)
        integ = c.integral
    assert g.k_i * float(np.hypot(*integ)) == pytest.approx(0.3)
    np.testing.assert_allclose(c.shift, [0.1 + 0.3, 0.0])
    np.testing.assert_allclose(c.vel, [0.0, -0.02])
    big = link_correction(d_ref, z, np.array([0.0, 0.0]), z, z, g, DT)
    assert float(np.hypot(*big.shift)) == pytest.approx(1.0)


def test_drag_feedforward() -> None:
    np.testing.assert_allclose(drag_feedforward((3.0, -1.0), 1.0, (0.0, 0.0)), [3.0, -1.0])
    np.testing.assert_allclose(drag_feedforward((3.0, -1.0), 0.5, (0.1, 0.2)), [1.6, -0.3])


def test_keeper_with_no_error_is_the_reference_plus_drag() -> None:
    ref = FormationReference(np.array([1.0, 2.0]), np.array([3.0, 0.0]), 0.4, 0.1, L, SIGMA)
    ra, rb = ref.uavs(np.array([0.5, 0.0]), 0.05)
    bias_b = np.array([0.1, -0.2])
    k = FormationKeeper(drag_a=1.0, drag_b=0.5, bias_b=bias_b)
    out = k.setpoints(ref, np.array([0.5, 0.0]), 0.05, ra.pos, ra.vel, rb.pos, rb.vel, DT)
    np.testing.assert_allclose(out.a.pos, ra.pos)
    np.testing.assert_allclose(out.b.vel, rb.vel)
    np.testing.assert_allclose(out.a.acc, ra.acc + 1.0 * ra.vel)
    np.testing.assert_allclose(out.b.acc, rb.acc + 0.5 * rb.vel + bias_b)
    assert out.length_error == pytest.approx(0.0, abs=1e-12)
    given = k.setpoints(
        ref, np.array([0.5, 0.0]), 0.05, ra.pos, ra.vel, rb.pos, rb.vel, DT, refs=(ra, rb)
    )
    for got, want in zip((*given.a, *given.b), (*out.a, *out.b), strict=True):
        np.testing.assert_array_equal(got, want)


def test_keeper_shifts_a_and_b_about_u_for_the_link_and_alike_for_u() -> None:
    """A link 0.2 m short: the link feedback moves A and B apart along it and leaves U
    where it was; U 0.3 m off its reference: both move alike, the link unchanged."""
    ref = FormationReference(np.array([1.0, 2.0]), np.zeros(2), 0.0, 0.0, L, SIGMA)
    z = np.zeros(2)
    ra, rb = ref.uavs(z, 0.0)
    short = FormationKeeper(KeeperGains(k_i=0.0, k_abs_p=0.0, k_abs_i=0.0))
    inward = np.array([0.1, 0.0])  # A and B each 0.1 m in from their ends of the link
    pa, pb = ra.pos - inward, rb.pos + inward
    out = short.setpoints(ref, z, 0.0, pa, z, pb, z, DT)
    da, db = out.a.pos - ra.pos, out.b.pos - rb.pos
    np.testing.assert_allclose(da - db, [1.5 * 0.2, 0.0], atol=1e-12)  # k_p e
    np.testing.assert_allclose((1 - SIGMA) * da + SIGMA * db, 0.0, atol=1e-12)
    np.testing.assert_allclose(out.link_error, [0.2, 0.0], atol=1e-12)
    off = FormationKeeper(KeeperGains(k_p=0.0, k_i=0.0, k_v=0.0, k_abs_i=0.0))
    east = np.array([0.0, 0.3])
    out = off.setpoints(ref, z, 0.0, ra.pos + east, z, rb.pos + east, z, DT)
    np.testing.assert_allclose(out.a.pos - ra.pos, [0.0, -0.5 * 0.3], atol=1e-12)
    np.testing.assert_allclose(out.b.pos - rb.pos, [0.0, -0.5 * 0.3], atol=1e-12)


def test_bad_gains_name_the_field() -> None:
    with pytest.raises(ValueError, match="k_p"):
        KeeperGains(k_p=-1.0)
    with pytest.raises(ValueError, match="max_offset_m"):
        KeeperGains(max_offset_m=0.0)
