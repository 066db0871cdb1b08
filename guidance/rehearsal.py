"""The mission rehearsed before take-off: can this guidance, at these limits, deliver in time?

The envelope check (`guidance.envelope`) compares bounds: U may fly faster and accelerate
harder than the platform. It cannot see a mission that passes every bound and still does
not close: on `px4-maneuvering` M3 (a 3 m/s platform turning at 0.75 m/s^2, a 12 m circle)
U, held to 4.5 m/s and 2 m/s^2, circles the platform at its turn rate 12-16 m away with
every limit saturated. The reference simulator shows the same thing (delivery after 141 s,
the acceleration saturated 83 % of the time), the emulator got out after 145 s, PX4 SIH did
not within the scenario's 150 s.

So the mission is flown first in the reference simulator (`guidance.sim.simulate`: the
equivalent agent U and the link from the scenario's initial state, the laws, the
saturations of `guidance.limits`, ideal actuation) with the limits the vehicles will fly,
and judged against its time-out:

    t_pred <= margin * t_max        (margin = DEFAULT_MARGIN unless given)

The margin is for the real vehicles being slower than the reference: measured on PX4 SIH
(stock parameters, one flight per case, judged from the engagement), the deliveries took
0.7-1.36 times the reference simulator's time (px4-stationary thetaL-180: 67.3 s against
49.4 s; px4-maneuvering M4: 59.3 s against 57.2 s). A mission that does not land in the
simulator at all, or lands hard, is refused whatever the margin.

Pure: no I/O, no clock. The rehearsal of one case costs about 35 us per simulated step
(1.7 s for a 50 s engagement at dt = 0.01 s on this project's 2-core reference machine).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

from guidance.limits import Limits
from guidance.scenarios import Case
from guidance.sim import simulate

DEFAULT_MARGIN = 0.7  # share of the time-out the rehearsed delivery may take


@dataclass(frozen=True)
class Rehearsal:
    """What the reference simulator predicts for one mission, and the verdict.

    t_pred_s: the simulated delivery time from the engagement (None: not delivered);
    t_budget_s: the mission's time-out; margin: share of it the delivery may take;
    saturated: fraction of the simulated time the agent's acceleration was at its limit
    (radial or tangential, `limit_active_fraction`)."""

    case: str
    outcome: str
    t_pred_s: float | None
    t_budget_s: float
    margin: float
    soft: bool
    saturated: float

    @property
    def allowed_s(self) -> float:
        """The latest predicted delivery the mission may have."""
        return self.margin * self.t_budget_s

    @property
    def ok(self) -> bool:
        return self.refusal() is None

    def refusal(self) -> str | None:
        """Why the mission is refused (None: it may fly), with the numbers."""
        sat = f"acceleration at its limit {100 * self.saturated:.0f} % of the time"
        if self.t_pred_s is None:
            return (
                f"rehearsal: {self.case} does not deliver in the reference simulator within "
                f"{self.t_budget_s:g} s (outcome {self.outcome}; {sat})"
            )
        if not self.soft:
            return f"rehearsal: {self.case} lands hard in the reference simulator ({sat})"
        if self.t_pred_s > self.allowed_s:
            return (
                f"rehearsal: {self.case} delivers after {self.t_pred_s:.1f} s in the reference "
                f"simulator, over {self.margin:g} of its {self.t_budget_s:g} s time-out "
                f"({self.allowed_s:.1f} s: real vehicles took up to 1.36 times the "
                f"simulator's time); {sat}"
            )
        return None

    def text(self) -> str:
        """One line for the events."""
        why = self.refusal()
        if why is not None:
            return why
        assert self.t_pred_s is not None
        return (
            f"rehearsal: {self.case} delivers after {self.t_pred_s:.1f} s in the reference "
            f"simulator (allowed {self.allowed_s:.1f} s of the {self.t_budget_s:g} s "
            f"time-out; acceleration at its limit {100 * self.saturated:.0f} % of the time)"
        )

    def as_dict(self) -> dict[str, Any]:
        return {
            "case": self.case,
            "outcome": self.outcome,
            "t_pred_s": self.t_pred_s,
            "t_budget_s": self.t_budget_s,
            "margin": self.margin,
            "allowed_s": self.allowed_s,
            "soft": self.soft,
            "saturated_fraction": self.saturated,
            "ok": self.ok,
            "refusal": self.refusal(),
        }


def rehearse(
    case: Case,
    limits: Limits | None = None,
    t_budget_s: float | None = None,
    margin: float = DEFAULT_MARGIN,
) -> Rehearsal:
    """Fly `case` (at `limits`, default its own) in the reference simulator up to the
    mission's time-out `t_budget_s` (default the case's t_max) and judge it."""
    if not (math.isfinite(margin) and 0.0 < margin <= 1.0):
        raise ValueError(f"margin: must be in (0, 1] (got {margin!r})")
    budget = case.sim.t_max if t_budget_s is None else float(t_budget_s)
    if not (math.isfinite(budget) and budget > 0.0):
        raise ValueError(f"t_budget_s: must be finite and > 0 (got {t_budget_s!r})")
    flown = replace(case, limits=limits if limits is not None else case.limits)
    if budget != case.sim.t_max:
        flown = replace(flown, sim=replace(case.sim, t_max=max(budget, case.sim.dt)))
    s = simulate(flown, record=False).summary
    frac = s.get("limit_active_fraction", {})
    saturated = max(float(frac.get("radial", 0.0)), float(frac.get("tangential", 0.0)))
    t_land = s["t_land_s"]
    return Rehearsal(
        case=case.name,
        outcome=str(s["outcome"]),
        t_pred_s=None if t_land is None else float(t_land),
        t_budget_s=budget,
        margin=margin,
        soft=bool(s["soft"]) if t_land is not None else False,
        saturated=saturated,
    )
