"""The coordinator set-up of a scheduled trial: graph, avatar, and (CA-RC / CA-RF) whom the avatar
replaces, chosen from the Solo frequency estimates."""

from __future__ import annotations

import math

import numpy as np

from .schedule import ScheduledTrial
from .solo import choose_replaced
from .spec import ProtocolSpec
from .trial import AvatarSetup, TrialSetup, graph_adjacency, with_routing


def build_setup(spec: ProtocolSpec, trial: ScheduledTrial, n_trials: int,
                solo_means: dict[int, float], policy_paths: dict[str, str]
                ) -> tuple[TrialSetup, str | None]:
    """The set-up of ``trial`` over the protocol's participants, and a note when the replaced
    participant had to be drawn at random (no Solo estimate), seeded by the trial's slot seed.
    ``policy_paths``: protocol policy name -> file. The avatar's attach / observes are resolved
    by :func:`chronos_py.protocol.trial.build_routing`."""
    cond = spec.conditions[trial.condition]
    g = spec.graphs[cond.graph]
    ids = spec.ids
    A = graph_adjacency(g.kind, ids, g.directed, g.edges, g.center)
    avatar = None
    note = None
    if cond.avatar is not None:
        a = spec.avatars[cond.avatar]
        replaced = rule = mean = replaced_frequency = None
        if isinstance(cond.replace, int):
            replaced, rule = cond.replace, "fixed"
        elif cond.replace is not None:
            rule = cond.replace
            try:
                replaced, mean = choose_replaced({p: solo_means.get(p, math.nan) for p in ids}, rule)
                replaced_frequency = solo_means[replaced]
            except ValueError:
                rng = np.random.default_rng(trial.slot_seed)
                replaced = int(ids[int(rng.integers(len(ids)))])
                note = (f"no Solo frequency estimate: the replaced participant p{replaced} "
                        f"was drawn at random (seed {trial.slot_seed})")
                rule = f"{rule} (fallback: random)"
        avatar = AvatarSetup(
            kind=a.kind, name=cond.avatar,
            policy=policy_paths.get(a.policy) if a.policy else None,
            fixed_omega=a.omega, naive_coefficient=a.coefficient, coupling=a.coupling,
            coupling_normalization=a.coupling_normalization, mode=a.mode,
            attach=None if replaced is not None or cond.attach == "all" else tuple(cond.attach),
            replaces=replaced,
            replaced_behaviour=(cond.replaced_behaviour or spec.replaced_behaviour) if replaced is not None else None,
            replacement_rule=rule, group_mean_frequency=mean, replaced_frequency=replaced_frequency)
    setup = TrialSetup(trial_index=trial.index, n_trials=n_trials, condition=trial.condition,
                       label=cond.label, graph=g.kind, graph_name=cond.graph, directed=g.directed,
                       participants=tuple(ids), adjacency=tuple(tuple(int(v) for v in row) for row in A),
                       avatar=avatar, slot_seed=trial.slot_seed,
                       duration_s=spec.trial_seconds(trial.condition), questionnaire=cond.questionnaire)
    return with_routing(setup), note
