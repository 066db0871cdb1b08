"""Two independent PX4-like vehicles (coupling none, px4 response): track setpoints
deliver and hold the formation; |A-B| stays within 0.2 m of L throughout."""

from __future__ import annotations

from bridge_helpers import STATIONARY, cli_args

from tandem_cli.cmd_demo import fly_emulated


def test_track_holds_the_formation_with_free_px4_vehicles(tmp_path):
    args = cli_args("demo", "--coupling", "none", "--mode", "track", "--out", str(tmp_path))
    oc = fly_emulated(args, STATIONARY, "thetaL-90", tmp_path)
    s = oc.summary
    assert oc.delivered, oc.reason
    assert s["v_rel_final_mps"] < 0.2
    assert abs(s["landing_angle_error_deg"]) < 1.0 and abs(s["los_error_deg"]) < 0.5
    assert abs(s["link_error_deg"]) < 1.0
    assert s["link_length_max_error_m"] < 0.2
    assert s["terminal"]["touchdown_range_m"] < 0.1
    assert abs(s["terminal"]["touchdown_link_length_m"] - 2.0) < 0.2
