"""docs/recording.md lists every registered channel; the generated table is current."""

from pathlib import Path

from chronos_py.recording import topics

DOC = Path(__file__).resolve().parents[2] / "docs" / "recording.md"


def test_every_topic_and_model_is_documented():
    text = DOC.read_text()
    for t in topics.TOPICS.values():
        assert f"`{t.name}`" in text, t.name
        assert t.model in text, t.model
        topics.model_class(t)  # importable


def test_runner_topics_table_rows_are_current():
    # the rows of the runner's own models must match the generated table exactly (regenerate with
    # `python -m chronos_py.recording.topics --write docs/recording.md`)
    text = DOC.read_text()
    rows = {line.split("|")[1].strip(): line for line in topics.markdown_table().splitlines()[2:]}
    for name in ("/trial", "/questionnaire", "/session", "/solo_frequency"):
        assert rows[f"`{name}`"] in text, f"docs/recording.md row of {name} is stale"
