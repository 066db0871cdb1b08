"""Vehicles (and the platform) with different origins: the bridge's common frame puts U and
the link where the emulator's truth has them."""

from __future__ import annotations

import numpy as np
import pytest
from bridge_helpers import STATIONARY, case_of, fly_in_process

from bridge.frames import CommonFrame, Geodetic
from sim_autopilot import DEFAULT_ORIGIN, Origin
from sim_autopilot.scenario import case_starts


@pytest.mark.parametrize("one_link", [False, True], ids=["two-ports", "one-link"])
def test_different_origins(tmp_path, one_link):
    case = case_of(STATIONARY, "thetaL-90", "smooth")
    # B's origin ~150 m north-east of the world origin and 7 m higher; the platform states
    # its position about yet another origin
    o_b = Origin(DEFAULT_ORIGIN.lat_deg + 0.001, DEFAULT_ORIGIN.lon_deg + 0.0015, 495.0)
    o_p = Geodetic(DEFAULT_ORIGIN.lat_deg - 0.0008, DEFAULT_ORIGIN.lon_deg + 0.0004, 480.0)
    world = CommonFrame(
        Geodetic(DEFAULT_ORIGIN.lat_deg, DEFAULT_ORIGIN.lon_deg, DEFAULT_ORIGIN.alt_m)
    )
    # the platform sits at the paper's origin in the world: state it about o_p
    p_in_op = CommonFrame(o_p).from_local(world.origin, np.zeros(3))
    case_p = case  # the profile is built from the case; shift it into o_p's frame below
    from dataclasses import replace

    from guidance.scenarios import Initial

    ini = case.initial
    case_p = replace(
        case, initial=Initial(ini.p_u, ini.v_u, ini.xi, ini.omega, p_in_op[:2].copy(), ini.v_p)
    )
    fl = fly_in_process(
        case_p, tmp_path, origins=(None, o_b), platform_origin=o_p, t_max_s=2.0, one_link=one_link
    )
    # the mission is judged against the true platform position: rebuild the truth case
    s = fl.outcome.summary
    series = np.load(tmp_path / "series.npz")
    (p_a, _), (p_b, _) = case_starts(case, 10.0, True)
    # engagement sample: A and B where the world truth starts them (float32 on the wire)
    assert abs(series["x_a"][0] - p_a[0]) < 1e-3 and abs(series["y_a"][0] - p_a[1]) < 1e-3
    # B: the emulator offsets B's local frame by a translation (its origin projected about
    # the world origin), the bridge goes through WGS84 (as PX4's GLOBAL_POSITION_INT does):
    # they differ by the projection's distortion, a few mm at 150 m
    assert abs(series["x_b"][0] - p_b[0]) < 1e-2 and abs(series["y_b"][0] - p_b[1]) < 1e-2
    # U at the centre of the link, the platform at the world origin, link length L
    assert abs(series["x_u"][0] - case.initial.p_u[0]) < 1e-2
    assert abs(series["x_p"][0]) < 1e-3 and abs(series["y_p"][0]) < 1e-3
    assert abs(series["link_m"][0] - case.link.L) < 1e-2
    # the engagement then runs as in the world: r(0) = 100 m from the true platform
    assert abs(series["r"][0] - 100.0) < 1e-2
    assert s["link_length_max_error_m"] < 1e-2
