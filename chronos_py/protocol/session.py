"""A session: protocol + seeded schedule + recording file, new or resumed.

    plan = prepare_session("demo.yaml", "recordings")                 # a new session
    plan = prepare_session(None, resume="recordings/S.mcap")   # continue S, beside S.mcap
    with plan.open_recorder({"server": {"tick_hz": 40}}) as rec:
        ...  SessionRun(coordinator, plan, rec, feed).run()      # chronos_py.protocol.runner

A new session gets an id ``<UTC time>-<6 hex>`` and the file ``<DIR>/<id>.mcap``. Resuming
reads the given recording (finished, recovered, or cut short by ``kill -9``: the stream reader
stops at its last complete chunk), takes its recorded protocol and schedule (not the current
files), its Solo frequency estimates and which trials finished, and writes a new file
``<id>.resume<k>.mcap`` of the same session id that starts at the first unfinished trial, in the
resumed recording's folder (or the folder given).
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import secrets
import socket
import subprocess
import sys
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import chronos_py
from chronos_py.recording import Recorder, RecordingReader

from .schedule import Schedule, make_schedule
from .spec import ProtocolError, ProtocolSpec, load_protocol, parse_protocol, resolve_policy_file, \
    resolve_protocol

TOPIC_SESSION = "/session"
TOPIC_TRIAL = "/trial"
TOPIC_QUESTIONNAIRE = "/questionnaire"
TOPIC_SOLO = "/solo_frequency"
TOPIC_OPERATOR = "/operator"
TOPIC_PARTICIPANT_INFO = "/participant_info"


class ResumeError(ValueError):
    """A recording cannot be resumed (what and why)."""


def new_session_id(now: datetime | None = None) -> str:
    """``YYYYmmddTHHMMSSZ-xxxxxx`` (UTC time + 24 random bits; an identifier, not data)."""
    now = now or datetime.now(timezone.utc)
    return f"{now:%Y%m%dT%H%M%SZ}-{secrets.token_hex(3)}"


def file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _git_commit() -> str | None:
    root = Path(chronos_py.__file__).resolve().parent.parent
    if not (root / ".git").exists():
        return None
    try:
        out = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                             text=True, timeout=5)
        return out.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def software_metadata() -> dict[str, str]:
    import mcap
    import numpy
    import pydantic
    info = {"chronos_py": chronos_py.__version__, "python": platform.python_version(),
            "numpy": numpy.__version__, "pydantic": pydantic.VERSION,
            "mcap": getattr(mcap, "__version__", "") or _dist_version("mcap")}
    for mod in ("zenoh", "torch"):
        v = _dist_version("eclipse-zenoh" if mod == "zenoh" else mod)
        if v:
            info[mod] = v
    commit = _git_commit()
    if commit:
        info["git_commit"] = commit
    return info


def _dist_version(name: str) -> str:
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version(name)
    except PackageNotFoundError:
        return ""


def host_metadata() -> dict[str, str]:
    return {"hostname": socket.gethostname(), "platform": platform.platform(),
            "machine": platform.machine(), "pid": str(os.getpid()),
            "cpu_count": str(os.cpu_count() or 0)}


def policy_metadata(spec: ProtocolSpec, spec_file: Path | None) -> dict[str, dict]:
    """Per protocol policy: resolved file name, SHA-256 and its metadata JSON (if beside it).

    Raises ProtocolError when a policy file cannot be found (before the session starts)."""
    out: dict[str, dict] = {}
    for name, p in spec.policies.items():
        try:
            path = resolve_policy_file(spec_file, p.file)
        except FileNotFoundError as exc:
            raise ProtocolError(str(spec_file or "<protocol>"),
                                [(None, f"policies.{name}.file", str(exc))]) from None
        meta_path = path.with_suffix(".json")
        meta = None
        if meta_path.exists():
            try:
                meta = json.loads(meta_path.read_text())
            except (OSError, ValueError) as exc:
                meta = {"error": f"unreadable metadata: {exc}"}
        out[name] = {"file": path.name, "path": str(path), "sha256": file_sha256(path),
                     "metadata": meta}
    return out


@dataclass
class ResumeState:
    """What the previous parts of a session left: finished and skipped trials, the trials the
    operator asked to repeat that have not run again yet, Solo estimates, participant information."""

    source: Path
    part: int
    completed: set[int] = field(default_factory=set)
    skipped: set[int] = field(default_factory=set)
    repeats: list[int] = field(default_factory=list)
    solo: dict[int, dict[int, float]] = field(default_factory=dict)  # pid -> {trial: rad/s}
    participant_info: dict[int, dict[str, str]] = field(default_factory=dict)
    truncated: bool = False


@dataclass
class SessionPlan:
    protocol: ProtocolSpec
    protocol_text: str
    protocol_file: Path | None
    schedule: Schedule
    session_id: str
    record_dir: Path
    recording_path: Path
    part: int = 0
    resume: ResumeState | None = None
    #: per protocol policy name: file, path, sha256, metadata (the recording's "policies" record)
    policies: dict[str, dict] = field(default_factory=dict)
    #: the Zenoh key namespace (``chronos/<wire_session>/...``) clients join: the session id
    #: unless ``--session`` chose another (clients find it on the router without being told)
    wire_session: str = "default"

    @property
    def completed(self) -> set[int]:
        return set(self.resume.completed) if self.resume else set()

    @property
    def skipped(self) -> set[int]:
        return set(self.resume.skipped) if self.resume else set()

    @property
    def repeats(self) -> list[int]:
        return list(self.resume.repeats) if self.resume else []

    @property
    def first_trial(self) -> int | None:
        """Index of the first trial still to run (None: all done)."""
        if self.repeats:
            return self.repeats[0]
        done = self.completed | self.skipped
        for t in self.schedule.trials:
            if t.index not in done:
                return t.index
        return None

    @property
    def participants(self) -> int:
        return self.protocol.participants

    def policy_path(self, name: str) -> str:
        return self.policies[name]["path"]

    def metadata(self) -> dict[str, dict[str, object]]:
        spec = self.protocol
        return {
            "session": {"session_id": self.session_id, "part": str(self.part),
                        "protocol": spec.name,
                        "started_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
                        "previous_file": self.resume.source.name if self.resume else "",
                        "completed_before": sorted(self.completed),
                        "skipped_before": sorted(self.skipped),
                        "repeats_pending": self.repeats,
                        "first_trial": "" if self.first_trial is None else str(self.first_trial),
                        "wire_session": self.wire_session},
            "protocol": {"name": spec.name,
                         "file": self.protocol_file.name if self.protocol_file else "",
                         "sha256": hashlib.sha256(self.protocol_text.encode()).hexdigest(),
                         "yaml": self.protocol_text, "json": spec.model_dump_json()},
            "schedule": {"seed": str(self.schedule.seed), "n_trials": str(len(self.schedule)),
                         "json": self.schedule.model_dump_json()},
            "roster": {"expected": spec.ids, "participants": str(spec.participants),
                       "json": json.dumps({"expected": spec.ids})},
            "policies": {"json": json.dumps(self.policies, default=str)},
            "software": software_metadata(),
            "host": host_metadata(),
        }

    def open_recorder(self, extra_metadata: dict[str, dict[str, object]] | None = None,
                      **recorder_kw) -> Recorder:
        """Create the session's recording file and write its metadata records."""
        rec = Recorder(self.recording_path, session_id="", **recorder_kw)
        try:
            rec.session_id = self.session_id
            for name, data in self.metadata().items():
                rec.add_metadata(name, data)
            for name, data in (extra_metadata or {}).items():
                rec.add_metadata(name, data)
        except BaseException:
            rec.close()
            raise
        return rec


def read_resume_state(path: Path) -> tuple[RecordingReader, ResumeState]:
    """Read what a recording (part k of a session) says about finished trials and Solo estimates."""
    from .records import OperatorRecord, ParticipantInfo, SoloFrequency, TrialEvent
    if not path.exists():
        raise ResumeError(f"cannot resume: {path} does not exist")
    try:
        r = RecordingReader(path)
    except Exception as exc:  # noqa: BLE001
        raise ResumeError(f"cannot resume from {path}: not a readable recording ({exc})") from None
    for name in ("session", "protocol", "schedule"):
        if name not in r.metadata:
            raise ResumeError(f"cannot resume from {path}: it has no {name!r} metadata record "
                              "(not a chronos-server session recording, or cut before its start)")
    meta = r.metadata["session"]
    try:
        part = int(meta.get("part", "0"))
        completed = set(json.loads(meta.get("completed_before", "[]")))
        skipped = set(json.loads(meta.get("skipped_before", "[]")))
        repeats = list(json.loads(meta.get("repeats_pending", "[]")))
    except ValueError as exc:
        raise ResumeError(f"cannot resume from {path}: bad session metadata ({exc})") from None
    state = ResumeState(source=path, part=part, completed=completed, skipped=skipped, repeats=repeats,
                        truncated=r.truncated)
    for m in r.messages([TOPIC_TRIAL, TOPIC_SOLO, TOPIC_OPERATOR, TOPIC_PARTICIPANT_INFO]):
        msg = m.message
        if isinstance(msg, TrialEvent) and msg.event == "stopped":
            # a stop of a trial already done is the run of a requested repeat
            if msg.trial_index in state.completed and msg.trial_index in state.repeats:
                state.repeats.remove(msg.trial_index)
            state.completed.add(msg.trial_index)
        elif isinstance(msg, TrialEvent) and msg.event == "skipped":
            if msg.trial_index in state.repeats:
                state.repeats.remove(msg.trial_index)
            else:
                state.skipped.add(msg.trial_index)
        elif isinstance(msg, OperatorRecord) and msg.action == "repeat" and msg.trial_index is not None:
            state.repeats.append(msg.trial_index)
        elif isinstance(msg, SoloFrequency):
            state.solo[msg.participant] = dict(zip(msg.trials, msg.per_trial))
        elif isinstance(msg, ParticipantInfo):
            state.participant_info[msg.participant] = {"subject_code": msg.subject_code, **msg.fields}
    return r, state


def prepare_session(protocol: str | Path | None, record_dir: str | Path | None = None,
                    resume: str | Path | None = None, seed: int | None = None,
                    session: str | None = None) -> SessionPlan:
    """Load/resolve everything a session needs before any network is opened.

    protocol: a path or a bundled bare name (ignored when resuming: the recorded protocol is
    used, a warning is printed if it names another one). record_dir: the recording folder
    (default: the resumed recording's folder when resuming, else ``recordings``). seed: schedule seed override (new
    sessions only). session: the wire session (Zenoh namespace) clients join; default the
    session id (a resumed session keeps the prefix it recorded). Raises ProtocolError / ResumeError /
    PreflightError (recording folder not writable) with a clear message.
    """
    from chronos_py.wire import keys
    if session is not None:
        keys.check_session(session)
    if resume is not None:
        src = Path(resume)
        record_dir = Path(record_dir) if record_dir is not None else src.parent
        reader, state = read_resume_state(src)
        text = reader.metadata["protocol"].get("yaml", "")
        spec = parse_protocol(text, f"{src.name} (recorded protocol)")
        schedule = Schedule.model_validate_json(reader.metadata["schedule"]["json"])
        if protocol is not None:
            try:
                named = load_protocol(protocol).name
            except (ProtocolError, FileNotFoundError):
                named = str(protocol)
            if named != spec.name:
                print(f"chronos-server: resuming {src.name}: using its recorded protocol "
                      f"{spec.name!r}, not {named!r}", file=sys.stderr)
        if seed is not None and int(seed) != schedule.seed:
            print(f"chronos-server: resuming: the recorded schedule (seed {schedule.seed}) is kept; "
                  f"--seed {seed} ignored", file=sys.stderr)
        sid = reader.session_id
        if not sid:
            raise ResumeError(f"cannot resume from {src}: no session id in it")
        part = state.part + 1
        proto_file = None
        orig = reader.metadata["protocol"].get("file", "")
        if orig:
            try:
                proto_file = resolve_protocol(orig)
            except FileNotFoundError:
                proto_file = None
        path = record_dir / f"{sid}.resume{part}.mcap"
        k = part
        while path.exists():  # never overwrite: a second resume of the same part gets a new name
            k += 1
            path = record_dir / f"{sid}.resume{part}-{k}.mcap"
        plan = SessionPlan(spec, text, proto_file, schedule, sid, record_dir, path, part, state)
        try:
            plan.policies = policy_metadata(spec, proto_file)
        except ProtocolError:
            # the protocol's folder is unknown now: use the recorded policy files if unchanged
            recorded = json.loads(reader.metadata.get("policies", {}).get("json", "{}"))
            for name, info in recorded.items():
                p = Path(info.get("path", ""))
                if not p.exists() or file_sha256(p) != info.get("sha256"):
                    raise ResumeError(f"cannot resume: policy {name!r} ({info.get('file')}) is not "
                                      "where the recording says, or has changed") from None
            plan.policies = recorded
        # the resumed session keeps its key prefix (an old recording's shared "default" gives way
        # to the session's own id)
        recorded = reader.metadata["session"].get("wire_session") or ""
        plan.wire_session = session or (recorded if recorded not in ("", keys.DEFAULT_SESSION) else sid)
    else:
        record_dir = Path(record_dir) if record_dir is not None else Path("recordings")
        if protocol is None:
            raise ProtocolError("<none>", [(None, "", "no protocol given (--protocol NAME|PATH)")])
        try:
            proto_file = resolve_protocol(protocol)
        except FileNotFoundError as exc:
            raise ProtocolError(str(protocol), [(None, "", str(exc))]) from None
        spec = load_protocol(proto_file)
        text = proto_file.read_text(encoding="utf-8")
        schedule = make_schedule(spec, seed)
        sid = new_session_id()
        plan = SessionPlan(spec, text, proto_file, schedule, sid, record_dir, record_dir / f"{sid}.mcap")
        plan.policies = policy_metadata(spec, plan.protocol_file)
        plan.wire_session = session or sid  # the key prefix is the session's own id by default
    from chronos_py.security.preflight import check_recording_dir
    check_recording_dir(record_dir)  # a clear error now, not mid-session
    return plan
