"""What the runner hands the coordinator before each trial: :class:`TrialSetup`.

Conventions (the coordinator's contract, see docs/protocols.md):

* ``participant_ids`` lists the humans in graph order; ``graph_adjacency[i][j] = 1`` means
  participant ``participant_ids[i]`` sees participant ``participant_ids[j]``'s ball.
* ``avatar`` is None for no avatar. An *added* avatar (CA, NA) is seen by ``attach`` and, in
  ``bidirectional`` mode, observes ``observes`` (= ``attach`` unless given).
* A *replacing* avatar (CA-RC, CA-RF): ``replaces`` is the replaced participant; the adjacency is
  the condition's full graph (the replaced participant included) and the coordinator cuts them
  out: those who saw them (``attach``) see the avatar in their place, the avatar observes those
  they saw (``observes``, informative: the coordinator derives it from the adjacency), and the
  replaced participant sees nobody. ``replaced_behaviour``: "rest" (their screen asks them to
  rest) or "alone" (they move with no balls). Their hand is still received, estimated, recorded.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from chronos_py.core.graphs import make_graph


class AvatarSetup(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    kind: Literal["ca", "naive", "fixed"]
    name: str = Field(description="the avatar's name in the protocol")
    policy: str | None = Field(default=None, description="ca: the TorchScript file (resolved path)")
    fixed_omega: float | None = Field(default=None, description="fixed: rad/s")
    naive_coefficient: float = 0.25
    coupling: float = Field(default=1.25, description="avatar coupling gain c (rad/s)")
    coupling_normalization: Literal["none", "group_size", "degree"] = "degree"
    mode: Literal["bidirectional", "pacemaker"] = "bidirectional"
    attach: list[int] = Field(description="participant ids that see the avatar")
    observes: list[int] = Field(description="participant ids the avatar observes (bidirectional)")
    replaces: int | None = Field(default=None, description="participant whose slot the avatar takes")
    replaced_behaviour: Literal["rest", "alone"] | None = None
    replacement_rule: str | None = Field(default=None, description="closest | farthest | fixed")
    group_mean_frequency: float | None = Field(default=None, description="rad/s, Solo estimate")
    replaced_frequency: float | None = Field(default=None, description="rad/s, Solo estimate")


class TrialSetup(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    trial_index: int = Field(ge=0)
    n_trials: int = Field(ge=1)
    condition: str
    label: str | None = Field(default=None, description="shown to participants (None: hidden)")
    graph: str = Field(description="graph kind: ring | complete | star | path | solo | custom")
    graph_name: str = Field(description="the graph's name in the protocol")
    directed: bool = False
    participant_ids: list[int]
    graph_adjacency: list[list[int]]
    avatar: AvatarSetup | None = None
    slot_seed: int
    duration_s: float
    questionnaire: bool


def graph_adjacency(kind: str, ids: list[int], directed: bool = False,
                    edges: list[list[int]] | None = None, center: int | None = None) -> np.ndarray:
    """Adjacency (n, n) int over ``ids`` order from a graph kind (core.graphs.make_graph)."""
    n = len(ids)
    index = {p: i for i, p in enumerate(ids)}
    e = [[index[a], index[b]] for a, b in edges] if edges else None
    c = index[center] if center is not None else 0
    return make_graph(kind, n, directed=directed, edges=e, center=c).astype(int)


def replacement(A: np.ndarray, ids: list[int], replaced: int) -> tuple[list[int], list[int]]:
    """For an avatar taking ``replaced``'s place in ``A``: (attach = who saw them, observes = whom
    they saw), participant ids."""
    r = ids.index(replaced)
    attach = [ids[i] for i in range(len(ids)) if A[i, r] and i != r]
    observes = [ids[j] for j in range(len(ids)) if A[r, j] and j != r]
    return attach, observes
