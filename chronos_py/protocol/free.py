"""The free session (``chronos-server`` without ``--protocol``) as a one-trial protocol.

:func:`free_session_plan` turns the free session's flags into a :class:`SessionPlan` of one
condition ``free``, run by the same session machine as every protocol: waiting (starting
without the missing participants after ``wait_timeout_s``) -> countdown -> trial (for
``duration_s``, or until stopped when None) -> optional questionnaire -> end.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

from .schedule import Schedule, ScheduledTrial
from .session import SessionPlan
from .spec import ProtocolSpec

FREE = "free"


def free_session_plan(roster: Sequence[int], *, session: str, recording_path: Path | None,
                      graph: str = "ring", directed: bool = False,
                      adjacency: tuple[tuple[int, ...], ...] | None = None, avatar: str = "none",
                      policy: str | None = None, fixed_omega: float | None = None,
                      coupling: float = 1.25, duration_s: float | None = None,
                      countdown_s: float = 3.0, wait_timeout_s: float | None = 60.0,
                      questionnaire: bool = False, questionnaire_timeout_s: float = 10.0,
                      seed: int | None = None) -> SessionPlan:
    """The plan of a free session over ``roster`` (ids in graph order). ``adjacency``: a custom
    graph over ``roster`` order (``chronos_py.server.trial.parse_edges``). ``duration_s`` None:
    the trial lasts until the session is stopped (the plan's trial length is then 0 and the
    machine runs it open-ended)."""
    ids = list(roster)
    graph_spec: dict = {"kind": graph, "directed": directed}
    if adjacency is not None:
        graph_spec["edges"] = [[ids[i], ids[j]] for i, row in enumerate(adjacency)
                               for j, v in enumerate(row) if v]
    condition: dict = {"graph": FREE, "questionnaire": questionnaire}
    avatars: dict = {}
    policies: dict = {}
    if avatar != "none":
        condition["avatar"] = FREE
        avatars[FREE] = {"kind": avatar, "coupling": float(coupling)}
        if avatar == "ca":
            avatars[FREE]["policy"] = FREE
            policies[FREE] = {"file": str(policy)}
        elif avatar == "fixed":
            avatars[FREE]["omega"] = float(fixed_omega)
    spec = ProtocolSpec.model_validate({
        "name": FREE, "participants": len(ids), "participant_ids": ids, "seed": int(seed or 0),
        "timing": {"trial_s": float(duration_s or 0.0), "countdown_s": float(countdown_s),
                   "rest_s": 0.0, "wait_timeout_s": None if wait_timeout_s is None else float(wait_timeout_s),
                   "on_wait_timeout": "start"},
        "questionnaire": {"timeout_s": float(questionnaire_timeout_s)},
        "graphs": {FREE: graph_spec}, "policies": policies, "avatars": avatars,
        "conditions": {FREE: condition}, "blocks": [{"conditions": [FREE], "order": "fixed"}],
    })
    # the ball order follows --seed itself, as the slot seed of the one trial
    schedule = Schedule(protocol=FREE, seed=int(seed or 0), trials=[ScheduledTrial(
        index=0, condition=FREE, block=0, repetition=0, slot_seed=int(seed or 0))])
    path = recording_path if recording_path is not None else Path("")
    plan = SessionPlan(spec, "", None, schedule, session, path.parent, path, wire_session=session)
    plan.policies = {name: {"file": p.file, "path": p.file} for name, p in spec.policies.items()}
    return plan
