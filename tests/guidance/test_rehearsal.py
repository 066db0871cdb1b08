"""The mission rehearsed in the reference simulator before take-off (guidance.rehearsal).

px4-maneuvering M3 as it first was (platform capped at 3 m/s) passes every envelope bound
and still does not close in time (U circles the turning platform, every limit saturated:
PX4 SIH timed out at 150 s); M1 of the same file delivers. The rehearsal must tell them
apart at the same budget. Every case the file now has passes it."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from guidance.envelope import check_mission
from guidance.platform import Maneuver
from guidance.rehearsal import DEFAULT_MARGIN, Rehearsal, rehearse
from guidance.scenarios import load_scenario

MANEUVERING = load_scenario("scenarios/px4-maneuvering.toml")
BUDGET_S = 100.0  # M1 delivers at ~47 s, M3 at ~141 s: both decided within this


def test_m3_is_refused_and_m1_flies_at_the_same_budget() -> None:
    m1 = MANEUVERING.case("M1")
    m3 = replace(MANEUVERING.case("M3"), maneuver=Maneuver(0.75, 0.25, 3.0))
    for c in (m1, m3):  # both pass the envelope's bounds: the rehearsal is what sees M3
        check_mission(c.envelope, c.maneuver.speed_cap, c.a_p_max)
    r1 = rehearse(m1, t_budget_s=BUDGET_S)
    assert r1.ok, r1.text()
    assert r1.t_pred_s is not None and 35.0 < r1.t_pred_s < DEFAULT_MARGIN * BUDGET_S
    assert r1.soft and r1.refusal() is None
    assert r1.text().startswith("rehearsal: M1 delivers after")
    r3 = rehearse(m3, t_budget_s=BUDGET_S)
    assert not r3.ok and r3.t_pred_s is None and r3.outcome != "landed"
    why = r3.refusal()
    assert why is not None and "does not deliver" in why and "100 s" in why, why
    # the limit cycle shows as saturation: most of the time at the limit, M1 well under
    assert r3.saturated > 0.75 > 0.5 > r1.saturated
    d = r3.as_dict()
    assert d["ok"] is False and d["refusal"] == why and d["t_budget_s"] == BUDGET_S


def test_a_delivery_too_close_to_the_time_out_is_refused_with_the_numbers() -> None:
    """The verdict alone: delivered at 46.6 s fits 0.7 x 150 s, not 0.7 x 60 s."""
    fits = Rehearsal("M1", "landed", 46.6, 150.0, 0.7, True, 0.4)
    assert fits.ok and fits.allowed_s == pytest.approx(105.0)
    late = Rehearsal("M1", "landed", 46.6, 60.0, 0.7, True, 0.4)
    why = late.refusal()
    assert why is not None and "46.6 s" in why and "42.0 s" in why and "60 s" in why, why
    hard = Rehearsal("M1", "landed", 46.6, 150.0, 0.7, False, 0.4)
    assert "lands hard" in (hard.refusal() or "")
    never = Rehearsal("M3", "timeout", None, 150.0, 0.7, False, 0.83)
    assert "does not deliver" in (never.refusal() or "") and "83 %" in never.text()


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"margin": 0.0}, "margin"),
        ({"margin": 1.5}, "margin"),
        ({"margin": math.nan}, "margin"),
        ({"t_budget_s": -1.0}, "t_budget_s"),
        ({"t_budget_s": math.inf}, "t_budget_s"),
    ],
)
def test_bad_rehearsal_settings_name_the_field(kw: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        rehearse(MANEUVERING.case("M1"), **kw)
