"""One trial's interaction set-up, and the one routing rule that turns it into who sees what.

:class:`TrialSetup` is the single trial model: the session machine builds one before each trial,
the coordinator applies it (``Coordinator.apply_trial``), and the recording's ``/trial``
countdown event carries it. :func:`build_routing` is the only place that decides who sees the
avatar, whom it observes and who is replaced, and the anonymous slot order of every view.

Conventions (docs/protocols.md):

* ``participants`` lists the humans in graph order; ``adjacency[i][j] = 1`` means
  ``participants[i]`` sees ``participants[j]``'s ball (``graph`` names a generated kind when
  ``adjacency`` is None).
* An *added* avatar is seen by ``attach`` (None: every participant) and, in ``bidirectional``
  mode, observes the same participants; a ``pacemaker`` observes nobody.
* A *replacing* avatar takes ``replaces``'s place in the full graph: those who saw the replaced
  participant see the avatar instead, the avatar observes those the replaced participant saw, and
  the replaced participant sees nobody (``replaced_behaviour``: their screen asks them to
  ``rest``, or they move ``alone``). Their hand is still received, estimated and recorded.

The recorded JSON keeps the keys ``participant_ids`` and ``graph_adjacency`` (aliases of
``participants`` and ``adjacency``); both spellings are accepted on input.

Pure (no I/O, no clocks).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from chronos_py.core import graphs

AVATAR = "avatar"
"""The identity of the avatar's slot in a view (humans are ``p<id>``)."""

_MODEL = ConfigDict(extra="forbid", frozen=True, validate_by_name=True, validate_by_alias=True,
                    serialize_by_alias=True)


class AvatarSetup(BaseModel):
    """The avatar of a trial: its controller, its coupling and where it sits in the graph."""

    model_config = _MODEL

    kind: Literal["ca", "naive", "fixed"]
    name: str | None = Field(default=None, description="the avatar's name in the protocol")
    policy: str | None = Field(default=None, description="ca: the TorchScript file (path or bundled name)")
    fixed_omega: float | None = Field(default=None, description="fixed: rad/s")
    naive_coefficient: float | None = Field(
        default=None, description="naive: memory a (None: derived from the tick, core.avatars)")
    coupling: float = Field(default=1.25, description="avatar coupling gain c (rad/s)")
    coupling_normalization: Literal["none", "group_size", "degree"] = "degree"
    mode: Literal["bidirectional", "pacemaker"] = "bidirectional"
    attach: tuple[int, ...] | None = Field(
        default=None, description="participant ids that see the avatar (None: everyone, or the "
        "replaced participant's viewers)")
    observes: tuple[int, ...] | None = Field(
        default=None, description="participant ids the avatar observes, as build_routing derived "
        "them (filled in by with_routing for the record; not read back)")
    replaces: int | None = Field(default=None, description="participant whose slot the avatar takes")
    replaced_behaviour: Literal["rest", "alone"] | None = Field(
        default=None, description="the replaced participant's screen (rest when replaces is set "
        "and this is not)")
    replacement_rule: str | None = Field(default=None, description="closest | farthest | fixed")
    group_mean_frequency: float | None = Field(default=None, description="rad/s, Solo estimate")
    replaced_frequency: float | None = Field(default=None, description="rad/s, Solo estimate")
    initial_theta: float = Field(default=math.pi / 2, description="the avatar's phase at the "
                                 "trial's first ball tick (rad)")
    initial_omega: float = Field(default=0.0, description="its frequency then (rad/s)")

    @model_validator(mode="before")
    @classmethod
    def _replaced_rests_by_default(cls, data):
        if isinstance(data, Mapping) and data.get("replaces") is not None \
                and data.get("replaced_behaviour") is None:
            data = {**data, "replaced_behaviour": "rest"}
        return data


class TrialSetup(BaseModel):
    """One trial's interaction set-up (see the module docstring for the conventions)."""

    model_config = _MODEL

    participants: tuple[int, ...] = Field(alias="participant_ids")
    graph: str = Field(default="ring", description="graph kind: ring | complete | star | path | solo | custom")
    graph_name: str | None = Field(default=None, description="the graph's name in the protocol")
    directed: bool = False
    adjacency: tuple[tuple[int, ...], ...] | None = Field(
        default=None, alias="graph_adjacency", description="(n, n) over participants (None: from graph)")
    avatar: AvatarSetup | None = None
    trial_index: int | None = Field(default=None, ge=0)
    n_trials: int = Field(default=1, ge=1)
    condition: str | None = None
    label: str | None = Field(default=None, description="shown to participants (None: hidden)")
    slot_seed: int = 0
    duration_s: float | None = Field(default=None, description="planned length (None: until stopped)")
    questionnaire: bool = False

    def matrix(self) -> np.ndarray:
        """Adjacency (n, n) int over ``participants`` order."""
        n = len(self.participants)
        if self.adjacency is not None:
            A = graphs.from_adjacency(self.adjacency)
            if A.shape[0] != n:
                raise ValueError(f"adjacency is {A.shape[0]}x{A.shape[0]} but the trial has {n} participants")
            return A
        return graphs.make_graph(self.graph, n, self.directed)


def from_setup(setup: TrialSetup | Mapping) -> TrialSetup:
    """``setup`` itself, or a :class:`TrialSetup` validated from its dict / recorded JSON form."""
    if isinstance(setup, TrialSetup):
        return setup
    if isinstance(setup, Mapping):
        return TrialSetup.model_validate(dict(setup))
    raise TypeError(f"a trial set-up is a TrialSetup or a mapping, not {type(setup).__name__}")


def graph_adjacency(kind: str, ids: list[int], directed: bool = False,
                    edges: list[list[int]] | None = None, center: int | None = None) -> np.ndarray:
    """Adjacency (n, n) int over ``ids`` order; ``edges`` and ``center`` are participant ids."""
    index = {p: i for i, p in enumerate(ids)}
    by_index = [[index[a], index[b]] for a, b in edges] if edges else None
    center_index = index[center] if center is not None else 0
    return graphs.make_graph(kind, len(ids), directed=directed, edges=by_index,
                             center=center_index).astype(int)


@dataclass
class Routing:
    """For each viewer pid, the identities it sees in slot order (slot k = index k-1): a pid or
    :data:`AVATAR`. ``avatar_attach``: pids that see the avatar; ``avatar_observes``: pids the
    avatar observes; ``replaced``: the pid whose place the avatar takes (sees nothing) or None."""

    spec: TrialSetup
    slots: dict[int, list[int | str]] = field(default_factory=dict)
    avatar_attach: tuple[int, ...] = ()
    avatar_observes: tuple[int, ...] = ()
    replaced: int | None = None

    def identity_strings(self, viewer: int) -> list[str]:
        return [AVATAR if s == AVATAR else f"p{s}" for s in self.slots.get(viewer, [])]


def build_routing(setup: TrialSetup) -> Routing:
    """Who sees the avatar, whom it observes, who is replaced, and every viewer's slots, shuffled
    with ``slot_seed`` (stable within a trial, reshuffled between trials)."""
    pids = list(setup.participants)
    if len(set(pids)) != len(pids):
        raise ValueError(f"participant ids repeat in the trial: {pids}")
    A = setup.matrix()
    index = {p: i for i, p in enumerate(pids)}
    av = setup.avatar
    replaced = None
    attach: list[int] = []
    observes: list[int] = []
    if av is not None:
        if av.replaces is not None:
            if av.replaces not in index:
                raise ValueError(f"avatar replaces participant {av.replaces}, not in the trial {pids}")
            replaced = int(av.replaces)
            r = index[replaced]
            viewers = [pids[i] for i in range(len(pids)) if A[i, r] > 0 and i != r]
            attach = list(av.attach) if av.attach is not None else viewers
            observes = [pids[j] for j in range(len(pids)) if A[r, j] > 0 and j != r]
        else:
            attach = list(av.attach) if av.attach is not None else list(pids)
            observes = list(attach)
        for p in attach:
            if p not in index:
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
        rng = np.random.default_rng([int(setup.slot_seed) & 0xFFFFFFFF, viewer])
        order = rng.permutation(len(seen))
        slots[viewer] = [seen[k] for k in order]
    return Routing(setup, slots, tuple(attach), tuple(observes), replaced)


def with_routing(setup: TrialSetup) -> TrialSetup:
    """``setup`` with its avatar's ``attach`` and ``observes`` as :func:`build_routing` resolves
    them, so that the recorded set-up states them explicitly."""
    if setup.avatar is None:
        return setup
    routing = build_routing(setup)
    avatar = setup.avatar.model_copy(update={"attach": routing.avatar_attach,
                                             "observes": routing.avatar_observes})
    return setup.model_copy(update={"avatar": avatar})
