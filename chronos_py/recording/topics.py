"""The MCAP topics of a chronos-py session recording: the single list docs/recording.md documents.

Each entry names the topic, who writes it, and the model (dotted class path) its messages follow.
The writer accepts any pydantic model on any topic (a lab may add its own); a test checks that the
topics a demo session writes are all listed here and in docs/recording.md.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Topic:
    name: str
    model: str  # dotted class path of the pydantic model (the MCAP schema name)
    writer: str  # "runner" | "coordinator"
    description: str


TOPICS: dict[str, Topic] = {}


def register(name: str, model: str, writer: str, description: str) -> Topic:
    """Add a topic to the registry (idempotent for the same definition)."""
    t = Topic(name, model, writer, description)
    old = TOPICS.get(name)
    if old is not None and old != t:
        raise ValueError(f"topic {name!r} already registered as {old}")
    TOPICS[name] = t
    return t


# Written by the protocol runner (chronos_py.protocol).
TRIAL = register("/trial", "chronos_py.protocol.records.TrialEvent", "runner",
                 "trial bookkeeping: scheduled, countdown, started, stopped, aborted; the applied "
                 "condition setup (graph, avatar, replaced participant)")
QUESTIONNAIRE = register("/questionnaire", "chronos_py.protocol.records.QuestionnaireResult", "runner",
                         "one per participant per trial: the answer (or timeout), options shown, "
                         "chance level 1/options, the true avatar slot, correct or not")
SESSION = register("/session", "chronos_py.protocol.records.SessionEvent", "runner",
                   "session state changes: waiting for participants, started, resumed, finished, aborted")
SOLO = register("/solo_frequency", "chronos_py.protocol.records.SoloFrequency", "runner",
                "per participant: natural frequency estimated from the Solo trials (rad/s)")
