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


def test_every_channel_schema_is_foxglove_compatible():
    """Foxglove needs a JSON Schema with "type": "object" and only internal $refs (#/$defs/...)."""
    import json
    for t in topics.TOPICS.values():
        schema = topics.model_class(t).model_json_schema()
        assert schema["type"] == "object", t.name
        refs = []

        def walk(node):
            if isinstance(node, dict):
                if "$ref" in node:
                    refs.append(node["$ref"])
                for v in node.values():
                    walk(v)
            elif isinstance(node, list):
                for v in node:
                    walk(v)

        walk(schema)
        for ref in refs:
            assert ref.startswith("#/$defs/") and ref.split("/")[-1] in schema["$defs"], (t.name, ref)
        json.dumps(schema)  # serializable as written into the file
