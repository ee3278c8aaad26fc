"""One round of the avatar question after a trial: whom to ask, their answers, the results.

Every present participant who was shown balls is asked "which ball was the avatar?" with the
options 0 (none) and 1..k (their slots); the correct option is the avatar's slot, or 0 when no
avatar was in their view.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from .commands import Answer, Ask
from .records import QuestionnaireResult
from .schedule import ScheduledTrial
from .spec import QuestionnaireSpec
from .trial import AVATAR


@dataclass
class Question:
    pid: int
    options: list[int]
    identities: list[str]
    asked_ns: int
    question_id: str | None = None
    done: bool = False


class QuestionRound:
    """The questions after ``trial``; ``answered`` maps each asked participant to ``pending``,
    ``yes`` or ``no`` (timed out)."""

    def __init__(self, session_id: str, trial: ScheduledTrial, spec: QuestionnaireSpec, now: int,
                 participants: list[int], slot_identities: Callable[[int], list[str]] | None):
        self.session_id, self.trial, self.spec = session_id, trial, spec
        self.questions: dict[int, Question] = {}
        self.asks: list[Ask] = []
        self.late_answers = 0
        for p in participants:
            ids = list(slot_identities(p)) if slot_identities else []
            if not ids:
                continue  # nothing shown (e.g. the replaced participant): nothing to ask
            options = [0] + list(range(1, len(ids) + 1))
            self.questions[p] = Question(p, options, ids, now)
            labels = {0: spec.none_label, **{k: f"ball {k}" for k in options[1:]}}
            self.asks.append(Ask(p, trial.index, options, spec.text, spec.timeout_s, labels))
        self.answered: dict[int, str] = {p: "pending" for p in self.questions}

    @property
    def complete(self) -> bool:
        return all(q.done for q in self.questions.values())

    def asked(self, pid: int, question_id: str) -> None:
        if pid in self.questions:
            self.questions[pid].question_id = question_id

    def take(self, answers: list[Answer], now: int) -> list[QuestionnaireResult]:
        """The results of the valid answers among ``answers``; others count as late."""
        out = []
        for a in answers:
            pid, trial_index, choice, received_ns = Answer(*a)
            q = self.questions.get(int(pid))
            if q is None or q.done or (trial_index is not None and trial_index != self.trial.index) \
                    or choice not in q.options:
                self.late_answers += 1
                continue
            out.append(self._result(q, int(choice), int(received_ns) if received_ns is not None else now))
        return out

    def close(self) -> list[QuestionnaireResult]:
        """The unanswered questions' results (timed out)."""
        return [self._result(q, None, None) for q in self.questions.values() if not q.done]

    def _result(self, q: Question, choice: int | None, answered_ns: int | None) -> QuestionnaireResult:
        q.done = True
        self.answered[q.pid] = "yes" if choice is not None else "no"
        slot = q.identities.index(AVATAR) + 1 if AVATAR in q.identities else None
        correct_option = slot if slot is not None else 0
        return QuestionnaireResult(
            session_id=self.session_id, trial_index=self.trial.index, condition=self.trial.condition,
            participant=q.pid, question_id=q.question_id, options=q.options, n_options=len(q.options),
            chance_level=1.0 / len(q.options), choice=choice, answered=choice is not None,
            avatar_present=slot is not None, avatar_slot=slot, correct_option=correct_option,
            correct=None if choice is None else choice == correct_option,
            slot_identities=q.identities, asked_ns=q.asked_ns, answered_ns=answered_ns)
