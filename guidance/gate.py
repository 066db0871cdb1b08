"""The terminal gate: may the formation descend onto the platform now? And the go-around.

The paper's guidance ends at the landing radius r_land (its laws are singular at r = 0);
beyond the paper, the descent onto the deck is allowed only while every check holds
(`evaluate`), re-checked every cycle of the descent:

    soft          relative speed |v_P - v_U| under the soft limit (0.2 m/s, docs/simulation.md)
    range         r = |p_P - p_U| under the gate radius (entry) / the abort radius (descent)
    (a descent is abandoned only at `angle_abort_deg` / `link_abort_deg`: hysteresis)
    landing_angle U's heading against the landing direction (theta_L for a stationary
                  platform, the platform's heading for a moving one) under 1 deg; on a
                  moving platform where a heading exists (|v_U| above
                  `min_heading_speed`), on a stationary one at entry only (the approach;
                  over the deck U is at rest)
    link          the link angle xi against xi_d under 1 deg (docs/simulation.md)
    los           the LOS error rho under its tolerance: stationary platform, entry only
    fresh         every state (A, B, platform) younger than `fresh_s`: a descent is never
                  flown on a state the safety timeout would still accept but is old

`TerminalGate` is the decision logic around it (pure: times and verdicts come in,
decisions go out). Phases:

    ALIGN    at the mission height over the platform, tracking it; descend when every
             entry check holds (that starts an attempt)
    DESCEND  every cycle every descent check; one fails -> the attempt is abandoned with
             that reason -> CLIMB (a go-around); contact -> CONTACT
    CLIMB    back to the mission height, still tracking; there -> ALIGN (a retry), or
             GIVE_UP once `max_attempts` were flown or the time budget is spent
    GIVE_UP  the caller ends in a commanded hold away from the deck, with the reason
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

ALIGN, DESCEND, CLIMB, CONTACT, GIVE_UP = "ALIGN", "DESCEND", "CLIMB", "CONTACT", "GIVE_UP"
CHECKS = ("soft", "range", "landing_angle", "link", "los", "fresh")


@dataclass(frozen=True)
class GateLimits:
    """Tolerances of the gate (SI units, degrees for angles)."""

    soft_speed: float = 0.2  # m/s, the soft landing (docs/simulation.md)
    r_gate: float = 0.1  # m: descent may start inside this range
    r_abort: float = 0.3  # m: a descent is abandoned outside this range
    angle_tol_deg: float = 1.0  # landing angle
    link_tol_deg: float = 1.0  # link angle
    los_tol_deg: float = 0.5  # LOS error, stationary
    fresh_s: float = 0.2  # s: every state younger than this
    entry_margin: float = 0.8  # entry needs v_rel < entry_margin * soft_speed
    # a descent is abandoned at these (hysteresis): the link controller's limit cycle
    # (docs/errata.md: about +-0.8 deg; measured over a 20 m/s platform about 2 deg, up to 3.6)
    # would otherwise abandon every descent; the touchdown is reported against 1 deg
    angle_abort_deg: float = 2.0
    link_abort_deg: float = 5.0
    min_heading_speed: float = 0.5  # m/s: below it U has no heading to judge

    def __post_init__(self) -> None:
        for name in (
            "soft_speed",
            "r_gate",
            "r_abort",
            "angle_tol_deg",
            "link_tol_deg",
            "los_tol_deg",
            "fresh_s",
            "min_heading_speed",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name}: must be finite and > 0 (got {v!r})")
        for name, tol in (("angle_abort_deg", "angle_tol_deg"), ("link_abort_deg", "link_tol_deg")):
            if not getattr(self, name) >= getattr(self, tol):
                raise ValueError(f"{name}: must be >= {tol} (got {getattr(self, name)!r})")
        if not (0.0 < self.entry_margin <= 1.0):
            raise ValueError(f"entry_margin: must be in (0, 1] (got {self.entry_margin!r})")
        if self.r_abort < self.r_gate:
            raise ValueError(f"r_abort: must be >= r_gate ({self.r_gate}) (got {self.r_abort})")


@dataclass(frozen=True)
class GateState:
    """What the gate judges, from the states predicted to the same instant."""

    r: float  # m, range U -> P
    v_rel: float  # m/s, |v_P - v_U|
    speed_u: float  # m/s, |v_U|
    landing_angle_err_deg: float | None  # U's heading against the landing direction; None:
    # not judged (a stationary platform's approach after the first attempt)
    link_err_deg: float  # xi - xi_d
    los_err_deg: float | None  # rho; None on a moving platform
    ages_s: dict[str, float]  # "A", "B", "platform" -> age of the state used
    stationary: bool


@dataclass(frozen=True)
class Verdict:
    checks: dict[str, bool]
    detail: dict[str, str]  # failed check -> why, in words

    @property
    def ok(self) -> bool:
        return all(self.checks.values())

    @property
    def failed(self) -> list[str]:
        return [k for k, ok in self.checks.items() if not ok]

    def reason(self) -> str:
        return "; ".join(self.detail[k] for k in self.failed)


def evaluate(s: GateState, lim: GateLimits, descent: bool) -> Verdict:
    """Every check of the gate (module docstring); `descent`: re-check during the descent
    (abort radius, the full soft limit) rather than entry (gate radius, with margin)."""
    checks: dict[str, bool] = {}
    detail: dict[str, str] = {}

    def put(name: str, ok: bool, why: str) -> None:
        checks[name] = bool(ok)
        if not ok:
            detail[name] = why

    v_lim = lim.soft_speed if descent else lim.entry_margin * lim.soft_speed
    put("soft", s.v_rel < v_lim, f"v_rel {s.v_rel:.3f} m/s >= {v_lim:.3f} m/s")
    r_lim = lim.r_abort if descent else lim.r_gate
    put("range", s.r < r_lim, f"range {s.r:.3f} m >= {r_lim:.3f} m")
    a_tol = lim.angle_abort_deg if descent else lim.angle_tol_deg
    l_tol = lim.link_abort_deg if descent else lim.link_tol_deg
    a = s.landing_angle_err_deg
    judge_heading = (
        a is not None
        and (s.stationary or s.speed_u >= lim.min_heading_speed)
        and not (descent and s.stationary)
    )
    put(
        "landing_angle",
        not judge_heading or abs(a) < a_tol,  # type: ignore[arg-type]
        f"landing angle error {a if a is not None else math.nan:.2f} deg (tolerance {a_tol:g})",
    )
    e = s.link_err_deg
    put(
        "link",
        abs(e) < l_tol,
        f"link error {e:.2f} deg (tolerance {l_tol:g})",
    )
    los = s.los_err_deg
    put(
        "los",
        los is None or descent or abs(los) < lim.los_tol_deg,
        f"LOS error {los if los is not None else math.nan:.2f} deg (tolerance {lim.los_tol_deg:g})",
    )
    old = {k: v for k, v in s.ages_s.items() if not (v < lim.fresh_s)}
    put(
        "fresh",
        not old,
        ", ".join(f"{k} state {v:.3f} s old" for k, v in old.items())
        + f" (descent needs < {lim.fresh_s:g} s)",
    )
    return Verdict(checks, detail)  # NaN fails every comparison above: never "ok"


@dataclass
class Attempt:
    n: int
    t_start_s: float
    t_end_s: float | None = None
    result: str = "flying"  # "flying" | "abandoned" | "contact"
    reason: str = ""
    min_height_m: float = math.inf

    def as_dict(self) -> dict[str, Any]:
        return {
            "n": self.n,
            "t_start_s": self.t_start_s,
            "t_end_s": self.t_end_s,
            "result": self.result,
            "reason": self.reason,
            "min_height_m": self.min_height_m if math.isfinite(self.min_height_m) else None,
        }


@dataclass(frozen=True)
class Decision:
    phase: str
    event: str | None = None  # something to log (an attempt started, abandoned, ...)
    level: str = "INFO"


@dataclass
class TerminalGate:
    """The go-around and retry logic (module docstring). Times in s on any one clock."""

    max_attempts: int = 3
    budget_s: float = 45.0
    phase: str = ALIGN
    attempts: list[Attempt] = field(default_factory=list)
    t_first_s: float | None = None
    give_up_reason: str = ""

    def __post_init__(self) -> None:
        if self.max_attempts < 1:
            raise ValueError(f"max_attempts: must be >= 1 (got {self.max_attempts})")
        if not (self.budget_s > 0.0):
            raise ValueError(f"budget_s: must be > 0 (got {self.budget_s!r})")

    @property
    def go_arounds(self) -> int:
        return sum(a.result == "abandoned" for a in self.attempts)

    def step(
        self,
        t_s: float,
        verdict: Verdict,
        height_m: float,
        at_mission_height: bool,
        final: frozenset[str] = frozenset(),
    ) -> Decision:
        """One cycle. `verdict`: the entry verdict in ALIGN, the descent verdict in
        DESCEND (the caller evaluates the one for the current phase); `height_m`: the
        formation's height above the deck; `final`: checks no waiting can change (a
        stationary platform's approach angles, judged once): failing one in ALIGN gives
        up at once rather than at the end of the budget."""
        if self.t_first_s is None:
            self.t_first_s = t_s
        spent = t_s - self.t_first_s
        if self.phase in (CONTACT, GIVE_UP):
            return Decision(self.phase)
        if self.phase == ALIGN:
            fixed = [k for k in verdict.failed if k in final]
            if fixed:
                return self._give_up(
                    f"gate: {', '.join(fixed)} outside tolerance, which no retry can change "
                    f"({'; '.join(verdict.detail[k] for k in fixed)})"
                )
            if spent > self.budget_s:
                return self._give_up(
                    f"gate: not cleared for descent within the {self.budget_s:g} s budget"
                    + (f" (now: {verdict.reason()})" if not verdict.ok else "")
                )
            if verdict.ok and at_mission_height:
                self.attempts.append(Attempt(len(self.attempts) + 1, t_s))
                self.phase = DESCEND
                return Decision(
                    DESCEND, f"attempt {len(self.attempts)}/{self.max_attempts}: descending"
                )
            return Decision(ALIGN)
        if self.phase == DESCEND:
            att = self.attempts[-1]
            att.min_height_m = min(att.min_height_m, height_m)
            why = verdict.reason() if not verdict.ok else ""
            if not why and spent > self.budget_s:
                why = f"time budget {self.budget_s:g} s spent"
            if why:
                att.t_end_s, att.result, att.reason = t_s, "abandoned", why
                self.phase = CLIMB
                return Decision(
                    CLIMB,
                    f"attempt {att.n} abandoned at {height_m:.2f} m above the deck: {why}; "
                    "going around (climbing to the mission height, tracking the platform)",
                    "WARN",
                )
            return Decision(DESCEND)
        # CLIMB
        if not at_mission_height:
            return Decision(CLIMB)
        if len(self.attempts) >= self.max_attempts:
            last = self.attempts[-1].reason
            return self._give_up(f"gate: {len(self.attempts)} attempt(s) abandoned (last: {last})")
        if spent > self.budget_s:
            return self._give_up(
                f"gate: time budget {self.budget_s:g} s spent after {len(self.attempts)} "
                f"attempt(s) (last: {self.attempts[-1].reason})"
            )
        self.phase = ALIGN
        return Decision(ALIGN, "back at the mission height: retrying the approach")

    def contact(self, t_s: float) -> None:
        """The vehicles touched the deck during the current attempt."""
        if self.attempts and self.attempts[-1].result == "flying":
            self.attempts[-1].t_end_s, self.attempts[-1].result = t_s, "contact"
            self.attempts[-1].min_height_m = 0.0
        self.phase = CONTACT

    def _give_up(self, reason: str) -> Decision:
        self.phase, self.give_up_reason = GIVE_UP, reason
        return Decision(GIVE_UP, reason + ": holding away from the deck", "WARN")

    def summary(self) -> dict[str, Any]:
        return {
            "phase": self.phase,
            "max_attempts": self.max_attempts,
            "budget_s": self.budget_s,
            "attempts": [a.as_dict() for a in self.attempts],
            "go_arounds": self.go_arounds,
            "give_up_reason": self.give_up_reason or None,
        }


@dataclass
class GateSmoother:
    """The gate's noisy quantities low-passed (time constant `tau_s`) where the states are
    GNSS estimates: the relative speed, the range, the link angle and a moving platform's
    landing-angle error (on PX4 SIH the GNSS-corrected relative position A-B is ~8 cm RMS
    off the truth: ~2 deg of a 2 m link). On PX4 SIH a formation hovering over the deck
    measured v_rel 0.20-0.23 m/s (past the 0.2 m/s soft limit) while the truth's was
    0.03-0.15 m/s, abandoning three descents in a row; over a 3 m/s platform the landing
    angle crossed its 2 deg abort for a sample where the truth's approach was 0.9 deg off."""

    tau_s: float = 0.5
    _v: dict[str, float] = field(default_factory=dict)

    def apply(self, s: GateState, dt: float) -> GateState:
        """`s` with v_rel, r, link_err_deg and landing_angle_err_deg replaced by their
        low-passed values (the first sample, or one after a gap in the angle, starts it)."""
        k = 1.0 - math.exp(-max(dt, 0.0) / self.tau_s)

        def lp(name: str, x: float | None) -> float | None:
            if x is None or not math.isfinite(x):
                self._v.pop(name, None)
                return x
            prev = self._v.get(name, x)
            self._v[name] = prev + k * (x - prev)
            return self._v[name]

        link = lp("link", s.link_err_deg)
        assert link is not None
        return replace(
            s,
            v_rel=lp("v_rel", s.v_rel),
            r=lp("r", s.r),
            link_err_deg=link,
            landing_angle_err_deg=s.landing_angle_err_deg
            if s.stationary
            else lp("angle", s.landing_angle_err_deg),
        )


@dataclass
class ApproachWindow:
    """A stationary platform's approach judged over a stretch of it, not at one instant.

    At delivery range (a few cm) U moves at centimetres per second: its heading and its
    line of sight are noise. Measured on PX4 SIH: -9.4 and -6.6 deg at delivery where the
    ground truth's approach was -0.05 deg off. So the samples of U's position while the
    range runs from `r_far` to `r_near` are kept, and the approach is

        landing angle  the direction of the straight line through them (least squares,
                       oriented from the first to the last): a position bias common to
                       the window does not turn it
        LOS            the mean line of sight over the part at `r_los` or more (an
                       estimate's bias b turns the LOS by about b / r)

    each against theta_d (the LOS from U to the platform, eq:thetaL)."""

    # the window: the last 3 m. A GNSS-corrected U is a few cm off the truth and each PX4
    # wanders a few cm about its reference; over a 1.2 m window that was 2-6 deg against
    # SIH's truth in five thetaL-90 flights (the reference's own track 0.2 deg), over 3 m
    # 0.4-1.9 deg (the same flights re-judged). The line of sight must have converged by
    # then: scenarios/px4-stationary.toml's beta2 0.3 has it within 0.1 deg at 3 m in all
    # four cases (at 0.1, thetaL-45 was still turning at 1.5 m)
    r_far: float = 3.0  # m
    r_near: float = 0.15  # m
    r_los: float = 1.0  # m
    min_span_m: float = 0.6  # a shorter stretch is not judged (None)
    _pts: list[tuple[float, float, float, float]] = field(default_factory=list)

    def add(self, p_u: Any, p_p: Any) -> None:
        """One sample of U's and the platform's horizontal positions (m)."""
        ux, uy, px, py = float(p_u[0]), float(p_u[1]), float(p_p[0]), float(p_p[1])
        r = math.hypot(px - ux, py - uy)
        if self.r_near <= r <= self.r_far and all(map(math.isfinite, (ux, uy, px, py))):
            self._pts.append((ux, uy, px, py))

    def judged(self, theta_d: float) -> tuple[float, float] | None:
        """(landing-angle error, LOS error) in degrees, or None when the samples span
        less than `min_span_m`."""
        if len(self._pts) < 3:
            return None
        a = [(ux, uy) for ux, uy, _, _ in self._pts]
        (x0, y0), (x1, y1) = a[0], a[-1]
        if math.hypot(x1 - x0, y1 - y0) < self.min_span_m:
            return None
        mx, my = sum(x for x, _ in a) / len(a), sum(y for _, y in a) / len(a)
        sxx = sum((x - mx) ** 2 for x, _ in a)
        syy = sum((y - my) ** 2 for _, y in a)
        sxy = sum((x - mx) * (y - my) for x, y in a)
        phi = 0.5 * math.atan2(2.0 * sxy, sxx - syy)  # the principal direction
        if math.cos(phi) * (x1 - x0) + math.sin(phi) * (y1 - y0) < 0.0:
            phi += math.pi
        far = [q for q in self._pts if math.hypot(q[2] - q[0], q[3] - q[1]) >= self.r_los]
        use = far or self._pts
        c = sum((px - ux) / math.hypot(px - ux, py - uy) for ux, uy, px, py in use)
        s = sum((py - uy) / math.hypot(px - ux, py - uy) for ux, uy, px, py in use)
        los = math.atan2(s, c)

        def err(x: float) -> float:
            return math.degrees((x - theta_d + math.pi) % (2.0 * math.pi) - math.pi)

        return err(phi), err(los)


@dataclass
class ContactWatch:
    """One vehicle's contact with the deck, from what it measures (beyond the paper).

    In contact when it reports itself landed, when it is within `touch_height_m` of the
    deck as the platform's altitude puts it (0: not judged), or when it has stopped
    descending: moving down slower than `still_mps`, or reading a climb, for `hold_s`
    while its altitude reference is `push_m` or more below it, within `stop_band_m` of
    the deck (where the height is known). That finds a deck higher than the altitudes
    say, and counts a climb because, pressed onto SIH's ground, PX4's vertical estimate
    wanders 0.3-0.6 m up at ~0.3 m/s and back (measured against SIH's truth): a rule
    asking for standing still found one contact 26 s late and missed one for 30 s. The
    deck's height in a vehicle's frame comes through two GNSS altitudes (the platform's
    and the vehicle's EKF origin), and on PX4 SIH the origin's altitude alone was 0.41 m
    off. A deck lower than they say is met after the contact at its altitude: the
    landing goes on at the landing speed until the vehicle has stopped (the caller
    watches that with a second watch, `touch_height_m` 0).
    Also in contact, where its altitude is given, when it has crept: less than `creep_m`
    down over `creep_s`, pushed all along. On SIH's ground PX4's estimate also read a
    descent of 0.1-0.26 m/s for 10 s while its altitude stood within 0.2 m, so no speed
    rule fired.
    Its vertical speed at contact is the fastest descent over the `window_s` before it
    last descended (a climb read before the push counted is not the contact's speed),
    or, when it crept, before the creeping window.
    The band: after a go-around a vehicle climbing back that is sent down again passes
    through zero vertical speed metres above the deck, which the emulator's rigid pair
    once read as contact 5.1 m up."""

    touch_height_m: float = 0.02
    push_m: float = 0.04  # under the flare's lead (bridge.terminal.FLARE_LEAD_M)
    still_mps: float = 0.05
    hold_s: float = 0.3
    window_s: float = 0.5
    stop_band_m: float = 1.0  # the flare (bridge.terminal.FLARE_M): a deck 0.41 m off is in it
    # creeping: less than creep_m down in creep_s, pushed all along; in the flare on PX4 SIH
    # the estimate made at least 0.159 m per 1.5 s (four descents; the truth 0.4-0.5 m)
    creep_s: float = 1.5
    creep_m: float = 0.05
    t_contact_s: float | None = None
    vz_contact_mps: float = math.nan  # down positive
    how: str = ""
    _still_since: float | None = None
    _last_down_t: float | None = None  # the last sample moving down at still_mps or more
    _recent: deque[tuple[float, float]] = field(default_factory=deque)
    _downs: deque[tuple[float, float]] = field(default_factory=deque)  # (t, down) pushed

    @property
    def in_contact(self) -> bool:
        return self.t_contact_s is not None

    def update(
        self, t_s: float, height_m: float, vz_down_mps: float, push_m: float, landed: bool,
        down_m: float = math.nan,
    ) -> bool:  # fmt: skip
        """One sample (height above the deck, vertical speed down positive, how far the
        altitude reference is below the vehicle, the vehicle's altitude NED down where
        known); True once in contact (it stays so)."""
        if self.in_contact:
            return True
        keep = self.window_s + max(self.hold_s, self.creep_s) + 2.0
        self._recent.append((t_s, vz_down_mps))
        while self._recent and self._recent[0][0] < t_s - keep:
            self._recent.popleft()
        if vz_down_mps >= self.still_mps:
            self._last_down_t = t_s
        near = not math.isfinite(height_m) or height_m < self.stop_band_m
        pushed = push_m >= self.push_m and near
        stopped = vz_down_mps < self.still_mps and pushed
        if not stopped or self._still_since is None:
            self._still_since = t_s if stopped else None
        crept = self._crept(t_s, down_m, pushed)
        where = (
            f"{height_m:.2f} m above the deck's altitude"
            if math.isfinite(height_m)
            else "against the ground"  # the landing's watch: no height judged
        )
        how, t_ref, creeping = "", t_s, False  # t_ref: when it stopped
        if landed:
            how = "reported landed"
        elif abs(height_m) < self.touch_height_m:
            how = f"within {self.touch_height_m:g} m of the deck's altitude"
        elif self._still_since is not None and t_s - self._still_since >= self.hold_s:
            how, t_ref = f"stopped descending {where}", self._still_since
        elif crept is not None:
            how = f"{crept:.3f} m down in {self.creep_s:g} s while pushed, {where}"
            t_ref, creeping = t_s - self.creep_s, True  # it stopped making way then
        if not how:
            return False
        if not creeping and self._last_down_t is not None:
            t_ref = min(t_ref, self._last_down_t)
        finite = [(t, v) for t, v in self._recent if math.isfinite(v)]
        vz = [v for t, v in finite if t_ref - self.window_s <= t <= t_ref] or [v for _, v in finite]
        self.t_contact_s, self.how = t_s, how
        self.vz_contact_mps = max(vz) if vz else math.nan
        return True

    def _crept(self, t_s: float, down_m: float, pushed: bool) -> float | None:
        """How far down the vehicle went over the last `creep_s`, pushed all along, when
        that is under `creep_m`; else None (not known, not pushed, or making way)."""
        if not (pushed and math.isfinite(down_m)):
            self._downs.clear()
            return None
        self._downs.append((t_s, down_m))
        while len(self._downs) > 1 and self._downs[1][0] <= t_s - self.creep_s:
            self._downs.popleft()
        t0, d0 = self._downs[0]
        if t_s - t0 < self.creep_s:
            return None
        made = down_m - d0
        return made if made < self.creep_m else None


def on_deck_position(
    touched: np.ndarray, deck_at_touch: np.ndarray, deck_now: np.ndarray
) -> np.ndarray:
    """Where a vehicle in contact with the deck is (beyond the paper): where it touched,
    carried horizontally with the deck since. Standing on the ground an estimate drifts
    while the vehicle stands still (PX4 SIH: two vehicles on the deck read 2.06 -> 2.50 m
    apart within 4 s), so the link and geofence checks take this instead."""
    out = np.array(touched, dtype=float)
    out[:2] += np.asarray(deck_now, dtype=float)[:2] - np.asarray(deck_at_touch, dtype=float)[:2]
    return out


@dataclass(frozen=True)
class Touchdown:
    """The contact as the vehicles measured it: soft or not."""

    v_rel: float  # m/s, |v_P - v_U| from the contact sample
    r: float  # m
    soft: bool
    reason: str


def judge_touchdown(
    v_rel: float, r: float, soft_speed: float, r_tol: float,
    vz: float = 0.0, soft_vertical: float = math.inf,
) -> Touchdown:  # fmt: skip
    """A touchdown is soft when the horizontal relative speed the vehicles measured at
    contact is under the soft limit and their descent onto the deck (`vz`, the faster
    of the two) under `soft_vertical`; a hard one is a failure in every report, never
    "complete". The range is reported (and judged against `r_tol` by the caller)."""
    why = []
    if not (math.isfinite(v_rel) and v_rel < soft_speed):
        why.append(f"v_rel {v_rel:.3f} m/s at contact (soft limit {soft_speed:g} m/s)")
    if not (math.isfinite(vz) and vz < soft_vertical):
        why.append(f"descending {vz:.3f} m/s at contact (soft limit {soft_vertical:g} m/s)")
    reason = ("hard touchdown: " + "; ".join(why)) if why else ""
    return Touchdown(float(v_rel), float(r), not why, reason)
