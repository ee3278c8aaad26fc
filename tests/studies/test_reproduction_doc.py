"""docs/reproduction.md: every figure it shows is committed, small, and made by a study of this package."""

import re
from pathlib import Path

DOCS = Path(__file__).resolve().parents[2] / "docs"
STUDY_PNGS = {"theorem.png", "robustness.png", "table1.png", "frequency_sweep.png", "degree.png", "delay.png"}


def test_reproduction_figures_exist_and_are_small():
    text = (DOCS / "reproduction.md").read_text()
    figs = set(re.findall(r"figures/([\w.]+\.png)", text))
    assert STUDY_PNGS <= figs
    for f in figs:
        p = DOCS / "figures" / f
        assert p.exists(), f
        assert 5_000 < p.stat().st_size < 200_000, (f, p.stat().st_size)
    assert "/work/" not in text  # the project speaks only of itself
