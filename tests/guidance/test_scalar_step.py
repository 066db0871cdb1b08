"""The plain-float cycle (guidance.scalar_step) equals the batched `decide`, field by field.

States are drawn to reach every branch: speeds beyond the limit, saturated radial and
tangential commands, link errors inside and outside the smooth layers, both limit schemes,
an integral state at and beyond its bound, every law on both platform kinds.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from guidance.allocation import uav_positions, uav_velocities
from guidance.controller import Decision, Guidance, Plan, decide
from guidance.scalar_step import FIELDS, kernel_params, step

FLAGS = {"lim_radial", "lim_tangential", "lim_speed", "lim_alpha", "lim_omega"}


def _states(rng: np.random.Generator, n: int, v_max: float) -> dict[str, np.ndarray]:
    far = rng.random(n) < 0.5
    scale = np.where(far, 200.0, 0.5)  # long range (saturated) and near the layers
    return {
        "p_u": rng.uniform(-1, 1, (n, 2)) * scale[:, None],
        "v_u": rng.uniform(-1.3, 1.3, (n, 2)) * v_max,  # some beyond the speed limit
        "xi": rng.uniform(-4.0, 4.0, n) * np.where(rng.random(n) < 0.3, 0.02, 1.0),
        "omega": rng.uniform(-1.5, 1.5, n),
        "p_p": rng.uniform(-1, 1, (n, 2)) * scale[:, None],
        "v_p": rng.uniform(-3, 3, (n, 2)),
        "bias": rng.uniform(-1.5, 1.5, n),
    }


@pytest.mark.parametrize("law", ["paper", "smooth", "baseline"])
@pytest.mark.parametrize("scheme", ["radial_priority", "direction_preserving"])
def test_scalar_step_equals_batch(stationary, maneuvering, law: str, scheme: str) -> None:
    rng = np.random.default_rng(13)
    for case in (stationary.cases[0], maneuvering.cases[0]):
        c = replace(case.with_law(law), scheme=scheme)
        plan = Plan.from_case(c)
        P = kernel_params(plan)
        n = 400
        s = _states(rng, n, plan.envelope.v_u_max)
        s["bias"] *= plan.a_p_max  # inside, at and beyond the anti-windup bound
        (xu, yu), (vxu, vyu) = s["p_u"].T, s["v_u"].T
        (xp, yp), (vxp, vyp) = s["p_p"].T, s["v_p"].T
        batch = decide(plan, xu, yu, vxu, vyu, s["xi"], s["omega"], xp, yp, vxp, vyp,
                       c.theta_d, s["bias"])  # fmt: skip
        p_a, p_b = uav_positions(s["p_u"], s["xi"], c.link.L, c.link.sigma)
        v_a, v_b = uav_velocities(s["v_u"], s["xi"], s["omega"], c.link.L, c.link.sigma)
        want = {f: np.asarray(getattr(batch, f), dtype=float) for f in Decision._fields}
        want["a_ax"], want["a_ay"] = want["a_a"][:, 0], want["a_a"][:, 1]
        want["a_bx"], want["a_by"] = want["a_b"][:, 0], want["a_b"][:, 1]
        want["bias_next"] = np.broadcast_to(want["bias_next"], (n,))
        seen = dict.fromkeys(FLAGS, 0)
        for i in range(n):
            got = step(P, *p_a[i], *v_a[i], *p_b[i], *v_b[i], *s["p_p"][i], *s["v_p"][i],
                       c.theta_d, float(s["bias"][i]))  # fmt: skip
            assert len(got) == len(FIELDS)
            for f, v in zip(FIELDS, got, strict=True):
                w = want[f][i]
                if f in FLAGS:
                    assert bool(v) == bool(w), (law, scheme, c.kind, i, f)
                    seen[f] += bool(v)
                else:
                    # the batch sees U and the link exactly; the UAVs are rounded once
                    assert v == pytest.approx(w, rel=1e-9, abs=1e-9), (law, c.kind, i, f)
        # every limit acted somewhere and was idle somewhere: the branches were exercised
        for f in ("lim_radial", "lim_speed", "lim_omega"):
            assert 0 < seen[f] < n, (law, scheme, c.kind, f, seen[f])


def test_guidance_step_is_the_scalar_step(maneuvering) -> None:
    """Guidance.step: same numbers as the kernel, carries the integral state across cycles."""
    c = maneuvering.cases[0].with_law("smooth")
    g = Guidance(c)
    P = kernel_params(g.plan)
    p_a, v_a = np.array([2.0, 1.0]), np.array([-0.3, 0.1])
    p_b, v_b = np.array([2.0, -1.0]), np.array([-0.2, 0.1])
    p_p, v_p = np.array([0.1, -0.3]), np.array([0.2, 0.1])
    bias = 0.0
    for _ in range(5):
        want = step(P, *p_a, *v_a, *p_b, *v_b, *p_p, *v_p, c.theta_d, bias)
        cmd = g.step(p_a, v_a, p_b, v_b, p_p, v_p)
        assert cmd.a_a.tolist() == list(want[20:22])
        assert cmd.a_b.tolist() == list(want[22:24])
        assert (cmd.decision.S1, cmd.decision.bias_next) == (want[5], want[24])
        bias = want[24]
        assert g.bias == bias
        p_a, p_b = p_a - 0.01, p_b - 0.01
    assert bias != 0.0  # the integral acted


def test_kernel_params_reject_unknown_scheme(stationary) -> None:
    plan = replace(Plan.from_case(stationary.cases[0]), scheme="nope")
    with pytest.raises(KeyError):
        kernel_params(plan)
