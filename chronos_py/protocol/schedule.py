"""The seeded trial schedule of a protocol.

    from chronos_py.protocol.schedule import make_schedule
    schedule = make_schedule(spec)            # seed = spec.seed unless given
    schedule.trials[0].condition              # "Solo"

Each block expands to ``conditions × repeats`` trials: ``fixed`` keeps the listed order repeated
(c1, c2, …, c1, c2, …), ``shuffled`` mixes all of the block's trials with a
``numpy.random.Generator`` seeded by the schedule seed. Every trial also gets a ``slot_seed`` for
the server's reshuffle of the anonymous balls. The same seed always gives the same schedule; a
resumed session reads the schedule from its recording instead of regenerating it.
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from .spec import ProtocolSpec


class ScheduledTrial(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    index: int = Field(ge=0, description="0-based position in the session")
    condition: str
    block: int = Field(ge=0)
    repetition: int = Field(ge=0, description="0-based repetition of this condition in its block")
    slot_seed: int = Field(ge=0, description="seed of the ball-slot shuffle of this trial")


class Schedule(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    protocol: str
    seed: int
    trials: list[ScheduledTrial]

    def __len__(self) -> int:
        return len(self.trials)

    def counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for t in self.trials:
            out[t.condition] = out.get(t.condition, 0) + 1
        return out


def make_schedule(spec: ProtocolSpec, seed: int | None = None) -> Schedule:
    """The trial list of ``spec`` (deterministic for a given seed)."""
    seed = spec.seed if seed is None else int(seed)
    rng = np.random.default_rng(seed)
    trials: list[ScheduledTrial] = []
    for b, block in enumerate(spec.blocks):
        items = [(c, r) for r in range(block.repeats) for c in block.conditions]
        if block.order == "shuffled":
            items = [items[i] for i in rng.permutation(len(items))]
        for cond, rep in items:
            trials.append(ScheduledTrial(index=len(trials), condition=cond, block=b, repetition=rep,
                                         slot_seed=int(rng.integers(0, 2**31 - 1))))
    return Schedule(protocol=spec.name, seed=seed, trials=trials)
