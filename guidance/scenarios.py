"""Scenarios: TOML files in `scenarios/`, parsed into validated, frozen dataclasses.

A file holds the common settings at the top level and a list ``[[cases]]``; each case
may override any table (``[cases.agent]``, ``[cases.maneuver]``, ...) and sets its
``name`` and, on a stationary platform, ``landing_angle_deg``. Angles are in degrees in
files and radians inside. Any error names the file, the field and the rule it broke.
`parse_scenario` is pure; `load_scenario` is the package's single file read.
"""

from __future__ import annotations

import copy
import math
import tomllib
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from guidance.baseline import BaselineGains
from guidance.gains import Gains, SmoothLayers
from guidance.laws import LAWS
from guidance.limits import SCHEMES, Envelope, Limits
from guidance.platform import Maneuver
from guidance.shipped import not_shipped_hint, resolve

KINDS = ("stationary", "maneuvering")
TABLES = (
    "agent", "platform", "link", "limits", "gains", "smooth", "sim", "maneuver", "baseline",
)  # fmt: skip
TOP_KEYS = {"name", "description", "kind", "law", "cases", *TABLES}
CASE_KEYS = {"name", "landing_angle_deg", "law", "description", *TABLES}


class ScenarioError(ValueError):
    """A scenario file or table broke a rule; the message names file, field and rule."""


@dataclass(frozen=True)
class LinkGeometry:
    """The rigid link: length L (m), U's position sigma on it, desired angle xi_d (rad)."""

    L: float = 2.0
    sigma: float = 0.5
    xi_d: float = math.radians(90.0)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.L) and self.L > 0.0):
            raise ValueError(f"length_m: must be finite and > 0 (got {self.L!r})")
        if not (0.0 <= self.sigma <= 1.0):
            raise ValueError(f"sigma: must be in [0, 1] (got {self.sigma!r})")
        if not math.isfinite(self.xi_d):
            raise ValueError(f"xi_d_deg: must be finite (got {self.xi_d!r})")


@dataclass(frozen=True)
class SimSettings:
    """Reference-simulation settings (docs/simulation.md)."""

    dt: float = 0.01  # s, the paper's Ts
    t_max: float = 150.0  # s, time-out
    r_land: float = 0.01  # m, landed when r < r_land
    soft_speed: float = 0.2  # m/s, soft if the relative speed is below

    def __post_init__(self) -> None:
        for name, key in (("dt", "dt_s"), ("t_max", "t_max_s"), ("r_land", "r_land_m")):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{key}: must be finite and > 0 (got {v!r})")
        if not (math.isfinite(self.soft_speed) and self.soft_speed > 0.0):
            raise ValueError(f"soft_speed_mps: must be finite and > 0 (got {self.soft_speed!r})")
        if self.dt > self.t_max:
            raise ValueError(f"dt_s: must be <= t_max_s (got {self.dt} > {self.t_max})")


@dataclass(frozen=True, eq=False)
class Initial:
    """Initial state in the paper frame (m, m/s, rad, rad/s)."""

    p_u: np.ndarray
    v_u: np.ndarray
    xi: float
    omega: float
    p_p: np.ndarray
    v_p: np.ndarray

    def as_dict(self) -> dict[str, Any]:
        return {
            "p_u_m": [float(x) for x in self.p_u],
            "v_u_mps": [float(x) for x in self.v_u],
            "xi_deg": math.degrees(self.xi),
            "omega_dps": math.degrees(self.omega),
            "p_p_m": [float(x) for x in self.p_p],
            "v_p_mps": [float(x) for x in self.v_p],
        }


@dataclass(frozen=True, eq=False)
class Case:
    """One engagement: everything a run needs, validated."""

    scenario: str
    name: str
    kind: str
    law: str
    landing_angle: float  # theta_L, rad (0 on a maneuvering platform)
    initial: Initial
    link: LinkGeometry = field(default_factory=LinkGeometry)
    limits: Limits = field(default_factory=Limits)
    scheme: str = "radial_priority"
    gains: Gains = field(default_factory=Gains)
    layers: SmoothLayers = field(default_factory=SmoothLayers)
    baseline: BaselineGains = field(default_factory=BaselineGains)  # law = "baseline" only
    maneuver: Maneuver = field(default_factory=lambda: Maneuver(0.0, 0.0))
    sim: SimSettings = field(default_factory=SimSettings)
    description: str = ""

    @property
    def theta_d(self) -> float:
        """Desired LOS angle, eq:thetad: theta_d = -theta_L (stationary platform)."""
        return -self.landing_angle

    @property
    def a_p_max(self) -> float:
        """Bound of the platform's acceleration (a_pr_max = a_ptheta_max)."""
        return self.maneuver.magnitude if self.kind == "maneuvering" else 0.0

    @property
    def envelope(self) -> Envelope:
        return self.limits.envelope(self.link.L, self.link.sigma)

    def with_law(self, law: str) -> Case:
        if law not in LAWS:
            raise ValueError(f"law: must be one of {LAWS} (got {law!r})")
        return replace(self, law=law)

    def params(self) -> dict[str, Any]:
        """Every gain and limit used (the summary's `params`)."""
        out: dict[str, Any] = {
            "kind": self.kind,
            "law": self.law,
            "landing_angle_deg": math.degrees(self.landing_angle),
            "gains": self.gains.as_dict(),
            "limits": self.limits.as_dict(),
            "envelope": self.envelope.as_dict(),
            "scheme": self.scheme,
            "link": {
                "length_m": self.link.L,
                "sigma": self.link.sigma,
                "xi_d_deg": math.degrees(self.link.xi_d),
            },
            "sim": asdict(self.sim),
            "initial": self.initial.as_dict(),
        }
        if self.law == "smooth":
            out["smooth"] = self.layers.as_dict()
        if self.law == "baseline":
            out["baseline"] = self.baseline.as_dict()
        if self.kind == "maneuvering":
            out["maneuver"] = self.maneuver.as_dict()
        return out


@dataclass(frozen=True, eq=False)
class Scenario:
    name: str
    description: str
    cases: tuple[Case, ...]

    def case(self, name: str) -> Case:
        for c in self.cases:
            if c.name == name:
                return c
        names = ", ".join(c.name for c in self.cases)
        raise ScenarioError(f"{self.name}: no case named {name!r} (cases: {names})")


# ---------------------------------------------------------------------------------------
# parsing


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


class _Table:
    """Reads typed fields from one TOML table and remembers which keys were used."""

    def __init__(self, data: Any, where: str) -> None:
        if data is None:
            data = {}
        if not isinstance(data, dict):
            raise ScenarioError(f"{where}: must be a table")
        self.data, self.where, self.used = data, where, set()

    def num(self, key: str, default: float | None = None, rule: str = "") -> float:
        self.used.add(key)
        if key not in self.data:
            if default is None:
                raise ScenarioError(f"{self.where}.{key}: is required")
            return default
        v = self.data[key]
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ScenarioError(f"{self.where}.{key}: must be a number (got {v!r})")
        v = float(v)
        if math.isnan(v) or (math.isinf(v) and rule != "inf-ok"):
            raise ScenarioError(f"{self.where}.{key}: must be finite (got {v!r})")
        if rule in (">0", "inf-ok") and not v > 0.0:
            raise ScenarioError(f"{self.where}.{key}: must be > 0 (got {v!r})")
        if rule == ">=0" and v < 0.0:
            raise ScenarioError(f"{self.where}.{key}: must be >= 0 (got {v!r})")
        return v

    def vec2(self, key: str) -> np.ndarray | None:
        self.used.add(key)
        if key not in self.data:
            return None
        v = self.data[key]
        ok = isinstance(v, list) and len(v) == 2
        ok = ok and all(isinstance(x, int | float) and not isinstance(x, bool) for x in v)
        if not ok or not all(math.isfinite(float(x)) for x in v):
            raise ScenarioError(f"{self.where}.{key}: must be a list of two finite numbers")
        return np.array([float(v[0]), float(v[1])])

    def text(self, key: str, default: str, choices: tuple[str, ...] | None = None) -> str:
        self.used.add(key)
        v = self.data.get(key, default)
        if not isinstance(v, str):
            raise ScenarioError(f"{self.where}.{key}: must be a string (got {v!r})")
        if choices is not None and v not in choices:
            raise ScenarioError(f"{self.where}.{key}: must be one of {choices} (got {v!r})")
        return v

    def done(self) -> None:
        extra = sorted(set(self.data) - self.used)
        if extra:
            raise ScenarioError(f"{self.where}.{extra[0]}: unknown field")


def _dataclass_from(cls: type, table: _Table, names: dict[str, str] | None = None) -> Any:
    """Build `cls` from numeric fields of the table (TOML key -> field name map)."""
    kwargs: dict[str, float] = {}
    defaults = cls()
    names = names or {f: f for f in asdict(defaults)}
    for key, fname in names.items():
        kwargs[fname] = table.num(key, float(getattr(defaults, fname)))
    table.done()
    try:
        return cls(**kwargs)
    except ValueError as exc:
        msg = str(exc)
        for key, fname in names.items():  # name the file's key, not the field behind it
            if key != fname and msg.startswith(f"{fname}:"):
                msg = key + msg[len(fname) :]
        raise ScenarioError(f"{table.where}.{msg}") from None


def _vec_polar(speed: float, heading_deg: float) -> np.ndarray:
    h = math.radians(heading_deg)
    return np.array([speed * math.cos(h), speed * math.sin(h)])


def _parse_case(raw: dict[str, Any], where: str, scenario: str, top_kind: str) -> Case:
    unknown = sorted(set(raw) - CASE_KEYS - {"kind"})
    if unknown:
        raise ScenarioError(f"{where}.{unknown[0]}: unknown field")
    t = _Table(raw, where)
    name = t.text("name", "")
    if not name:
        raise ScenarioError(f"{where}.name: is required")
    kind = t.text("kind", top_kind, KINDS)
    law = t.text("law", "paper", LAWS)
    description = t.text("description", "")

    plat = _Table(raw.get("platform"), f"{where}.platform")
    p_p = plat.vec2("position_m")
    p_p = np.zeros(2) if p_p is None else p_p
    v_p = _vec_polar(plat.num("speed_mps", 0.0, ">=0"), plat.num("heading_deg", 0.0))
    plat.done()

    ag = _Table(raw.get("agent"), f"{where}.agent")
    p_u = ag.vec2("position_m")
    if p_u is None:
        rng = ag.num("range_m", None, ">0")
        los = math.radians(ag.num("los_deg", None))
        p_u = p_p - rng * np.array([math.cos(los), math.sin(los)])
    elif "range_m" in ag.data or "los_deg" in ag.data:
        raise ScenarioError(f"{where}.agent.position_m: give either position_m or range_m/los_deg")
    v_u = _vec_polar(ag.num("speed_mps", 0.0, ">=0"), ag.num("heading_deg", 0.0))
    ag.done()

    lk = _Table(raw.get("link"), f"{where}.link")
    length, sigma = lk.num("length_m", 2.0, ">0"), lk.num("sigma", 0.5)
    xi_d = math.radians(lk.num("xi_d_deg", 90.0))
    try:
        link = LinkGeometry(L=length, sigma=sigma, xi_d=xi_d)
    except ValueError as exc:
        raise ScenarioError(f"{where}.link.{exc}") from None
    xi0 = math.radians(lk.num("xi0_deg", 145.0))
    omega0 = math.radians(lk.num("omega0_dps", 0.0))
    lk.done()
    if float(np.hypot(*(p_u - p_p))) == 0.0:
        raise ScenarioError(f"{where}.agent: U must not start on the platform (r(0) = 0)")

    lim = _Table(raw.get("limits"), f"{where}.limits")
    scheme = lim.text("scheme", "radial_priority", tuple(SCHEMES))
    limits = _dataclass_from(
        Limits,
        lim,
        {
            "v_max_mps": "v_max",
            "a_max_mps2": "a_max",
            "k_M": "k_M",
            "k_alpha": "k_alpha",
            "k_omega": "k_omega",
        },
    )
    gains = _dataclass_from(Gains, _Table(raw.get("gains"), f"{where}.gains"))
    layers = _dataclass_from(SmoothLayers, _Table(raw.get("smooth"), f"{where}.smooth"))
    baseline = _dataclass_from(BaselineGains, _Table(raw.get("baseline"), f"{where}.baseline"))
    sim_t = _Table(raw.get("sim"), f"{where}.sim")
    sim = _dataclass_from(
        SimSettings,
        sim_t,
        {"dt_s": "dt", "t_max_s": "t_max", "r_land_m": "r_land", "soft_speed_mps": "soft_speed"},
    )
    man_t = _Table(raw.get("maneuver"), f"{where}.maneuver")
    maneuver = Maneuver(
        lateral=man_t.num("lateral_mps2", 0.0),
        longitudinal=man_t.num("longitudinal_mps2", 0.0),
        speed_cap=man_t.num("speed_cap_mps", 20.0, "inf-ok"),
    )
    man_t.done()

    if kind == "stationary":
        theta_L = math.radians(t.num("landing_angle_deg", None))
        if float(np.hypot(*v_p)) != 0.0 or maneuver.magnitude != 0.0:
            raise ScenarioError(
                f"{where}.platform: a stationary platform must have speed 0 and no maneuver"
            )
    else:
        theta_L = math.radians(t.num("landing_angle_deg", 0.0))
        if theta_L != 0.0:
            raise ScenarioError(
                f"{where}.landing_angle_deg: must be 0 on a maneuvering platform "
                "(the only feasible landing angle, eq:theta_L_maneuvering)"
            )
        if float(np.hypot(*v_p)) <= 0.0:
            raise ScenarioError(
                f"{where}.platform.speed_mps: must be > 0 on a maneuvering platform"
            )
        try:
            gains.check_maneuver(maneuver.magnitude)
        except ValueError as exc:
            raise ScenarioError(f"{where}.gains.{exc}") from None
    try:
        envelope = limits.envelope(link.L, link.sigma)
    except ValueError as exc:
        raise ScenarioError(f"{where}.limits.{exc}") from None
    if float(np.hypot(*v_u)) > envelope.v_u_max:
        raise ScenarioError(
            f"{where}.agent.speed_mps: must be <= the equivalent agent's limit "
            f"{envelope.v_u_max:.4g} m/s"
        )
    if abs(omega0) > envelope.omega_max:
        raise ScenarioError(
            f"{where}.link.omega0_dps: must be <= {math.degrees(envelope.omega_max):.4g} deg/s"
        )
    return Case(
        scenario=scenario,
        name=name,
        kind=kind,
        law=law,
        landing_angle=theta_L,
        initial=Initial(p_u=p_u, v_u=v_u, xi=xi0, omega=omega0, p_p=p_p, v_p=v_p),
        link=link,
        limits=limits,
        scheme=scheme,
        gains=gains,
        layers=layers,
        baseline=baseline,
        maneuver=maneuver,
        sim=sim,
        description=description,
    )


def scenario_from_dict(data: dict[str, Any], source: str) -> Scenario:
    """Build a Scenario from an already-parsed TOML document (see module docstring)."""
    unknown = sorted(set(data) - TOP_KEYS)
    if unknown:
        raise ScenarioError(f"{source}: {unknown[0]}: unknown field")
    name = data.get("name", Path(source).stem)
    if not isinstance(name, str) or not name:
        raise ScenarioError(f"{source}: name: must be a non-empty string")
    kind = data.get("kind", "stationary")
    if kind not in KINDS:
        raise ScenarioError(f"{source}: kind: must be one of {KINDS} (got {kind!r})")
    raw_cases = data.get("cases")
    if not isinstance(raw_cases, list) or not raw_cases:
        raise ScenarioError(f"{source}: cases: at least one [[cases]] table is required")
    base = {k: v for k, v in data.items() if k in TABLES or k == "law"}
    cases = []
    seen: set[str] = set()
    for i, raw in enumerate(raw_cases):
        if not isinstance(raw, dict):
            raise ScenarioError(f"{source}: cases[{i}]: must be a table")
        merged = _merge(base, raw)
        where = f"{source}: cases[{i}]"
        c = _parse_case(merged, where, name, kind)
        if c.name in seen:
            raise ScenarioError(f"{where}.name: must be unique (duplicate {c.name!r})")
        seen.add(c.name)
        cases.append(c)
    desc = data.get("description", "")
    if not isinstance(desc, str):
        raise ScenarioError(f"{source}: description: must be a string")
    return Scenario(name=name, description=desc, cases=tuple(cases))


def parse_scenario(text: str, source: str = "<scenario>") -> Scenario:
    """Parse a scenario from TOML text; `source` names it in error messages."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: not valid TOML: {exc}") from None
    return scenario_from_dict(data, source)


def load_scenario(path: str | Path) -> Scenario:
    """Read and parse a scenario file: a path, or a shipped name (`guidance.shipped`)."""
    p = resolve(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError(f"{p}: cannot read: {exc.strerror}{not_shipped_hint(p)}") from None
    return parse_scenario(text, str(p))
