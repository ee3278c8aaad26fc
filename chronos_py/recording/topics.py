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
    writer: str  # "runner" | "coordinator" | "server (--lsl)"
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
                 "trial bookkeeping: countdown (with the applied set-up: graph, avatar, replaced "
                 "participant), started, stopped (online <r>, missing participants), aborted")
QUESTIONNAIRE = register("/questionnaire", "chronos_py.protocol.records.QuestionnaireResult", "runner",
                         "one per participant per trial: the answer (or timeout), options shown, "
                         "chance level 1/options, the true avatar slot, correct or not")
SESSION = register("/session", "chronos_py.protocol.records.SessionEvent", "runner",
                   "session state changes: waiting for participants, started, resumed, finished, aborted")
SOLO = register("/solo_frequency", "chronos_py.protocol.records.SoloFrequency", "runner",
                "per participant: natural frequency estimated from the Solo trials (rad/s)")
OPERATOR = register("/operator", "chronos_py.protocol.records.OperatorRecord", "runner",
                    "every operator action applied (start now, pause, resume, repeat, skip, end), "
                    "with its reason and source")
PARTICIPANT_INFO = register("/participant_info", "chronos_py.protocol.records.ParticipantInfo", "runner",
                            "per participant: the subject code and the protocol's participant_fields, "
                            "as entered before the first trial (never sent to participants)")
LSL_CLOCK = register("/lsl_clock", "chronos_py.lsl.records.LslClockSync", "server (--lsl)",
                     "the server clock -> LSL clock mapping of the LSL streams, measured at start, "
                     "periodically and at the end (docs/lsl.md)")

# Written by the coordinator (chronos_py.server), models in chronos_py.wire.
_W, _R = "chronos_py.wire.messages.", "chronos_py.wire.records."
register("/hand", _W + "HandSample", "coordinator", "every accepted hand sample as received; log time = receive time")
register("/view", _W + "View", "coordinator", "every view sent to a participant (40 Hz each)")
register("/control", _W + "ControlEvent", "coordinator", "session/trial state broadcast to the clients")
register("/state", _R + "StateChange", "coordinator", "a state change as applied")
register("/prompt", _W + "QuestionnairePrompt", "coordinator", "questionnaire prompt sent to a participant")
register("/answer", _W + "QuestionnaireAnswer", "coordinator", "questionnaire answer received")
register("/ack", _W + "AnswerAck", "coordinator", "the server's acknowledgement of an answer")
register("/presence", _W + "Presence", "coordinator", "presence changes (liveliness tokens)")
register("/admission", _W + "Admission", "coordinator", "admission status sent to a participant")
register("/latency", _R + "LatencySample", "coordinator", "clock probe: round-trip time and clock offset per participant")
register("/phases", _R + "PhaseEstimates", "coordinator", "per tick: positions, Algorithm 1 phases and amplitudes, r_net, r_tot")
register("/avatar", _R + "AvatarState", "coordinator", "per tick with an avatar, as its views showed it: theta_a, omega_a, x_a, action, Q-values, xi")
register("/slots", _R + "SlotAssignment", "coordinator", "per trial: slot -> identity of every participant's view")
register("/trial_config", _R + "TrialConfig", "coordinator", "the interaction set-up as applied by the coordinator")
register("/rejected", _R + "RejectedInput", "coordinator", "a refused payload, its reason and the running count (the first few per participant and kind)")
register("/rejected_counts", _R + "RejectedCounts", "coordinator", "at most once per second per participant and kind: how many more were refused")
register("/tick_stats", _R + "TickStats", "coordinator", "1 Hz tick pacing statistics")


def model_class(topic: Topic):
    """Import the model class of ``topic``."""
    import importlib
    mod, _, cls = topic.model.rpartition(".")
    return getattr(importlib.import_module(mod), cls)


def markdown_table() -> str:
    """The channel table of docs/recording.md (topic, model, writer, fields with units)."""
    rows = ["| topic | schema (model) | written by | content | fields |",
            "|---|---|---|---|---|"]
    for t in TOPICS.values():
        M = model_class(t)
        fields = []
        for f, info in M.model_fields.items():
            d = (info.description or "").replace("|", "/")
            fields.append(f"`{f}`" + (f": {d}" if d and d != "integer nanoseconds" else ""))
        rows.append(f"| `{t.name}` | `{t.model}` | {t.writer} | {t.description} | {'; '.join(fields)} |")
    return "\n".join(rows)


BEGIN, END = "<!-- BEGIN TOPICS (generated: python -m chronos_py.recording.topics --write DOC) -->", "<!-- END TOPICS -->"


def write_docs(path) -> bool:
    """Replace the generated table in ``path`` (between BEGIN/END markers); True if it changed."""
    from pathlib import Path
    p = Path(path)
    text = p.read_text()
    a, b = text.index(BEGIN) + len(BEGIN), text.index(END)
    new = text[:a] + "\n" + markdown_table() + "\n" + text[b:]
    if new != text:
        p.write_text(new)
    return new != text


if __name__ == "__main__":
    import sys
    if len(sys.argv) == 3 and sys.argv[1] == "--write":
        print("updated" if write_docs(sys.argv[2]) else "up to date", sys.argv[2])
    else:
        print(markdown_table())
