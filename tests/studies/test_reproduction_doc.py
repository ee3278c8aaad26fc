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


def test_reference_docs_and_notes_stay_small_and_local():
    """The reference pages hold current tables, the history is in docs/notes/: every page under 20 KB."""
    root = DOCS.parent
    pages = [DOCS / f for f in ("reproduction.md", "performance.md", "policies.md", "model.md")]
    pages += sorted((DOCS / "notes").glob("*.md")) + [root / "CHANGELOG.md"]
    assert len(pages) > 6
    for p in pages:
        text = p.read_text()
        assert len(text.encode()) <= 20_000, (p.name, len(text.encode()))
        assert "/work/" not in text, p.name
        assert "DESIGN §" not in text, p.name  # cite docs/model.md, which is in the repository
