"""The analysis figures are written, large enough, not blank, and say what they show."""

from __future__ import annotations

import pytest

from chronos_py.cli import analyze

mpimg = pytest.importorskip("matplotlib.image")

FIGURES = ("conditions", "r_of_t", "solo_frequencies", "questionnaire")


@pytest.fixture(scope="module")
def figures(simulated_recording, tmp_path_factory):
    out = tmp_path_factory.mktemp("figures")
    assert analyze.main([str(simulated_recording), "--out", str(out), "--replications", "2",
                         "--rho-window", "2"]) == 0
    return out


@pytest.mark.parametrize("name", FIGURES)
def test_png_and_svg_written_wide_and_not_blank(figures, name):
    png, svg = figures / f"{name}.png", figures / f"{name}.svg"
    img = mpimg.imread(png)
    h, w = img.shape[:2]
    assert w >= 1200 and h >= 300, (w, h)
    ink = (img[..., :3].min(axis=2) < 0.9).mean()  # share of pixels that are not (near) white
    assert 0.01 < ink < 0.6, ink
    assert svg.stat().st_size > 10_000 and svg.read_text().count("<path") > 20


def test_figures_name_what_they_show(figures):
    cond = (figures / "conditions.svg").read_text()
    # the order parameter named as such, with its definition, n per condition, both series
    for text in ("⟨r_net⟩", "⟨r_tot⟩", "order parameter", "r(t) = |(1/N) Σ_k exp(iθ_k(t))|",
                 "n = 2 trials", "recorded session, synthetic humans", "model replication",
                 "one point per trial", "one point per replication"):
        assert text in cond, text
    assert cond.count("n = 2 trials") == 5  # the simulated session: 2 trials of each condition
    q = (figures / "questionnaire.svg").read_text()
    assert "chance = 1 / number of options shown" in q and "of 10 correct" in q
    solo = (figures / "solo_frequencies.svg").read_text()
    assert "rad/s" in solo and all(f"p{p}" in solo for p in range(1, 6))
    rt = (figures / "r_of_t.svg").read_text()
    assert rt.count("trial ") >= 12 and "r_net(t)" in rt and "r_tot(t)" in rt
    report = (figures / "report.md").read_text()
    for name in FIGURES:
        assert f"({name}.png)" in report and f"`{name}.svg`" in report


def test_long_series_drawn_as_their_envelope():
    """A series longer than the panel has pixel columns is drawn through each bucket's minimum and
    maximum: at most the cap, every extreme kept, a gap kept as a gap."""
    import numpy as np

    from chronos_py.analysis.figures import _envelope

    rng = np.random.default_rng(3)
    y = rng.uniform(0, 1, 40 * 600)
    y[5000:5400] = np.nan
    t = np.arange(len(y)) * 0.025
    td, yd = _envelope(t, y, 500)
    assert len(yd) <= 500 and np.all(np.diff(td) > 0)
    assert np.nanmin(yd) == np.nanmin(y) and np.nanmax(yd) == np.nanmax(y)
    assert np.isnan(yd).any()
    short = np.linspace(0, 1, 100)
    assert _envelope(short, short, 500)[1] is short
