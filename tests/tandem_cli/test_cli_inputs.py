"""Bad CLI input and bad scenario fields: exit code 2 and one stderr line naming the
option or field and the rule (the table in docs/inputs.md). In process, nothing started."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from tandem_cli.cli import main

ROOT = Path(__file__).resolve().parents[2]
STATIONARY = str(ROOT / "scenarios" / "paper-stationary.toml")
MANEUVERING = str(ROOT / "scenarios" / "paper-maneuvering.toml")
MC_SPEC = str(ROOT / "scenarios" / "montecarlo-case1.toml")

SCENARIO = """name = "bad"
[[cases]]
name = "c"
landing_angle_deg = -90
[cases.agent]
range_m = 50
los_deg = 0
"""

# (id, argv; {tmp} is a fresh directory, {scenario} a scenario with EXTRA appended, expected
# fragments of stderr, EXTRA)
CASES: list[tuple[str, list[str], tuple[str, ...], str]] = [
    ("sim-no-scenario", ["sim"], ("the following arguments are required: scenario",), ""),
    ("sim-law", ["sim", STATIONARY, "--law", "bad"], ("--law", "invalid choice"), ""),
    (
        "sim-missing-file",
        ["sim", "/nonexistent/s.toml"],
        ("/nonexistent/s.toml", "cannot read"),
        "",
    ),
    ("sim-case", ["sim", STATIONARY, "--case", "nope"], ("no case named 'nope'",), ""),
    (
        "sim-out",
        ["sim", STATIONARY, "--out", "{tmp}/full"],
        ("--out", "not empty (use --force)"),
        "",
    ),
    (
        "scn-agent",
        ["sim", "{scenario}"],
        ("cases[0].agent.speed_mps: must be >= 0",),
        "speed_mps = -1\n",
    ),
    (
        "scn-unknown",
        ["sim", "{scenario}"],
        ("cases[0].agent.range_m2: unknown field",),
        "range_m2 = 1\n",
    ),
    (
        "scn-link",
        ["sim", "{scenario}"],
        ("cases[0].link.sigma: must be in [0, 1]",),
        "[cases.link]\nsigma = 2\n",
    ),
    (
        "scn-limits",
        ["sim", "{scenario}"],
        ("cases[0].limits.scheme: must be one of",),
        "[cases.limits]\nscheme = 'x'\n",
    ),
    (
        "scn-gains",
        ["sim", "{scenario}"],
        ("cases[0].gains.lam1: must be finite and > 0",),
        "[cases.gains]\nlam1 = -1\n",
    ),
    (
        "scn-smooth",
        ["sim", "{scenario}"],
        ("cases[0].smooth.r: must be finite and > 0",),
        "[cases.smooth]\nr = 0\n",
    ),
    (
        "scn-sim",
        ["sim", "{scenario}"],
        ("cases[0].sim.dt_s: must be <= t_max_s",),
        "[cases.sim]\ndt_s = 1\nt_max_s = 0.5\n",
    ),
    (
        "scn-maneuver",
        ["sim", "{scenario}"],
        ("cases[0].maneuver.speed_cap_mps: must be > 0",),
        "[cases.maneuver]\nspeed_cap_mps = 0\n",
    ),
    (
        "scn-baseline",
        ["sim", "{scenario}"],
        ("cases[0].baseline.c1: must be > 0",),
        "[cases.baseline]\nc1 = -1\n",
    ),
    (
        "scn-platform",
        ["sim", "{scenario}"],
        ("cases[0].platform: a stationary platform must have speed 0",),
        "[cases.platform]\nspeed_mps = 3\n",
    ),
    (
        "scn-via-fly",
        ["fly", "--scenario", "{scenario}", "--case", "c"],
        ("tandem fly: ", "cases[0].sim.dt_s: must be finite and > 0"),
        "[cases.sim]\ndt_s = 0\n",
    ),
    ("mc-runs", ["montecarlo", MC_SPEC, "--runs", "0"], ("runs: must be an integer >= 1",), ""),
    ("mc-workers", ["montecarlo", MC_SPEC, "--workers", "0"], ("--workers: must be >= 1",), ""),
    (
        "compare-kind",
        ["compare", "--scenario", MANEUVERING],
        ("kind: the comparison is on a stationary platform",),
        "",
    ),
    ("compare-workers", ["compare", "--workers", "0"], ("--workers: must be >= 1",), ""),
    ("fly-rate", ["fly", "--rate", "0"], ("tandem fly: rate_hz: must be finite and > 0",), ""),
    ("fly-rate-nan", ["fly", "--rate", "nan"], ("rate_hz: must be finite and > 0 (got nan)",), ""),
    (
        "fly-timeout",
        ["fly", "--telemetry-timeout", "-1"],
        ("telemetry_timeout_s: must be finite and > 0",),
        "",
    ),
    ("fly-altitude", ["fly", "--altitude", "500"], ("altitude_m: must be below ceiling_m",), ""),
    (
        "fly-terminal",
        ["fly", "--terminal-radius", "-1"],
        ("r_terminal_m: must be finite and > 0",),
        "",
    ),
    ("fly-t-max", ["fly", "--t-max", "0"], ("t_max_s: must be finite and > 0",), ""),
    (
        "fly-max-attempts",
        ["fly", "--max-attempts", "0"],
        ("max_attempts: must be an integer >= 1 (got 0)",),
        "",
    ),
    ("fly-gate-budget", ["fly", "--gate-budget", "-1"], ("gate_budget_s: must be finite",), ""),
    ("netem-seeds", ["netem", "--sweep", "--seeds", "0"], ("--seeds: must be >= 1",), ""),
    (
        "fly-platform-speed",
        ["fly", "--platform-max-speed", "0"],
        ("platform_max_speed_mps: must be finite and > 0",),
        "",
    ),
    (
        "fly-endpoint",
        ["fly", "--zenoh-listen", "bad"],
        ("zenoh endpoint 'bad': must look like tcp/",),
        "",
    ),
    ("fly-mode", ["fly", "--mode", "bad"], ("--mode", "invalid choice"), ""),
    ("fly-rate-text", ["fly", "--rate", "x"], ("--rate", "invalid float value"), ""),
    (
        "fly-signed",
        ["fly", "--require-signed-telemetry"],
        ("--require-signed-telemetry: needs --signing-key",),
        "",
    ),
    (
        "fly-key-missing",
        ["fly", "--signing-key", "{tmp}/nokey"],
        ("--signing-key", "not found"),
        "",
    ),
    (
        "fly-key-loose",
        ["fly", "--signing-key", "{tmp}/loose.key"],
        ("--signing-key", "permissions 0644 are too open"),
        "",
    ),
    (
        "demo-rate",
        ["demo", "--rate", "0", "--out", "{tmp}/o"],
        ("tandem demo: thetaL-90: rate_hz: must be finite and > 0",),
        "",
    ),
    ("demo-response", ["demo", "--response", "bad"], ("--response", "invalid choice"), ""),
    (
        "pil-case",
        ["pil", "--case", "nope", "--out", "{tmp}/o"],
        ("tandem pil: ", "no case named 'nope'"),
        "",
    ),
    (
        "pil-geofence",
        ["pil", "--geofence", "0", "--out", "{tmp}/o"],
        ("geofence_m: must be finite and > 0",),
        "",
    ),
    (
        "platform-rate",
        ["platform", "--rate", "0"],
        ("tandem platform: --rate: must be in (0, 1000] Hz",),
        "",
    ),
    ("platform-deck", ["platform", "--deck", "nan"], ("--deck: must be finite",), ""),
    ("platform-duration", ["platform", "--duration", "-1"], ("--duration: must be > 0 s",), ""),
    ("platform-origin", ["platform", "--origin", "1,2"], ("--origin", "expected LAT,LON,ALT"), ""),
    ("platform-origin-range", ["platform", "--origin", "95,0,0"], ("--origin", "|LAT| <= 90"), ""),
    ("platform-connect", ["platform", "--connect", "bad"], ("zenoh endpoint 'bad'",), ""),
    (
        "platform-case",
        ["platform", "--scenario", STATIONARY, "--case", "nope"],
        ("no case named 'nope'",),
        "",
    ),
    (
        "platform-exclusive",
        ["platform", "--stationary", "--maneuver", "M1"],
        ("not allowed with argument --stationary",),
        "",
    ),
    ("emulate-vehicles", ["emulate", "--vehicles", "0"], ("--vehicles: must be in [1, 200]",), ""),
    ("emulate-sigma", ["emulate", "--sigma", "2"], ("sigma: must be in (0, 1)",), ""),
    (
        "emulate-param",
        ["emulate", "--param", "BAD"],
        ("--param 'BAD': expected [I:]NAME=VALUE",),
        "",
    ),
    ("emulate-param-name", ["emulate", "--param", "NOPE=1"], ("unknown parameter 'NOPE'",), ""),
    ("emulate-dt", ["emulate", "--dt", "0"], ("dt_s: must be a whole number of ms",), ""),
    ("emulate-seed", ["emulate", "--seed", "-1"], ("--seed: must be >= 0",), ""),
    ("emulate-altitude", ["emulate", "--altitude", "-1"], ("--altitude: must be finite",), ""),
    ("emulate-duration", ["emulate", "--duration", "-1"], ("--duration: must be finite",), ""),
    (
        "emulate-vehicle-origin",
        ["emulate", "--vehicle-origin", "5:47,8,400"],
        ("--vehicle-origin", "vehicle index must be in [0, 1]"),
        "",
    ),
    (
        "emulate-signing",
        ["emulate", "--require-signing"],
        ("--require-signing: needs --signing-key",),
        "",
    ),
    ("netem-loss", ["netem", "--loss", "2"], ("--loss: must be a probability in [0, 1]",), ""),
    ("netem-seed", ["netem", "--seed", "-1"], ("--seed: must be >= 0",), ""),
    (
        "netem-listen",
        ["netem", "--listen", "10.0.0.1:5", "--upstream", "127.0.0.1:6"],
        ("--listen", "only 127.0.0.1 is allowed"),
        "",
    ),
]


def run_cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    """`tandem ARGV` in process: (exit code, stderr)."""
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse
        code = int(exc.code or 0)
    return code, capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "expected", "extra"), [c[1:] for c in CASES], ids=[c[0] for c in CASES]
)
def test_bad_input_exits_2_naming_the_option_and_rule(
    argv: list[str], expected: tuple[str, ...], extra: str, tmp_path: Path, capsys
) -> None:
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").touch()
    key = tmp_path / "loose.key"
    key.write_bytes(os.urandom(32))
    key.chmod(0o644)
    scenario = tmp_path / "bad.toml"
    scenario.write_text(SCENARIO + extra)
    argv = [a.replace("{tmp}", str(tmp_path)).replace("{scenario}", str(scenario)) for a in argv]
    code, err = run_cli(argv, capsys)
    assert code == 2, err
    for fragment in expected:
        assert fragment in err, err


def test_the_scenario_base_is_valid(tmp_path: Path) -> None:
    """The bad scenarios above differ from a valid one only by their EXTRA line(s)."""
    from guidance.scenarios import parse_scenario

    assert parse_scenario(SCENARIO).case("c").name == "c"


def test_command_table_names_every_registered_command() -> None:
    """`tandem NAME` imports only COMMANDS[NAME]: the table must match the registrations."""
    import argparse

    from tandem_cli import cli

    def names(parser: argparse.ArgumentParser) -> list[str]:
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        return list(sub.choices)

    assert sorted(names(cli.build_parser())) == sorted(cli.COMMANDS)
    assert set(cli.COMMANDS.values()) == set(cli.COMMAND_MODULES)
    for command, module in cli.COMMANDS.items():
        assert command in names(cli.build_parser((module,))), (command, module)
