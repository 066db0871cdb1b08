"""The service refuses, before the arming, a mission its rehearsal does not deliver in
time (guidance.rehearsal), and says so in the reason and the summary."""

from __future__ import annotations

from bridge_helpers import MANEUVERING, case_of, fly_in_process


def test_a_mission_the_rehearsal_cannot_deliver_is_refused_on_the_ground(tmp_path) -> None:
    # paper M1 delivers after ~34 s in the reference simulator: not within 0.7 x 20 s
    case = case_of(MANEUVERING, "M1", "smooth")
    fl = fly_in_process(case, tmp_path, airborne=False, rehearsal="on", t_max_s=20.0, end="land")
    oc = fl.outcome
    assert not oc.delivered
    assert oc.reason.startswith("preflight: rehearsal: M1"), oc.reason
    assert "--rehearsal off" in oc.reason
    r = oc.summary["rehearsal"]  # what the refusal stood on, kept in the summary
    assert r["ok"] is False and r["t_budget_s"] == 20.0 and r["refusal"] in oc.reason, r
    for i in (0, 1):  # never armed, still on the ground
        t = fl.emu.truth(i)
        assert not t.armed and t.on_ground, t
