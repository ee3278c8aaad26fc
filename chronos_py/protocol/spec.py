"""Protocol files: the pydantic models of an experiment, and their strict YAML loader.

    from chronos_py.protocol.spec import load_protocol
    spec = load_protocol("five_conditions.yaml")   # a bare name finds the bundled protocol
    spec.conditions["CA-RC"].replace               # "closest"

A protocol names its graphs, policies, avatars and conditions, and lists blocks of trials; a lab
writes a new experiment by writing a new file (docs/protocols.md describes every field).

Errors: :class:`ProtocolError` names the file, the line, the field path and the reason, e.g.
``protocols/x.yaml:12: conditions.CA.avatar: unknown avatar 'cax' (defined: ca, naive)``.
Unknown keys are rejected; YAML 1.1 booleans (yes/no/on/off) are not booleans here.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from chronos_py import resources

from .yamlload import YamlError, load_with_marks

Name = Annotated[str, Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.+-]+$")]
Seconds = Annotated[float, Field(ge=0, allow_inf_nan=False)]


class Spec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)


class GraphSpec(Spec):
    """An interaction graph among the humans (A_ij = 1: participant i sees participant j)."""

    kind: Literal["ring", "complete", "star", "path", "solo", "custom"]
    directed: bool = False
    center: int | None = Field(default=None, description="star: participant id of the centre "
                                                          "(default: the first participant)")
    edges: list[list[int]] | None = Field(default=None, description="custom: [i, j] participant "
                                          "id pairs (i sees j; both ways unless directed)")


class PolicySpec(Spec):
    """A TorchScript policy file: a bare name (bundled policies/) or a path relative to the protocol."""

    file: str = Field(min_length=1)


class AvatarSpec(Spec):
    """An avatar kind and its parameters."""

    kind: Literal["ca", "naive", "fixed"]
    policy: Name | None = Field(default=None, description="ca: a key of `policies`")
    coefficient: float = Field(default=0.25, ge=0, le=1, allow_inf_nan=False,
                               description="naive: a in omega_a(k) = a omega_a(k-1) + (1-a) mean theta_dot")
    omega: float | None = Field(default=None, allow_inf_nan=False, description="fixed: rad/s")
    coupling: float = Field(default=1.25, ge=0, allow_inf_nan=False,
                            description="the avatar's coupling gain c (rad/s)")
    coupling_normalization: Literal["none", "group_size", "degree"] = "degree"
    mode: Literal["bidirectional", "pacemaker"] = Field(
        default="bidirectional", description="bidirectional: the avatar also sees its humans")


class ConditionSpec(Spec):
    """One experimental condition."""

    graph: Name = Field(description="a key of `graphs`")
    avatar: Name | None = Field(default=None, description="a key of `avatars`, or null (no avatar)")
    attach: Literal["all"] | list[int] = Field(
        default="all", description="an added avatar: participant ids that see it (and it sees)")
    replace: Literal["closest", "farthest"] | int | None = Field(
        default=None, description="the avatar takes the slot of the participant whose Solo "
        "frequency is closest to / farthest from the group mean, or of a fixed participant id")
    replaced_behaviour: Literal["rest", "alone"] | None = Field(
        default=None, description="the replaced participant's screen: rest, or move alone "
        "(default: the protocol's replaced_behaviour)")
    questionnaire: bool = Field(default=True, description="ask the avatar question after the trial")
    estimates_frequency: bool = Field(default=False, description="Solo-like: the trial's phases "
                                      "estimate each participant's natural frequency")
    trial_s: Seconds | None = Field(default=None, description="overrides timing.trial_s")
    label: str | None = Field(default=None, max_length=128, description="shown to participants "
                              "(default: none, so the condition is not disclosed)")


class BlockSpec(Spec):
    """Trials of ``conditions`` × ``repeats``: in the listed order, or mixed at random (seeded)."""

    conditions: list[Name] = Field(min_length=1)
    repeats: int = Field(default=1, ge=1, le=1000)
    order: Literal["fixed", "shuffled"] = "shuffled"


class TimingSpec(Spec):
    trial_s: Seconds = Field(description="trial duration (s)")
    countdown_s: Seconds = 5.0
    rest_s: Seconds = Field(default=10.0, description="rest after each trial (s), after the questionnaire")
    wait_timeout_s: Seconds | None = Field(
        default=None, description="participants missing this long: give up (exit non-zero) or start "
        "without them (on_wait_timeout); null: wait forever")
    on_wait_timeout: Literal["abort", "start"] = Field(
        default="abort", description="abort: end the session; start: run the trial with those present "
        "(needs participant_loss: continue)")


class QuestionnaireSpec(Spec):
    text: str = Field(default="Do you think a virtual player played with you? If so, which ball was it?",
                      max_length=2000)
    none_label: str = Field(default="none", max_length=200)
    timeout_s: Seconds = 30.0


class ProtocolSpec(Spec):
    """A whole experiment."""

    version: Literal[1] = 1
    name: Name
    description: str = ""
    participants: int = Field(ge=1, le=1000, description="number of humans expected")
    participant_ids: list[int] | None = Field(
        default=None, description="their ids in graph order (default 1..participants)")
    seed: int = Field(ge=0, description="seed of the trial order and the ball shuffles")
    timing: TimingSpec
    questionnaire: QuestionnaireSpec = QuestionnaireSpec()
    replaced_behaviour: Literal["rest", "alone"] = "rest"
    participant_loss: Literal["continue", "abort"] = Field(
        default="continue", description="a participant leaves mid-trial: the trial goes on "
        "(continue), or is aborted and run again when everyone is back (abort)")
    participant_fields: list[Name] = Field(
        default_factory=list, description="what the experimenter enters per participant before the "
        "first trial besides the subject code (e.g. age, handedness): recorded, never sent to "
        "participants")
    graphs: dict[Name, GraphSpec] = Field(min_length=1)
    policies: dict[Name, PolicySpec] = Field(default_factory=dict)
    avatars: dict[Name, AvatarSpec] = Field(default_factory=dict)
    conditions: dict[Name, ConditionSpec] = Field(min_length=1)
    blocks: list[BlockSpec] = Field(min_length=1)

    @property
    def ids(self) -> list[int]:
        return list(self.participant_ids) if self.participant_ids else list(range(1, self.participants + 1))

    def trial_seconds(self, condition: str) -> float:
        c = self.conditions[condition]
        return self.timing.trial_s if c.trial_s is None else c.trial_s


class ProtocolError(ValueError):
    """A protocol file is unreadable or invalid. ``problems``: (line, field path, reason)."""

    def __init__(self, file: str, problems: list[tuple[int | None, str, str]]):
        self.file = file
        self.problems = problems
        lines = [f"{file}{f':{ln}' if ln else ''}: {path or '<top>'}: {reason}"
                 for ln, path, reason in problems]
        super().__init__(lines[0] if len(lines) == 1 else
                         f"{len(lines)} problems in {file}:\n  " + "\n  ".join(lines))


def _path_str(loc: tuple) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


def _line(lines: dict[tuple, int], loc: tuple) -> int | None:
    loc = tuple(loc)
    while loc and loc not in lines:
        loc = loc[:-1]
    return lines.get(loc)


def _pydantic_loc(err: dict) -> tuple:
    """Drop pydantic's union-branch labels (e.g. 'literal['all']', 'list[int]') from a loc."""
    return tuple(p for p in err["loc"] if not (isinstance(p, str) and ("[" in p or p in
                 ("int", "str", "float", "bool", "none"))))


def _reason(err: dict) -> str:
    if err["type"] == "extra_forbidden":
        return "unknown key"
    if err["type"] == "missing":
        return "required field missing"
    msg = err["msg"]
    if "input" in err and err["type"] not in ("missing",) and not isinstance(err["input"], (dict, list)):
        msg += f" (got {err['input']!r})"
    return msg


def _check_references(spec: ProtocolSpec) -> list[tuple[tuple, str]]:
    """Cross-field checks pydantic cannot express: names defined, ids consistent, Solo first."""
    bad: list[tuple[tuple, str]] = []
    ids = spec.ids
    if spec.participant_ids is not None:
        if len(spec.participant_ids) != spec.participants:
            bad.append((("participant_ids",), f"lists {len(spec.participant_ids)} ids, "
                        f"participants is {spec.participants}"))
        if len(set(spec.participant_ids)) != len(spec.participant_ids):
            bad.append((("participant_ids",), "ids must be unique"))
        if any(i < 1 or i > 9999 for i in spec.participant_ids):
            bad.append((("participant_ids",), "ids must be in 1..9999"))
    known = set(ids)
    if len(set(spec.participant_fields)) != len(spec.participant_fields):
        bad.append((("participant_fields",), "field names must be unique"))
    if "subject_code" in spec.participant_fields:
        bad.append((("participant_fields",), "subject_code is always asked: leave it out"))
    if spec.timing.on_wait_timeout == "start" and spec.participant_loss == "abort":
        bad.append((("timing", "on_wait_timeout"), "start needs participant_loss: continue (with "
                    "abort every trial started without someone would be aborted)"))

    def names(d) -> str:
        return ", ".join(d) or "none"

    for gname, g in spec.graphs.items():
        where = ("graphs", gname)
        if g.kind == "custom" and not g.edges:
            bad.append((where + ("edges",), "a custom graph needs edges"))
        if g.kind != "custom" and g.edges is not None:
            bad.append((where + ("edges",), f"edges only apply to kind custom, not {g.kind}"))
        for k, e in enumerate(g.edges or []):
            if len(e) != 2 or e[0] == e[1] or not set(e) <= known:
                bad.append((where + ("edges", k), f"an edge is two different participant ids of "
                            f"{sorted(known)}, got {e}"))
        if g.center is not None and g.center not in known:
            bad.append((where + ("center",), f"{g.center} is not a participant id ({sorted(known)})"))
        if g.kind == "ring" and len(ids) < 3:
            bad.append((where + ("kind",), "a ring needs at least 3 participants"))
    for aname, a in spec.avatars.items():
        where = ("avatars", aname)
        if a.kind == "ca":
            if a.policy is None:
                bad.append((where + ("policy",), "a ca avatar needs a policy"))
            elif a.policy not in spec.policies:
                bad.append((where + ("policy",), f"unknown policy {a.policy!r} (defined: {names(spec.policies)})"))
        elif a.policy is not None:
            bad.append((where + ("policy",), f"only a ca avatar takes a policy, this one is {a.kind}"))
        if a.kind == "fixed" and a.omega is None:
            bad.append((where + ("omega",), "a fixed avatar needs omega (rad/s)"))
    estimating_seen = False
    for bi, block in enumerate(spec.blocks):
        for ci, cname in enumerate(block.conditions):
            if cname not in spec.conditions:
                bad.append((("blocks", bi, "conditions", ci), f"unknown condition {cname!r} "
                            f"(defined: {names(spec.conditions)})"))
                continue
            c = spec.conditions[cname]
            if c.replace in ("closest", "farthest") and not estimating_seen:
                bad.append((("blocks", bi, "conditions", ci), f"condition {cname!r} replaces the "
                            f"{c.replace} participant by Solo frequency, but no earlier block runs "
                            "a condition with estimates_frequency: true"))
        if any(spec.conditions.get(n) and spec.conditions[n].estimates_frequency for n in block.conditions):
            estimating_seen = True
    used = {n for b in spec.blocks for n in b.conditions}
    for cname, c in spec.conditions.items():
        where = ("conditions", cname)
        if c.graph not in spec.graphs:
            bad.append((where + ("graph",), f"unknown graph {c.graph!r} (defined: {names(spec.graphs)})"))
        if c.avatar is not None and c.avatar not in spec.avatars:
            bad.append((where + ("avatar",), f"unknown avatar {c.avatar!r} (defined: {names(spec.avatars)})"))
        if c.avatar is None:
            if c.replace is not None:
                bad.append((where + ("replace",), "replace needs an avatar"))
            if c.attach != "all":
                bad.append((where + ("attach",), "attach needs an avatar"))
        if isinstance(c.attach, list):
            if not c.attach:
                bad.append((where + ("attach",), "attach lists no participant"))
            for k, pid in enumerate(c.attach):
                if pid not in known:
                    bad.append((where + ("attach", k), f"{pid} is not a participant id ({sorted(known)})"))
        if c.replace is not None and c.attach != "all":
            bad.append((where + ("attach",), "a replacing avatar is attached where the replaced "
                        "participant was: leave attach out"))
        if isinstance(c.replace, int) and c.replace not in known:
            bad.append((where + ("replace",), f"{c.replace} is not a participant id ({sorted(known)})"))
        if c.estimates_frequency and c.avatar is not None:
            bad.append((where + ("estimates_frequency",), "a frequency-estimating (Solo) trial "
                        "must have no avatar"))
        if cname not in used:
            bad.append((where, "condition is defined but no block uses it"))
    return bad


def parse_protocol(text: str, file: str = "<protocol>") -> ProtocolSpec:
    """Validate protocol YAML ``text``; ``file`` names it in errors."""
    try:
        data, lines = load_with_marks(text)
    except YamlError as exc:
        raise ProtocolError(file, [(exc.line, _path_str(exc.path), exc.reason)]) from None
    if not isinstance(data, dict):
        raise ProtocolError(file, [(1, "", f"a protocol is a mapping of fields, got "
                                           f"{type(data).__name__}")])
    try:
        spec = ProtocolSpec.model_validate(data)
    except ValidationError as exc:
        problems = []
        for err in exc.errors():
            loc = _pydantic_loc(err)
            problems.append((_line(lines, loc), _path_str(loc), _reason(err)))
        raise ProtocolError(file, problems) from None
    bad = _check_references(spec)
    if bad:
        raise ProtocolError(file, [(_line(lines, loc), _path_str(loc), reason) for loc, reason in bad])
    return spec


def load_protocol(name_or_path: str | Path) -> ProtocolSpec:
    """Load a protocol: an existing path, or a bare name of a bundled protocol (``.yaml`` optional)."""
    path = resolve_protocol(name_or_path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ProtocolError(str(path), [(None, "", f"cannot read: {exc}")]) from None
    return parse_protocol(text, str(path))


def resolve_protocol(name_or_path: str | Path) -> Path:
    """The file of a protocol given by path or bundled bare name (FileNotFoundError if none)."""
    p = Path(name_or_path)
    if p.exists():
        return p
    if p.suffix not in (".yaml", ".yml"):
        try:
            return resources.find("protocols", p.name + ".yaml")
        except FileNotFoundError:
            pass
    return resources.find("protocols", p)


def resolve_policy_file(spec_file: Path | None, file: str) -> Path:
    """A policy file named in a protocol: a path (relative to the protocol file's folder) or a
    bundled bare name."""
    p = Path(file)
    if not p.is_absolute() and spec_file is not None and (spec_file.parent / p).exists():
        return spec_file.parent / p
    return resources.find("policies", p)
