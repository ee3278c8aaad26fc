"""docs/reproduction.md: every figure it shows is committed, small, and made by a study of this package;
every page under docs/ (and CHANGELOG.md) is under 20 KB and speaks only of the project."""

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


#: pages over the limit for now; each must be split into reference pages (and its history moved
#: to docs/notes/), then taken off this list
OVER_LIMIT: set[str] = set()


def test_reference_docs_and_notes_stay_small_and_local():
    """The reference pages hold current tables, the history is in docs/notes/: every page under 20 KB."""
    root = DOCS.parent
    pages = sorted(DOCS.rglob("*.md")) + [root / "CHANGELOG.md"]
    assert {"wire-protocol.md", "wire-messages.md", "reproduction.md", "README.md"} <= {p.name for p in pages}
    for p in pages:
        text = p.read_text()
        size = len(text.encode())
        if p.parent == DOCS and p.name in OVER_LIMIT:
            assert size > 20_000, f"{p.name} is {size} bytes now: take it off OVER_LIMIT"
        else:
            assert size <= 20_000, (str(p.relative_to(root)), size)
        assert "/work/" not in text, p.name
        assert "DESIGN §" not in text, p.name  # cite docs/model.md, which is in the repository
