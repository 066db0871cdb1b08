"""The comparative study: tables, the 'does not beat' statement, radar normalisation, figures."""

from __future__ import annotations

import csv
import io
import math
from dataclasses import replace

import matplotlib.pyplot as plt
import pytest
from figure_rules import problems

from guidance.baseline import BaselineGains
from guidance.scenarios import Scenario
from guidance.sim import simulate_batch
from studies import compare
from studies import compare_figures as cf
from studies.metrics import EIGHT


@pytest.fixture(scope="module")
def cmp(runs, stationary: Scenario) -> compare.Comparison:
    """The four angles: paper and smooth from the session's recorded runs, baseline here."""
    gains = BaselineGains()
    base = simulate_batch([replace(c, law="baseline", baseline=gains) for c in stationary.cases],
                          record=True)  # fmt: skip
    return compare.Comparison(
        angles=[c.name for c in stationary.cases],
        angles_deg=[math.degrees(c.landing_angle) for c in stationary.cases],
        results={
            "paper": runs[("stationary", "paper")],
            "baseline": base,
            "smooth": runs[("stationary", "smooth")],
        },
        gains=gains,
    )


def test_run_comparison_runs_every_law_with_the_gains(stationary: Scenario) -> None:
    one = Scenario(name="one", description="", cases=(stationary.case("thetaL-45"),))
    gains = BaselineGains(c1=0.9)
    c = compare.run_comparison(one, gains)
    assert set(c.results) == set(compare.COMPARED)
    assert c.results["baseline"][0].summary["params"]["baseline"]["c1"] == 0.9
    assert all(c.results[law][0].summary["law"] == law for law in compare.COMPARED)
    assert all(c.results[law][0].series for law in compare.COMPARED)


def test_beats_treats_never_as_worst() -> None:
    assert compare.beats(1.0, 2.0) and not compare.beats(2.0, 1.0)
    assert not compare.beats(1.0, 1.0)
    assert compare.beats(30.0, None) and not compare.beats(None, 30.0)
    assert not compare.beats(None, None)


def test_rows_cover_every_angle_law_and_metric(cmp: compare.Comparison) -> None:
    rows = compare.metric_rows(cmp)
    assert len(rows) == 4 * 3
    for row in rows:
        for key, _, _ in EIGHT:
            assert row[key] == "never" or row[key] >= 0.0
    paper = [r for r in rows if r["law"] == "paper"]
    # docs/errata.md: the paper law's S2 limit cycle never stays within eps
    assert all(r["T_s2_s"] == "never" for r in paper)
    text = io.StringIO()
    w = csv.DictWriter(text, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
    assert "never" in text.getvalue()


def test_losses_match_the_values(cmp: compare.Comparison) -> None:
    lost = compare.losses(cmp)
    pairs = {(x["metric"], x["case"]) for x in lost}
    for key, _, _ in EIGHT:
        for j, name in enumerate(cmp.angles):
            p = compare.value(cmp.results["paper"][j].summary, key)
            b = compare.value(cmp.results["baseline"][j].summary, key)
            assert ((key, name) in pairs) == (not compare.beats(p, b))


def test_markdown_states_where_the_paper_law_does_not_beat_the_baseline(cmp) -> None:
    md = compare.markdown_report(cmp)
    assert "## Where the paper's law does not beat the baseline" in md
    for name in cmp.angles:
        assert f"## {name}" in md
    lost = compare.losses(cmp)
    if lost:
        assert f"does not beat the baseline in {len(lost)} of 32" in md
        assert f"**{lost[0]['label']}**" in md
    assert "never" in md


def test_radar_means_and_normalisation(cmp: compare.Comparison) -> None:
    m = compare.means(cmp)
    for key, _, _ in EIGHT:
        vals = [m[law][key] for law in compare.COMPARED]
        assert max(vals) > 0.0
        # never counts as the run's landing time
        for law in compare.COMPARED:
            expect = [compare.radar_value(r.summary, key) for r in cmp.results[law]]
            assert m[law][key] == pytest.approx(sum(expect) / 4)
    fig = cf.radar_figure(cmp)
    radii = [line.get_ydata() for line in fig.axes[0].get_lines()]
    assert len(radii) == 3
    for i in range(len(EIGHT)):
        assert max(r[i] for r in radii) == pytest.approx(1.0)  # the worst law sits at 1
    plt.close(fig)


def test_figures_are_built(cmp: compare.Comparison) -> None:
    bars = cf.bar_charts(cmp)
    assert set(bars) == {"convergence", "rmse", "effort", "energy"}
    for fig in bars.values():
        assert len(fig.axes) == 2
        plt.close(fig)
    n_never = sum(compare.value(r.summary, "T_s2_s") is None for law in compare.COMPARED
                  for r in cmp.results[law])  # fmt: skip
    texts = [t.get_text() for t in cf.bar_charts(cmp)["convergence"].axes[1].texts]
    assert texts.count("never") == n_never
    for fig in (cf.trajectories_figure(cmp), cf.surfaces_figure(cmp), cf.radar_figure(cmp)):
        assert fig.axes
        assert problems(fig) == []  # every trace named, every axis with its unit
        plt.close(fig)
    for fig in cf.bar_charts(cmp).values():
        assert problems(fig) == []
        for ax in fig.axes:  # bars, not lines: each axes names the three laws
            texts = {t.get_text() for t in ax.get_legend().texts}
            assert set(compare.COMPARED) <= texts
        plt.close(fig)
    plt.close("all")
