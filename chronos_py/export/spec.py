"""The exported tables, declared once: which channel feeds a table, its columns, types and meaning.

A :class:`TableSpec` maps one recording channel (MCAP topic) to one tidy table: one row per
message, or, with ``explode``, one row per element of a per-participant list of the message (the
``/phases`` arrays). Each :class:`Col` names where its value comes from (a message field, a list
element, the MCAP record's times, or the session context), its type and what it means. The
exporter (:mod:`chronos_py.export.tables`) and the data dictionary (``docs/export.md``, generated
by :func:`markdown`) both read these specs and nothing else, so adding a channel to the export is
one entry in :data:`TABLES`.

Sources of a column (``src``):

* ``"field"``: the message's field of that name (``None`` when absent or null);
* ``"field[]"``: element i of the list field (exploded tables only);
* ``"@log_time_ns"``, ``"@publish_time_ns"``, ``"@sequence"``: the MCAP record's own values;
* ``"@json:field"``: the field encoded as JSON text (lists and objects in one cell);
* ``"@part"``, ``"@file"``: the recording file the row came from (0 = the session's first
  file, k = its k-th resumption) and its name;
* ``"@trial_index"``, ``"@state"``: the session state at the row's server time (from ``/state``);
* ``"@condition"``: the condition of the row's trial (from ``/trial_config`` and ``/trial``);
* ``"@t_s"``: seconds since the session's first recorded message (``time`` column of the spec).
"""

from __future__ import annotations

from dataclasses import dataclass, field

#: Column types: pyarrow types in Parquet, and how the CSV cells read back.
TYPES = {
    "int": "int64 (nullable: empty cell / null when unknown)",
    "float": "float64 (null when unknown; NaN never written)",
    "bool": "boolean",
    "str": "string (UTF-8)",
    "json": "string holding JSON (a list or an object)",
}


@dataclass(frozen=True)
class Col:
    name: str
    type: str  # a key of TYPES
    doc: str
    src: str = ""  # see the module docstring; "" = the message field of the same name

    @property
    def source(self) -> str:
        return self.src or self.name


@dataclass(frozen=True)
class TableSpec:
    name: str
    topic: str
    doc: str
    columns: tuple[Col, ...]
    explode: str | None = None  # a list field: one row per element
    time: str = "server_time_ns"  # the column the context (@state, @t_s, ...) is looked up at
    sort: tuple[str, ...] = ()  # rows of the merged table are ordered by these columns
    extra: dict = field(default_factory=dict)

    def col(self, name: str) -> Col:
        return next(c for c in self.columns if c.name == name)


def _part() -> tuple[Col, Col]:
    return (Col("part", "int", "recording file: 0 = the session's first file, k = its k-th "
                "resumption (S.resume<k>.mcap)", "@part"),
            Col("file", "str", "name of the recording file the row came from", "@file"))


def _ctx(trial_from_message: bool = False) -> tuple[Col, ...]:
    trial = () if trial_from_message else (
        Col("trial_index", "int", "0-based trial of the schedule running at this time (null "
            "before the first)", "@trial_index"),
        Col("state", "str", "session state at this time: waiting | countdown | trial | rest | "
            "questionnaire | end", "@state"))
    return trial + (Col("condition", "str", "condition of that trial (P, CA, NA, CA-RC, CA-RF, "
                        "Solo or the protocol's own)", "@condition"),)


TABLES: tuple[TableSpec, ...] = (
    TableSpec(
        "hand_samples", "/hand",
        "Every hand sample the server accepted, one row per sample as received (40 Hz per "
        "participant). Rows = `/hand` messages.",
        (Col("participant", "int", "participant number (1-based)"),
         *_ctx(),
         Col("seq", "int", "the client's sample number (+1 per sample)"),
         Col("client_time_ns", "int", "the participant's own clock when the sample was taken (ns; "
             "its offset to the server clock is in `latency`)"),
         Col("server_time_ns", "int", "server clock when the sample was received (ns, Unix epoch)",
             "@log_time_ns"),
         Col("t_s", "float", "seconds since the session's first recorded message (server clock)", "@t_s"),
         Col("x", "float", "horizontal hand position, screen units in [-5, 5]"),
         Col("device", "str", "input device: mouse | keyboard | leap | file | synthetic | other"),
         *_part()),
        sort=("server_time_ns", "participant")),
    TableSpec(
        "phases", "/phases",
        "Per tick (40 Hz) and present participant: the position the server used, the Algorithm 1 "
        "phase and amplitudes. Rows = the sum over `/phases` messages of their participants.",
        (Col("tick", "int", "server tick number"),
         Col("server_time_ns", "int", "server clock of the tick (ns)"),
         Col("t_s", "float", "seconds since the session's first recorded message", "@t_s"),
         Col("trial_index", "int", "0-based trial (null outside a trial's states)"),
         Col("state", "str", "session state at the tick"),
         *_ctx(trial_from_message=True),
         Col("participant", "int", "participant number", "participants[]"),
         Col("x", "float", "latest received position (screen units)", "x[]"),
         Col("theta", "float", "estimated phase, rad in (-pi, pi]", "theta[]"),
         Col("amp_pos", "float", "amplitude estimate of the positive half-cycle A^{p>0}", "amp_pos[]"),
         Col("amp_neg", "float", "amplitude estimate of the negative half-cycle A^{p<0}", "amp_neg[]"),
         Col("fresh", "bool", "a new sample arrived since the previous tick", "fresh[]"),
         *_part()),
        explode="participants", sort=("tick", "participant")),
    TableSpec(
        "order_parameters", "/phases",
        "Per tick: the order parameters the server computed online. r_net = |mean of "
        "exp(i theta_k)| over the trial's live network humans (the participant an avatar replaces "
        "excluded); r_tot the same over humans and avatar. Rows = `/phases` messages.",
        (Col("tick", "int", "server tick number"),
         Col("server_time_ns", "int", "server clock of the tick (ns)"),
         Col("t_s", "float", "seconds since the session's first recorded message", "@t_s"),
         Col("trial_index", "int", "0-based trial (null outside a trial's states)"),
         Col("state", "str", "session state at the tick"),
         *_ctx(trial_from_message=True),
         Col("n_participants", "int", "participants with a phase estimate at this tick",
             "@len:participants"),
         Col("r_net", "float", "order parameter of the network humans, in [0, 1] (null while "
             "undefined, e.g. waiting)"),
         Col("r_tot", "float", "order parameter of humans and avatar, in [0, 1] (null while undefined)"),
         *_part()),
        sort=("tick",)),
    TableSpec(
        "avatar", "/avatar",
        "Per tick with an avatar: its state as the participants' views showed it. Rows = `/avatar` "
        "messages.",
        (Col("tick", "int", "server tick number"),
         Col("server_time_ns", "int", "server clock of the tick (ns)"),
         Col("t_s", "float", "seconds since the session's first recorded message", "@t_s"),
         *_ctx(),
         Col("kind", "str", "avatar controller: ca | naive | fixed"),
         Col("theta", "float", "avatar phase theta_a, rad"),
         Col("omega", "float", "avatar frequency omega_a, rad/s"),
         Col("x", "float", "avatar position shown, screen units"),
         Col("amp_pos", "float", "amplitude used for the positive half-cycle"),
         Col("amp_neg", "float", "amplitude used for the negative half-cycle"),
         Col("substeps", "int", "controller steps integrated to reach this state"),
         Col("action", "int", "CA: action index of the last substep"),
         Col("delta_omega", "float", "CA: frequency increment of the last substep, rad/s"),
         Col("q_values", "json", "CA: Q-values of the last substep (JSON list)", "@json:q_values"),
         Col("xi", "json", "CA: the policy's input of the last substep (JSON list; see "
             "docs/recording.md)", "@json:xi"),
         *_part()),
        sort=("tick",)),
    TableSpec(
        "trials", "/trial",
        "The runner's trial bookkeeping, one row per event: countdown (with the set-up), started, "
        "stopped (with the online means), aborted. A trial cut by a kill and run again in the "
        "resumed file appears in both parts. Rows = `/trial` messages.",
        (Col("trial_index", "int", "0-based trial of the schedule"),
         Col("n_trials", "int", "trials in the schedule"),
         Col("condition", "str", "the trial's condition"),
         Col("event", "str", "countdown | started | stopped | aborted"),
         Col("time_ns", "int", "server clock of the event (ns)"),
         Col("t_s", "float", "seconds since the session's first recorded message", "@t_s"),
         Col("block", "int", "block of the protocol (0-based)"),
         Col("repetition", "int", "repetition within the block (0-based)"),
         Col("planned_duration_s", "float", "planned trial duration, s"),
         Col("started_ns", "int", "server clock of the trial's start (stopped/aborted events)"),
         Col("stopped_ns", "int", "server clock of the trial's end (stopped/aborted events)"),
         Col("present", "json", "participants present (JSON list)", "@json:present"),
         Col("missing", "json", "expected participants absent at any time of the trial (JSON list)",
             "@json:missing"),
         Col("r_net_mean", "float", "the server's online time average of r_net over the trial"),
         Col("r_tot_mean", "float", "the server's online time average of r_tot over the trial"),
         Col("reason", "str", "why a trial was aborted"),
         Col("setup", "json", "countdown: the applied set-up (graph, avatar, replaced participant; "
             "JSON object)", "@json:setup"),
         *_part()),
        time="time_ns", sort=("time_ns",)),
    TableSpec(
        "trial_config", "/trial_config",
        "The interaction set-up the coordinator applied per trial. Rows = `/trial_config` messages.",
        (Col("trial_index", "int", "0-based trial"),
         Col("server_time_ns", "int", "server clock when applied (ns)"),
         Col("condition", "str", "the trial's condition"),
         Col("graph", "str", "graph name (ring, complete, solo, ...)"),
         Col("directed", "bool", "the graph is directed"),
         Col("participants", "json", "participants of the trial (JSON list)", "@json:participants"),
         Col("adjacency", "json", "A[i][j] = 1: participants[i] sees participants[j] (JSON)",
             "@json:adjacency"),
         Col("avatar", "str", "none | ca | naive | fixed"),
         Col("avatar_attach", "json", "participants that see the avatar (JSON list)",
             "@json:avatar_attach"),
         Col("avatar_observes", "json", "participants the avatar observes (JSON list)",
             "@json:avatar_observes"),
         Col("replaced", "int", "participant whose place the avatar takes"),
         Col("policy", "str", "policy file of a CA avatar"),
         Col("coupling", "float", "the avatar's coupling c"),
         *_part()),
        sort=("server_time_ns",)),
    TableSpec(
        "questionnaire", "/questionnaire",
        "One row per participant asked after a trial: \"which ball was the avatar?\". Rows = "
        "`/questionnaire` messages.",
        (Col("participant", "int", "participant number"),
         Col("trial_index", "int", "0-based trial"),
         Col("condition", "str", "the trial's condition"),
         Col("question_id", "str", "id of the prompt"),
         Col("options", "json", "option values shown: 0 = none, k = slot k (JSON list)", "@json:options"),
         Col("n_options", "int", "number of options shown"),
         Col("chance_level", "float", "1 / n_options"),
         Col("choice", "int", "the option chosen (null: no answer before the timeout)"),
         Col("answered", "bool", "an answer arrived before the timeout"),
         Col("avatar_present", "bool", "an avatar was in this participant's view"),
         Col("avatar_slot", "int", "the avatar's slot in this participant's view"),
         Col("correct_option", "int", "avatar_slot, or 0 (none) when no avatar was shown"),
         Col("correct", "bool", "choice == correct_option (null if unanswered)"),
         Col("slot_identities", "json", "slot k-1 -> p<id> | avatar (JSON list)", "@json:slot_identities"),
         Col("asked_ns", "int", "server clock of the prompt (ns)"),
         Col("answered_ns", "int", "server clock of the answer (ns)"),
         *_part()),
        time="asked_ns", sort=("trial_index", "participant")),
    TableSpec(
        "solo_frequencies", "/solo_frequency",
        "Natural frequency per participant from the Solo trials, after each such trial (the last "
        "row per participant is the final estimate). Rows = `/solo_frequency` messages.",
        (Col("participant", "int", "participant number"),
         Col("omega", "float", "mean over the Solo trials so far of the per-trial mean frequency, rad/s"),
         Col("per_trial", "json", "per Solo trial, rad/s (JSON list)", "@json:per_trial"),
         Col("trials", "json", "the Solo trials' indices (JSON list)", "@json:trials"),
         Col("time_ns", "int", "server clock (ns)"),
         *_part()),
        time="time_ns", sort=("time_ns", "participant")),
    TableSpec(
        "latency", "/latency",
        "Clock probes per participant (about 2 per second): round-trip time and the offset of the "
        "participant's clock, to put client_time_ns on the server clock. Rows = `/latency` messages.",
        (Col("participant", "int", "participant number"),
         Col("seq", "int", "probe number"),
         Col("server_time_ns", "int", "server clock of the probe (ns)"),
         Col("rtt_ns", "int", "round-trip time (ns)"),
         Col("offset_ns", "int", "client clock - server clock (ns, NTP estimate)"),
         Col("rtt_min_ns", "int", "smallest round-trip time seen recently (ns)"),
         Col("offset_best_ns", "int", "offset of the probe with the smallest recent RTT (ns)"),
         *_part()),
        sort=("server_time_ns", "participant")),
    TableSpec(
        "participants", "/participant_info",
        "Who each participant is, as the experimenter entered it before the first trial (never "
        "sent to participants). The last row per participant is the one that holds. Rows = "
        "`/participant_info` messages.",
        (Col("participant", "int", "participant number"),
         Col("subject_code", "str", "the lab's code for the person"),
         Col("fields", "json", "the protocol's participant_fields by name (JSON object of strings)",
             "@json:fields"),
         Col("time_ns", "int", "server clock when it was entered (ns)"),
         *_part()),
        time="time_ns", sort=("time_ns", "participant")),
    TableSpec(
        "operator_events", "/operator",
        "Every operator action the session applied (web console, terminal): start now, pause, "
        "resume, repeat, skip, end. Rows = `/operator` messages.",
        (Col("action", "str", "start | pause | resume | repeat | skip | end"),
         Col("time_ns", "int", "server clock when the session applied it (ns)"),
         Col("requested_ns", "int", "server clock when it was requested (ns)"),
         Col("t_s", "float", "seconds since the session's first recorded message", "@t_s"),
         Col("source", "str", "who asked: console, terminal, test, ..."),
         Col("reason", "str", "the operator's reason (free text)"),
         Col("state", "str", "the session's state when it was applied"),
         Col("trial_index", "int", "the trial it concerns: the one repeated or skipped, else the "
             "current one"),
         *_ctx(trial_from_message=True),
         Col("participants", "json", "start: the missing participants started without (JSON list)",
             "@json:participants"),
         Col("message", "str", "what the session did, in words"),
         *_part()),
        time="time_ns", sort=("time_ns",)),
    TableSpec(
        "session_events", "/session",
        "Session state changes: waiting, started, resumed, finished, aborted. Rows = `/session` "
        "messages.",
        (Col("event", "str", "waiting | started | resumed | finished | aborted"),
         Col("time_ns", "int", "server clock (ns)"),
         Col("next_trial", "int", "index of the next trial to run"),
         Col("n_trials", "int", "trials in the schedule"),
         Col("present", "json", "participants present (JSON list)", "@json:present"),
         Col("expected", "json", "participants expected (JSON list)", "@json:expected"),
         Col("message", "str", "free text"),
         *_part()),
        time="time_ns", sort=("time_ns",)),
)


def table(name: str) -> TableSpec:
    return next(t for t in TABLES if t.name == name)


def markdown() -> str:
    """The data dictionary: one section per table, its columns with type and meaning."""
    L = ["| type | in Parquet / in CSV |", "|---|---|"]
    L += [f"| `{k}` | {v} |" for k, v in TYPES.items()]
    for t in TABLES:
        L += ["", f"### `{t.name}` (from `{t.topic}`)", "", t.doc, "",
              "| column | type | meaning |", "|---|---|---|"]
        L += [f"| `{c.name}` | {c.type} | {c.doc.replace('|', '/')} |" for c in t.columns]
    return "\n".join(L)


BEGIN = "<!-- BEGIN TABLES (generated: python -m chronos_py.export.spec --write docs/export.md) -->"
END = "<!-- END TABLES -->"


def write_docs(path) -> bool:
    """Replace the generated part of ``path`` (between BEGIN/END); True if it changed."""
    from pathlib import Path
    p = Path(path)
    text = p.read_text(encoding="utf-8")
    a, b = text.index(BEGIN) + len(BEGIN), text.index(END)
    new = text[:a] + "\n" + markdown() + "\n" + text[b:]
    if new != text:
        p.write_text(new, encoding="utf-8")
    return new != text


if __name__ == "__main__":
    import sys
    if len(sys.argv) == 3 and sys.argv[1] == "--write":
        print("updated" if write_docs(sys.argv[2]) else "up to date", sys.argv[2])
    else:
        print(markdown())
