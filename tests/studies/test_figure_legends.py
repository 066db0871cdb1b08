"""Every panel of `tandem sim` and `tandem montecarlo` names its traces and units (issue 14)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import matplotlib.pyplot as plt
import pytest
from figure_rules import problems

from studies import figures as fg
from studies import mc_figures as mf
from studies import montecarlo as mc

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("kind", ["stationary", "maneuvering"])
def test_sim_panels_name_every_trace(kind: str, runs) -> None:
    results = runs[(kind, "paper")]
    for name in fg.PANELS:
        fig = fg.panel_figure(name, results)  # every case overlaid
        assert problems(fig) == [], name
        plt.close(fig)
    fig = fg.sheet_figure(results[:1], "one case")  # panels.png of one case
    assert len(fig.axes) >= len(fg.PANELS)
    assert problems(fig) == []
    plt.close(fig)


def test_the_rules_catch_an_unlabelled_panel() -> None:
    """The check itself fails on the old drawing (two traces, no legend, no unit)."""
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    ax.plot([0, 1], [1, 0], ls="--")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("m/s")
    found = problems(fig)
    assert any("no legend" in p for p in found)
    assert any("no [unit]" in p for p in found)
    ax.plot([0, 1], [0.5, 0.5], label="a")
    ax.plot([0, 1], [0.2, 0.2], label="b", color=ax.get_lines()[-1].get_color())
    ax.legend()
    assert any("look the same" in p for p in problems(fig))
    plt.close(fig)


@pytest.fixture(scope="module")
def mc_result() -> mc.MonteCarloResult:
    spec = mc.load_montecarlo_spec(ROOT / "scenarios" / "montecarlo-case1.toml")
    return mc.run_montecarlo(replace(spec, runs=4, chunk=4))


@pytest.mark.parametrize("fail", [False, True], ids=["as-run", "all-failed"])
def test_montecarlo_figures_name_every_trace(mc_result: mc.MonteCarloResult, fail: bool) -> None:
    result = mc_result
    if fail:  # a link tolerance no run meets: failed runs drawn and named too
        tol = {**result.spec.tolerances, "link_error_deg": 1e-12}
        result = replace(result, spec=replace(result.spec, tolerances=tol))
    for fig in (mf.panels_figure(result), mf.histograms_figure(result)):
        assert problems(fig) == []
        plt.close(fig)
