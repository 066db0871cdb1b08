"""guidance.gnss: a wandering local estimate corrected by unbiased, noisy GNSS fixes.

The synthetic vehicle reproduces what PX4 SIH showed: its estimate wanders 0.4 m off the
truth with a ~10 s period (and its velocity estimate with it, inconsistently), while the
fixes scatter 0.2 m / 0.07 m/s white about the truth at 8 Hz."""

from __future__ import annotations

import math

import numpy as np
import pytest

from guidance.gnss import GnssCorrection, at_time, at_time_recent, fix_velocity


def _flight(seed: int = 1, t_end: float = 60.0):
    rng = np.random.default_rng(seed)
    dt_fix = 0.125
    ts = np.arange(0.0, t_end, dt_fix)
    # truth: accelerate north to 4 m/s, then a turn
    v_true = np.column_stack([np.minimum(ts, 4.0), 1.5 * np.sin(0.2 * ts)])
    p_true = np.cumsum(v_true * dt_fix, axis=0)
    w = 2 * math.pi / 10.0
    bias = 0.4 * np.column_stack([np.sin(w * ts), np.cos(0.7 * w * ts)])
    v_bias = 0.6 * np.column_stack([np.cos(1.3 * w * ts), np.sin(w * ts + 1.0)])
    est_p, est_v = p_true + bias, v_true + v_bias
    fix_p = p_true + rng.normal(0.0, 0.2, p_true.shape)
    fix_v = v_true + rng.normal(0.0, 0.07, v_true.shape)
    return ts, p_true, v_true, est_p, est_v, fix_p, fix_v


def test_correction_removes_the_estimates_wander() -> None:
    ts, p_true, v_true, est_p, est_v, fix_p, fix_v = _flight()
    c = GnssCorrection()
    err_raw, err_cor, verr_raw, verr_cor = [], [], [], []
    for k, t in enumerate(ts):
        assert c.update(t, est_p[k], est_v[k], fix_p[k], fix_v[k])
        if t > 5.0:
            err_raw.append(np.hypot(*(est_p[k] - p_true[k])))
            err_cor.append(np.hypot(*(c.position(est_p[k]) - p_true[k])))
            verr_raw.append(np.hypot(*(est_v[k] - v_true[k])))
            verr_cor.append(np.hypot(*(c.velocity(est_v[k]) - v_true[k])))
    rms = lambda x: float(np.sqrt(np.mean(np.square(x))))  # noqa: E731
    assert rms(err_raw) > 0.35
    assert rms(err_cor) < 0.12 and rms(err_cor) < 0.3 * rms(err_raw)
    assert rms(verr_cor) < 0.2 and rms(verr_cor) < 0.4 * rms(verr_raw)
    assert c.fixes == len(ts) and c.outliers == 0


def test_offsets_wait_for_enough_fixes() -> None:
    c = GnssCorrection(min_fixes=5)
    z = np.zeros(2)
    for k in range(4):
        c.update(0.1 * k, np.array([0.5, 0.0]), z, z, z)
        np.testing.assert_allclose(c.offset, 0.0)  # the estimate as it is, so far
    c.update(0.4, np.array([0.5, 0.0]), z, z, z)
    assert c.offset[0] > 0.3


def test_outliers_and_repeats_are_not_used() -> None:
    c = GnssCorrection(gate_m=3.0, min_fixes=1)
    z = np.zeros(2)
    for k in range(20):
        c.update(0.1 * k, z, z, z, z)
    before = c.offset.copy()
    assert not c.update(2.1, z, z, np.array([50.0, 0.0]), z)  # a jump of 50 m
    assert c.outliers == 1
    np.testing.assert_allclose(c.offset, before)
    assert not c.update(2.1, z, z, z, z)  # the same time again
    assert not c.update(1.0, z, z, z, z)  # an older fix
    assert c.update(2.2, z, z, z, None)  # a fix without velocity is used for position
    # non-finite input is an outlier, never a NaN offset
    assert not c.update(2.3, np.array([math.nan, 0.0]), z, z, z)
    assert np.all(np.isfinite(c.offset))


def test_corrected_state_keeps_other_components() -> None:
    c = GnssCorrection(min_fixes=1)
    c.update(0.0, np.array([1.0, 2.0]), np.zeros(2), np.array([0.5, 2.0]), np.zeros(2))
    p = c.position(np.array([1.0, 2.0, -10.0]))
    assert p[2] == -10.0 and p[0] == pytest.approx(0.5)


def test_corrected_on_floats_is_position_and_velocity() -> None:
    """The bridge's per-cycle path (plain floats) gives what `position` and `velocity` do."""
    c = GnssCorrection(min_fixes=1)
    for k, fix in enumerate(([0.5, 2.5], [0.6, 2.4], [0.4, 2.7])):
        v_est, v_fix = np.array([1.0, -0.5]), np.array([0.8, -0.4 + 0.1 * k])
        c.update(0.2 * k, np.array([1.0, 2.0]), v_est, np.array(fix), v_fix)
    assert np.any(c.offset != 0.0) and np.any(c.vel_offset != 0.0)
    got = c.corrected(3.0, -4.0, 1.5, 0.25)
    assert all(isinstance(x, float) for x in got)
    want_p = c.position(np.array([3.0, -4.0, -1.0]))[:2]
    want_v = c.velocity(np.array([1.5, 0.25, 0.0]))[:2]
    assert got == (*want_p.tolist(), *want_v.tolist())


def test_at_time_interpolates_inside_only() -> None:
    t = np.array([0.0, 1.0, 2.0])
    v = np.array([[0.0, 0.0], [1.0, 2.0], [3.0, 2.0]])
    np.testing.assert_allclose(at_time(t, v, 1.5), [2.0, 2.0])
    assert at_time(t, v, 2.5) is None and at_time(t, v, -0.1) is None
    assert at_time(np.array([]), np.zeros((0, 2)), 0.0) is None


def test_fix_velocity() -> None:
    np.testing.assert_allclose(fix_velocity(200, 9000), [0.0, 2.0], atol=1e-12)
    np.testing.assert_allclose(fix_velocity(100, 18000), [-1.0, 0.0], atol=1e-12)
    assert fix_velocity(65535, 0) is None and fix_velocity(100, 65535) is None


def test_bad_parameters_name_the_field() -> None:
    with pytest.raises(ValueError, match="sigma_p"):
        GnssCorrection(sigma_p=0.0)
    with pytest.raises(ValueError, match="propagate"):
        GnssCorrection(propagate="imu")


def test_at_time_recent_is_at_time_on_the_bridges_history() -> None:
    """The bridge's history (a deque of rows, oldest first): the search from the newest
    end gives `at_time`'s interpolation at every instant inside, at each sample exactly,
    and None outside; uneven sample spacing as a real link delivers it."""
    from collections import deque

    rng = np.random.default_rng(3)
    times = np.cumsum(rng.uniform(0.004, 0.03, 300))
    values = rng.normal(size=(300, 6))
    hist = deque((tuple([t, *v]) for t, v in zip(times, values, strict=True)), maxlen=300)
    for t in [*rng.uniform(times[0], times[-1], 200), *times[[0, 1, 150, -2, -1]]]:
        got, want = at_time_recent(hist, float(t)), at_time(times, values, float(t))
        assert got is not None and want is not None
        np.testing.assert_allclose(got, want, rtol=0.0, atol=1e-12)
    for t in (times[0] - 1e-6, times[-1] + 1e-6):
        assert at_time_recent(hist, float(t)) is None and at_time(times, values, t) is None
    assert at_time_recent(deque(), 0.0) is None


class _MatrixFilter:
    """The 4-state filter on (p_n, p_e, v_n, v_e) written with matrices, as the textbook
    has it (the correction's first form): the reference its per-axis closed form must
    equal."""

    def __init__(self, c: GnssCorrection) -> None:
        self.c, self.t, self.est, self.x, self.P = c, None, None, None, None

    def update(self, t, est_pos, est_vel, fix_pos, fix_vel) -> tuple[np.ndarray, np.ndarray]:
        c, est, zp = self.c, np.concatenate([est_pos, est_vel]), np.asarray(fix_pos)
        if self.x is None:
            self.x = np.concatenate([zp, est[2:] if fix_vel is None else fix_vel])
            self.P = np.diag([c.sigma_p**2] * 2 + [c.sigma_v**2] * 2)
        else:
            dt = min(t - self.t, 2.0)
            F = np.eye(4)
            F[0, 2] = F[1, 3] = dt
            if c.propagate == "estimate":
                x = self.x + (est - self.est)
                P = self.P + np.diag([c.q_p**2 * dt] * 2 + [c.q_v**2 * dt] * 2)
            else:
                G = np.array([[dt**2 / 2, 0], [0, dt**2 / 2], [dt, 0], [0, dt]])
                x, P = F @ self.x, F @ self.P @ F.T + c.q_a**2 * G @ G.T
            if np.hypot(*(zp - x[:2])) > c.gate_m:
                self.t, self.est, self.x, self.P = t, est, x, P
                return est[:2] - x[:2], est[2:] - x[2:]
            H = np.eye(4)[:2] if fix_vel is None else np.eye(4)
            z = zp if fix_vel is None else np.concatenate([zp, fix_vel])
            R = np.diag(([c.sigma_p**2] * 2 + [c.sigma_v**2] * 2)[: len(z)])
            K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
            self.x, self.P = x + K @ (z - H @ x), (np.eye(4) - K @ H) @ P
        self.t, self.est = t, est
        return est[:2] - self.x[:2], est[2:] - self.x[2:]


@pytest.mark.parametrize("propagate", ["cv", "estimate"])
def test_the_per_axis_filter_equals_the_matrix_filter(propagate: str) -> None:
    """Fix by fix, with and without the fix's velocity, through outliers (a 5 m jump every
    37th fix) and irregular intervals: the offsets equal the 4-state matrix filter's."""
    ts, _, _, est_p, est_v, fix_p, fix_v = _flight(seed=4)
    rng = np.random.default_rng(5)
    ts = ts + np.cumsum(rng.uniform(0.0, 0.2, ts.size))
    c = GnssCorrection(propagate=propagate, min_fixes=1)
    ref = _MatrixFilter(c)
    outliers = 0
    for k, t in enumerate(ts):
        zp = fix_p[k] + (np.array([5.0, -1.0]) if k % 37 == 36 else 0.0)
        zv = None if k % 3 == 1 else fix_v[k]
        used = c.update(t, est_p[k], est_v[k], zp, zv)
        off, voff = ref.update(t, est_p[k], est_v[k], zp, zv)
        outliers += not used
        if used:
            np.testing.assert_allclose(c.offset, off, rtol=0, atol=1e-9)
            np.testing.assert_allclose(c.vel_offset, voff, rtol=0, atol=1e-9)
    assert outliers == c.outliers >= len(ts) // 37 - 1
