"""Latency compensation: TIMESYNC clock relation, predictions against the exact motion,
the platform's maneuver model against the publisher's own integration, the stale bound."""

from __future__ import annotations

import math

import numpy as np
import pytest

from guidance.latency import (
    AccelEstimator,
    ClockSync,
    horizon_problem,
    maneuver_of,
    platform_at_sample,
    predict,
    predict_platform,
)
from guidance.platform import Maneuver, acceleration, rk4_step

NS = 1_000_000_000


def _exchange(t1_s: float, offset_s: float, up_s: float, down_s: float) -> tuple[int, int, int]:
    """A TIMESYNC exchange over a link with the given one-way delays."""
    t2 = t1_s + up_s + offset_s  # the vehicle's clock when the request arrives
    t3 = t1_s + up_s + down_s
    return round(t1_s * NS), round(t2 * NS), round(t3 * NS)


def test_clock_sync_recovers_offset_and_latency_of_a_symmetric_link() -> None:
    cs = ClockSync(window=16)
    rng = np.random.default_rng(3)
    for k in range(40):
        d = 0.05 + rng.uniform(-0.01, 0.01)
        assert cs.add(*_exchange(10.0 + 0.2 * k, 123.456, d, d))
    est = cs.estimate()
    assert est is not None and est.n == 16
    assert est.offset_s == pytest.approx(123.456, abs=1e-6)  # symmetric: exact
    assert est.one_way_s == pytest.approx(0.05, abs=0.011)


def test_clock_sync_asymmetry_biases_offset_by_half_the_difference() -> None:
    cs = ClockSync()
    cs.add(*_exchange(1.0, 5.0, 0.08, 0.02))
    est = cs.estimate()
    assert est is not None
    # the method assumes symmetry: the error is (up - down) / 2, no more
    assert est.offset_s - 5.0 == pytest.approx(0.5 * (0.08 - 0.02), abs=1e-9)
    assert est.rtt_s == pytest.approx(0.10, abs=1e-9)


def test_clock_sync_rejects_answers_that_cannot_be_ours() -> None:
    cs = ClockSync(max_rtt_s=1.0)
    assert cs.estimate() is None
    assert not cs.add(2 * NS, 5 * NS, 1 * NS)  # received before sent
    assert not cs.add(0, 5 * NS, 1 * NS)  # an echo of nothing (ts1 = 0)
    assert not cs.add(1 * NS, 5 * NS, 3 * NS)  # round trip beyond the bound
    assert cs.rejected == 3 and cs.estimate() is None
    with pytest.raises(ValueError, match="window"):
        ClockSync(window=0)


def test_clock_sync_follows_a_vehicle_clock_that_runs_slow() -> None:
    """PX4 SIH's clock ran 0.976 s per host second: the offset drifts 24 ms/s. The
    estimate at the asked time is a line through the window, not its (lagging) median."""
    cs = ClockSync(window=16)
    rng = np.random.default_rng(5)
    rate, off0 = 0.976, -10833.9 + 0.024 * 20000.0

    def vehicle_offset(t_s: float) -> float:  # vehicle clock minus ours at our time t
        return off0 + (rate - 1.0) * t_s

    for k in range(40):
        t1 = 20000.0 + 0.5 * k
        d = 0.0004 + rng.uniform(0.0, 0.0002)
        slow = 0.08 if k % 7 == 3 else 0.0  # now and then an answer waits in a queue
        t2 = t1 + d + vehicle_offset(t1 + d)
        cs.add(round(t1 * NS), round(t2 * NS), round((t1 + 2 * d + slow) * NS))
    t_now = 20000.0 + 0.5 * 39 + 0.3
    est = cs.estimate(round(t_now * NS))
    assert est is not None
    assert est.skew == pytest.approx(rate - 1.0, abs=1e-4)
    assert est.offset_s == pytest.approx(vehicle_offset(t_now), abs=1e-3)
    # the median of the same window lags by half its span times the drift
    med = float(np.median(list(cs._offsets)))
    assert abs(med - vehicle_offset(t_now)) > 0.05


def test_the_clock_fit_follows_every_new_answer() -> None:
    """The fit is kept between answers (the loop asks for it every cycle) and redone for
    each answer: asked between exchanges, the estimate is the one a fresh ClockSync
    given the same answers makes, at every step of a drifting clock."""
    cs = ClockSync(window=16)
    answers: list[tuple[int, int, int]] = []
    for k in range(30):
        t1 = 100.0 + 0.5 * k
        answers.append(_exchange(t1, 0.3 + 0.01 * t1, 0.002, 0.003))
        cs.add(*answers[-1])
        fresh = ClockSync(window=16)
        for a in answers:
            fresh.add(*a)
        for t_ask in (None, round((t1 + 0.2) * NS)):
            got, want = cs.estimate(t_ask), fresh.estimate(t_ask)
            assert got == want
            assert cs.estimate(t_ask) == got  # asked again: the same


def _jittered_error(window: int, period_s: float, seed: int, drift: float = 0.0) -> float:
    """|estimate - truth| at the end of 16 s of exchanges every `period_s` over a link
    delaying each way by a uniform 0-100 ms (the sweep's worst jitter)."""
    cs, rng = ClockSync(window), np.random.default_rng(seed)
    n = round(16.0 / period_s)
    for k in range(n):
        t1 = 50.0 + period_s * k
        up, down = rng.uniform(0.0, 0.1, 2)
        cs.add(*_exchange(t1, 2.0 + drift * (t1 + up), up, down))
    t_end = 50.0 + period_s * n
    est = cs.estimate(round(t_end * NS))
    assert est is not None
    return abs(est.offset_s - (2.0 + drift * t_end))


def test_more_timesync_answers_give_a_finer_clock_under_jitter() -> None:
    """Each answer's offset is off by (up - down) / 2, up to 50 ms here; two vehicles each
    off by 5-10 ms read at 20 m/s as 0.1-0.3 m of relative position (several degrees of a
    2 m link). 160 answers at 10 Hz against the default 16 at 2 Hz, same link, same seeds:
    the mean error a third (9 -> 3 ms), with or without a clock running slow (PX4 SIH's 0.976)."""
    for drift in (0.0, -0.024):
        few = [_jittered_error(16, 0.5, s, drift) for s in range(12)]
        many = [_jittered_error(160, 0.1, s, drift) for s in range(12)]
        assert float(np.mean(many)) < 0.5 * float(np.mean(few)), (few, many)
        assert max(many) < 0.008 < max(few)


def test_clock_sync_without_span_has_no_drift_and_starts_over_when_our_clock_restarts() -> None:
    cs = ClockSync()
    for k in range(3):  # 0.3 s apart: too short for a slope
        cs.add(*_exchange(1.0 + 0.1 * k, 7.0 + 0.01 * k, 0.01, 0.01))
    est = cs.estimate()
    assert est is not None and est.skew == 0.0 and est.offset_s == pytest.approx(7.01)
    cs.add(*_exchange(0.5, 3.0, 0.01, 0.01))  # earlier than the newest: a new clock
    est = cs.estimate()
    assert est is not None and est.n == 1 and est.offset_s == pytest.approx(3.0)


def test_predict_is_exact_for_constant_acceleration() -> None:
    p0, v0, a = np.array([1.0, -2.0]), np.array([20.0, 3.0]), np.array([-1.5, 0.7])
    tau = 0.237
    p, v = predict(p0, v0, a, tau)
    # against a fine numerical integration
    pn, vn, n = p0.copy(), v0.copy(), 10_000
    for _ in range(n):
        pn = pn + vn * (tau / n) + 0.5 * a * (tau / n) ** 2
        vn = vn + a * (tau / n)
    np.testing.assert_allclose(p, pn, atol=1e-9)
    np.testing.assert_allclose(v, vn, atol=1e-9)
    np.testing.assert_allclose(predict(p0, v0, a, 0.0)[0], p0)


def test_predict_without_acceleration_is_the_zero_acceleration_prediction() -> None:
    """`a` None (the bridge's vehicles, velocity only) is a = 0, and the velocity returned
    is a copy (the caller's sample is kept as it came)."""
    p0, v0 = np.array([1.0, -2.0, -5.0]), np.array([20.0, 3.0, -0.4])
    p, v = predict(p0, v0, None, 0.237)
    pz, vz = predict(p0, v0, np.zeros(3), 0.237)
    np.testing.assert_array_equal(p, pz)
    np.testing.assert_array_equal(v, vz)
    v[0] = 99.0
    assert v0[0] == 20.0


@pytest.mark.parametrize("m", [Maneuver(2.0, 0.0), Maneuver(-1.0, 0.8), Maneuver(0.0, -3.0)])
def test_maneuver_of_inverts_the_platform_acceleration(m: Maneuver) -> None:
    v = np.array([12.0, -7.0])
    ax, ay = acceleration(v[0], v[1], m)
    got = maneuver_of(v, np.array([float(ax), float(ay)]))
    assert got.lateral == pytest.approx(m.lateral, abs=1e-12)
    assert got.longitudinal == pytest.approx(m.longitudinal, abs=1e-12)
    assert maneuver_of(np.zeros(2), np.array([1.0, 1.0])).magnitude == 0.0  # at rest


def test_predict_platform_follows_a_turn_where_constant_acceleration_drifts() -> None:
    """The publisher's own RK4 (10 ms steps) is the truth; over 0.3 s in a 4 m/s^2 turn
    at 20 m/s the maneuver model matches it, constant NED acceleration does not."""
    m = Maneuver(4.0, 0.0, math.inf)
    p0, v0 = np.array([0.0, 0.0]), np.array([20.0, 0.0])
    ax, ay = acceleration(v0[0], v0[1], m)
    a0 = np.array([float(ax), float(ay)])
    px, py, vx, vy = p0[0], p0[1], v0[0], v0[1]
    for _ in range(30):
        px, py, vx, vy = rk4_step(px, py, vx, vy, m, 0.01)
    truth_p, truth_v = np.array([px, py], float), np.array([vx, vy], float)
    p, v, a = predict_platform(p0, v0, a0, 0.3)
    np.testing.assert_allclose(p, truth_p, atol=1e-9)
    np.testing.assert_allclose(v, truth_v, atol=1e-9)
    assert float(np.hypot(*a)) == pytest.approx(4.0)  # the turn goes on
    assert float(a @ v) == pytest.approx(0.0, abs=1e-9)  # lateral stays lateral
    _, vc = predict(p0, v0, a0, 0.3)
    assert float(np.hypot(*(vc - truth_v))) > 10 * float(np.hypot(*(v - truth_v))) + 1e-3


def test_predict_platform_keeps_the_deck_height_and_ignores_negative_horizons() -> None:
    p0, v0, a0 = np.array([1.0, 2.0, -3.0]), np.array([5.0, 0.0, 0.0]), np.zeros(3)
    p, v, _ = predict_platform(p0, v0, a0, 0.5)
    np.testing.assert_allclose(v, v0)
    np.testing.assert_allclose(p, [3.5, 2.0, -3.0])
    p, _, _ = predict_platform(p0, v0, a0, -0.1)
    np.testing.assert_allclose(p, p0)


def test_accel_estimator_converges_and_restarts_on_gaps() -> None:
    est = AccelEstimator(tc_s=0.05, max_gap_s=0.3)
    a_true = np.array([2.0, -1.0])
    for k in range(60):
        t = 0.01 * k
        a = est.update(t, np.array([1.0, 0.0]) + a_true * t)
    np.testing.assert_allclose(a, a_true, atol=1e-3)
    assert np.all(est.update(0.59, np.array([9.0, 9.0])) == 0.0)  # back in time: over
    est.update(0.60, np.array([0.0, 0.0]))
    assert np.all(est.update(1.5, np.array([5.0, 5.0])) == 0.0)  # a 0.9 s gap: over


def test_horizon_bound_names_the_state() -> None:
    assert horizon_problem("A", 0.2, 0.4) is None
    why = horizon_problem("platform", 0.45, 0.4)
    assert why is not None and "platform" in why and "stale" in why and "0.450" in why
    assert "not finite" in (horizon_problem("B", math.inf, 0.4) or "")


def test_the_deck_at_each_vehicles_sample_instant() -> None:
    """platform_at_sample: the message moved by h_platform - h_sample, forward on the
    motion model, back at constant acceleration, continuous through zero; two samples
    0.1 s apart in age see a 20 m/s deck 2 m apart."""
    p, v, a = np.array([5.0, -2.0, 0.3]), np.array([20.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    fwd = platform_at_sample(p, v, a, 0.25, 0.05)
    ref = predict_platform(p, v, a, 0.2)
    for x, y in zip(fwd, ref, strict=True):
        assert np.allclose(x, y)
    back = platform_at_sample(p, v, a, 0.05, 0.25)
    assert np.allclose(back[0], p + v * -0.2 + 0.5 * a * 0.04)
    assert np.allclose(back[1], v - 0.2 * a) and np.allclose(back[2], a)
    eps = 1e-7
    lo, hi = (
        platform_at_sample(p, v, a, 0.1, 0.1 + eps),
        platform_at_sample(p, v, a, 0.1 + eps, 0.1),
    )
    assert np.allclose(lo[0], hi[0], atol=1e-5) and np.allclose(lo[1], hi[1], atol=1e-5)
    older, newer = platform_at_sample(p, v, a, 0.2, 0.3), platform_at_sample(p, v, a, 0.2, 0.2)
    assert float(np.hypot(*(newer[0][:2] - older[0][:2]))) == pytest.approx(2.0, abs=0.01)
