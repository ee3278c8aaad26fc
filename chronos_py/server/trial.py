"""What a trial looks like to the coordinator: who sees whom, the avatar, and the anonymous slots.

:class:`TrialSpec` is the coordinator's own description; :func:`from_setup` also accepts the
protocol runner's ``TrialSetup`` (duck-typed, see ``/docs/wire-protocol.md`` "Driving the
coordinator"). :func:`build_routing` turns a spec into, for every viewer, the list of identities
it sees in slot order (slot k = index k-1), shuffled with ``slot_seed`` (stable within a trial,
reshuffled between trials). Pure (no I/O, no clocks).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, Sequence

import numpy as np

from chronos_py.core import graphs

AVATAR = "avatar"
AvatarKind = Literal["none", "ca", "naive", "fixed"]


@dataclass(frozen=True)
class AvatarSpec:
    """The avatar of a trial.

    ``attach``: participants that see the avatar (None = all, or the replaced participant's
    viewers when ``replaces`` is set). ``mode``: bidirectional (the avatar observes the attached
    participants) or pacemaker (observes nobody). ``replaces``: the participant whose ball the
    avatar takes (its viewers see the avatar instead; the avatar observes whom it saw).
    ``coupling`` c (rad/s) and its ``coupling_normalization`` (degree = c / number observed, as
    the deployed avatar) shape the avatar's own Kuramoto term.
    """

    kind: AvatarKind = "ca"
    policy: str | None = None
    fixed_omega: float | None = None
    attach: tuple[int, ...] | None = None
    mode: Literal["bidirectional", "pacemaker"] = "bidirectional"
    replaces: int | None = None
    replaced_behaviour: Literal["rest", "alone"] = "rest"
    naive_coefficient: float | None = None
    coupling: float = 1.25
    coupling_normalization: Literal["none", "group_size", "degree"] = "degree"
    initial_theta: float = float(np.pi / 2)
    initial_omega: float = 0.0


@dataclass(frozen=True)
class TrialSpec:
    """One trial's interaction set-up. ``adjacency[i][j] = 1``: participants[i] sees participants[j]."""

    participants: tuple[int, ...]
    graph: str = "ring"
    directed: bool = False
    adjacency: tuple[tuple[int, ...], ...] | None = None
    avatar: AvatarSpec | None = None
    trial_index: int | None = None
    condition: str | None = None
    slot_seed: int = 0

    def matrix(self) -> np.ndarray:
        """Adjacency (n, n) over ``participants`` order."""
        n = len(self.participants)
        if self.adjacency is not None:
            A = graphs.from_adjacency(self.adjacency)
            if A.shape[0] != n:
                raise ValueError(f"adjacency is {A.shape[0]}x{A.shape[0]} but the trial has {n} participants")
            return A
        return graphs.make_graph(self.graph, n, self.directed)


def _get(obj, name, default=None):
    return getattr(obj, name, default) if not isinstance(obj, dict) else obj.get(name, default)


def from_setup(setup) -> TrialSpec:
    """A :class:`TrialSpec` from itself, a dict, or the protocol runner's ``TrialSetup``."""
    if isinstance(setup, TrialSpec):
        return setup
    pids = _get(setup, "participant_ids", None) or _get(setup, "participants")
    if pids is None:
        raise ValueError("trial setup lacks participant_ids")
    adj = _get(setup, "graph_adjacency", None) or _get(setup, "adjacency", None)
    av = _get(setup, "avatar", None)
    avatar = None
    if av is not None and not isinstance(av, AvatarSpec):
        kind = _get(av, "kind", "ca")
        if kind not in (None, "none"):
            attach = _get(av, "attach", None)
            kw = {k: _get(av, k) for k in ("policy", "fixed_omega", "replaces", "naive_coefficient")}
            extra = {}
            for k in ("coupling", "coupling_normalization", "initial_theta", "initial_omega", "mode",
                      "replaced_behaviour"):
                val = _get(av, k, None)
                if val is not None:
                    extra[k] = val
            avatar = AvatarSpec(kind=kind, attach=tuple(int(a) for a in attach) if attach else None,
                                **kw, **extra)
    elif isinstance(av, AvatarSpec):
        avatar = av if av.kind != "none" else None
    return TrialSpec(
        participants=tuple(int(p) for p in pids),
        graph=g if isinstance(g := _get(setup, "graph", None), str) else ("custom" if adj is not None else "ring"),
        directed=bool(_get(setup, "directed", False)),
        adjacency=tuple(tuple(int(x) for x in row) for row in adj) if adj is not None else None,
        avatar=avatar,
        trial_index=_get(setup, "trial_index"),
        condition=_get(setup, "condition"),
        slot_seed=int(_get(setup, "slot_seed", 0) or 0),
    )


@dataclass
class Routing:
    """For each viewer pid, identities in slot order: a pid (int) or :data:`AVATAR`.

    ``avatar_attach``: pids that see the avatar; ``avatar_observes``: pids the avatar observes;
    ``replaced``: the pid whose place the avatar takes (sees nothing) or None.
    """

    spec: TrialSpec
    slots: dict[int, list[int | str]] = field(default_factory=dict)
    avatar_attach: tuple[int, ...] = ()
    avatar_observes: tuple[int, ...] = ()
    replaced: int | None = None

    def identity_strings(self, viewer: int) -> list[str]:
        return [AVATAR if s == AVATAR else f"p{s}" for s in self.slots.get(viewer, [])]


def build_routing(spec: TrialSpec) -> Routing:
    """Compute the slots of every viewer and the avatar's attachments for ``spec``."""
    pids = list(spec.participants)
    if len(set(pids)) != len(pids):
        raise ValueError(f"participant ids repeat in the trial: {pids}")
    A = spec.matrix()
    idx = {p: i for i, p in enumerate(pids)}
    av = spec.avatar
    replaced = None
    attach: list[int] = []
    observes: list[int] = []
    if av is not None:
        if av.replaces is not None:
            if av.replaces not in idx:
                raise ValueError(f"avatar replaces participant {av.replaces}, not in the trial {pids}")
            replaced = int(av.replaces)
            r = idx[replaced]
            viewers = [pids[i] for i in range(len(pids)) if A[i, r] > 0 and i != r]
            attach = list(av.attach) if av.attach is not None else viewers
            observes = [pids[j] for j in range(len(pids)) if A[r, j] > 0 and j != r]
        else:
            attach = list(av.attach) if av.attach is not None else list(pids)
            observes = list(attach)
        for p in attach:
            if p not in idx:
                raise ValueError(f"avatar attached to participant {p}, not in the trial {pids}")
        if av.mode == "pacemaker":
            observes = []
    slots: dict[int, list[int | str]] = {}
    for i, viewer in enumerate(pids):
        if viewer == replaced:
            slots[viewer] = []
            continue
        seen: list[int | str] = [pids[j] for j in range(len(pids)) if A[i, j] > 0 and pids[j] != replaced]
        if av is not None and viewer in attach:
            seen.append(AVATAR)
        rng = np.random.default_rng([int(spec.slot_seed) & 0xFFFFFFFF, viewer])
        order = rng.permutation(len(seen))
        slots[viewer] = [seen[k] for k in order]
    return Routing(spec, slots, tuple(attach), tuple(observes), replaced)


def parse_participants(text: str) -> list[int]:
    """``"5"`` -> [1..5]; ``"1-5"`` -> [1..5]; ``"1,3,4"``; ``"2-3,7"``."""
    out: list[int] = []
    s = str(text).strip()
    if s.isdigit() and "," not in s:
        n = int(s)
        if n < 1:
            raise ValueError(f"participant count must be >= 1, got {text!r}")
        return list(range(1, n + 1))
    for part in s.split(","):
        part = part.strip()
        if "-" in part:
            a, b = part.split("-", 1)
            if not (a.isdigit() and b.isdigit()) or int(a) < 1 or int(b) < int(a):
                raise ValueError(f"bad participant range {part!r} in {text!r} (use e.g. 1-5)")
            out.extend(range(int(a), int(b) + 1))
        elif part.isdigit() and int(part) >= 1:
            out.append(int(part))
        else:
            raise ValueError(f"bad participant id {part!r} in {text!r}")
    if len(set(out)) != len(out):
        raise ValueError(f"participant ids repeat in {text!r}")
    return out


def default_free_spec(pids: Sequence[int], graph: str = "ring", avatar: AvatarSpec | None = None,
                      slot_seed: int = 0, directed: bool = False) -> TrialSpec:
    return TrialSpec(participants=tuple(pids), graph=graph, directed=directed, avatar=avatar,
                     trial_index=0, condition="free", slot_seed=slot_seed)


def parse_edges(text: str, pids: Sequence[int], directed: bool = False) -> tuple[tuple[int, ...], ...]:
    """Adjacency over ``pids`` order from ``"1-2,2-3"`` (participant ids; i-j: i sees j, and j
    sees i unless ``directed``)."""
    idx = {p: i for i, p in enumerate(pids)}
    edges = []
    for part in str(text).split(","):
        part = part.strip()
        if not part:
            continue
        a, sep, b = part.partition("-")
        if not sep or not a.strip().isdigit() or not b.strip().isdigit():
            raise ValueError(f"bad edge {part!r} in {text!r} (use e.g. 1-2,2-3)")
        i, j = int(a), int(b)
        for p in (i, j):
            if p not in idx:
                raise ValueError(f"edge {part!r}: participant {p} is not in the roster {list(pids)}")
        edges.append((idx[i], idx[j]))
    if not edges:
        raise ValueError("a custom graph needs at least one edge (--edges 1-2,2-3)")
    A = graphs.from_edges(len(pids), edges, directed)
    return tuple(tuple(int(v) for v in row) for row in A)
