"""The horizontal position loop closed by the guidance instead of the autopilot (beyond
the paper; the bridge's `position_loop = "bridge"`).

In track mode each vehicle is sent position + velocity + acceleration of its reference and
its autopilot closes the position loop (PX4: v_sp = v_ref + MPC_XY_P (p_ref - p)). Over a
radio link a setpoint acts some time after it was computed, and that time varies: a
position of a reference moving at v that acts eps earlier or later than planned is v eps
off. At 20 m/s with 0-100 ms of jitter that is up to +-1 m, which the autopilot's position
loop turns into +-1 m/s of velocity error and which a lost setpoint leaves standing for a
cycle. A velocity setpoint acting eps off is only a eps wrong.

So the loop is closed here, on the states predicted to the moment the setpoint acts
(guidance.latency), and the vehicle is sent velocity + acceleration feed-forward:

    v_sp = v_ref + kp (p_ref - p)        bounded to |v_sp| <= v_max

Paper-frame 2-vectors (or NED 3-vectors), SI units; no I/O.
"""

from __future__ import annotations

import math

import numpy as np

KP_DEFAULT = 0.95  # 1/s: PX4's MPC_XY_P default, so the loop is as stiff as PX4's own


def velocity_setpoint(
    p_ref: np.ndarray, v_ref: np.ndarray, p: np.ndarray, kp: float, v_max: float
) -> np.ndarray:
    """The velocity a vehicle at `p` is sent to track a reference (`p_ref`, `v_ref`):
    feed-forward plus `kp` times the position error, scaled down (direction kept) to
    `v_max`. A non-finite position (no state) gives the feed-forward alone."""
    if not (math.isfinite(kp) and kp >= 0.0):
        raise ValueError(f"kp: must be finite and >= 0 (got {kp!r})")
    v_ref = np.asarray(v_ref, dtype=float)
    e = np.asarray(p_ref, dtype=float) - np.asarray(p, dtype=float)
    v = v_ref + kp * e if bool(np.all(np.isfinite(e))) else v_ref.copy()
    n = float(np.linalg.norm(v))
    if math.isfinite(v_max) and n > v_max > 0.0:
        v = v * (v_max / n)
    return v
