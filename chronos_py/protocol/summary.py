"""What a session did: per trial outcome, per condition means, and the end-of-session text."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from .records import QuestionnaireResult


class ConditionMean(NamedTuple):
    """Means over the finished trials of one condition (NaN where no trial had a value)."""

    r_net: float
    r_tot: float
    trials: int


@dataclass
class TrialOutcome:
    """One run of a trial. ``status``: stopped | aborted. ``still``: participants whose hand did
    not move during it (phaselog.STILL_RANGE) or whose Solo frequency was ~0."""

    index: int
    condition: str
    status: str
    r_net: float | None
    r_tot: float | None
    missing: list[int]
    still: list[int] = field(default_factory=list)


@dataclass
class SessionSummary:
    session_id: str
    protocol: str
    recording: str
    n_trials: int
    outcomes: list[TrialOutcome] = field(default_factory=list)
    answers: list[QuestionnaireResult] = field(default_factory=list)
    solo: dict[int, float] = field(default_factory=dict)
    completed_before: set[int] = field(default_factory=set)
    skipped: list[int] = field(default_factory=list)
    #: finished | ended (by the operator; resumable) | aborted | running
    status: str = "running"
    reason: str | None = None

    @property
    def exit_code(self) -> int:
        return 0 if self.status in ("finished", "ended") else 1

    @property
    def completed(self) -> int:
        """Trials of the schedule finished at least once, in this part or earlier ones."""
        return len(self.completed_before | {o.index for o in self.outcomes if o.status == "stopped"})

    @property
    def repeated(self) -> int:
        stopped = [o.index for o in self.outcomes if o.status == "stopped"]
        return len(stopped) - len(set(stopped) - self.completed_before)

    def by_condition(self) -> dict[str, ConditionMean]:
        collected: dict[str, tuple[list[float], list[float], list[int]]] = {}
        for o in self.outcomes:
            if o.status != "stopped":
                continue
            nets, tots, n = collected.setdefault(o.condition, ([], [], [0]))
            n[0] += 1
            if o.r_net is not None and math.isfinite(o.r_net):
                nets.append(o.r_net)
            if o.r_tot is not None and math.isfinite(o.r_tot):
                tots.append(o.r_tot)
        return {c: ConditionMean(float(np.mean(nets)) if nets else math.nan,
                                 float(np.mean(tots)) if tots else math.nan, n[0])
                for c, (nets, tots, n) in collected.items()}

    def unanswered(self) -> dict[int, list[int]]:
        """Per trial index, the participants asked who did not answer."""
        out: dict[int, list[int]] = {}
        for a in self.answers:
            if not a.answered:
                out.setdefault(a.trial_index, []).append(a.participant)
        return out

    def render(self) -> str:
        lines = [f"session {self.session_id} ({self.protocol}): {self.status}"
                 + (f" ({self.reason})" if self.reason else ""),
                 f"  recording: {self.recording}",
                 f"  trials: {self.completed}/{self.n_trials} finished"
                 + (f" ({len(self.completed_before)} in earlier parts)" if self.completed_before else "")
                 + (f", {len(self.skipped)} skipped" if self.skipped else "")
                 + (f", {self.repeated} repeated" if self.repeated else "")]
        by = self.by_condition()
        if by:
            lines.append("  condition   trials  <r_net>  <r_tot>")
            for c, m in by.items():
                lines.append(f"  {c:<10} {m.trials:>6}  {fmt(m.r_net):>7}  {fmt(m.r_tot):>7}")
        if self.solo:
            lines.append("  Solo frequencies (rad/s): "
                         + ", ".join(f"p{p}={w:.3f}" for p, w in sorted(self.solo.items())))
        if self.answers:
            answered = [a for a in self.answers if a.answered]
            correct = sum(bool(a.correct) for a in answered)
            chance = np.mean([a.chance_level for a in self.answers])
            lines.append(f"  questionnaire: {len(answered)}/{len(self.answers)} answered, "
                         f"{correct} correct (mean chance level {chance:.2f})")
        for o in self.outcomes:
            if o.still:
                lines.append(f"  did not move in trial {o.index + 1} ({o.condition}): "
                             + ", ".join(f"p{p}" for p in o.still))
        conditions = {o.index: o.condition for o in self.outcomes}
        for index, pids in sorted(self.unanswered().items()):
            lines.append(f"  did not answer after trial {index + 1} ({conditions.get(index, '?')}): "
                         + ", ".join(f"p{p}" for p in sorted(pids)))
        if self.status != "finished":
            lines.append(f"  resume with: chronos-server --resume {self.recording}")
        return "\n".join(lines)


def fmt(x: float | None) -> str:
    """A figure for the terminal: 3 decimals, ``-`` when undefined."""
    return "-" if x is None or not math.isfinite(x) else f"{x:.3f}"
