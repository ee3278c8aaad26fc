"""The driver: runs a :class:`~chronos_py.protocol.machine.SessionMachine` on a live coordinator.

    feed = CoordinatorFeed(recorder)                       # the coordinator's sink
    coordinator = Coordinator(..., sink=feed)
    run = SessionRun(coordinator, plan, recorder, feed)
    console_desk = run.desk                                # the operator's controls (any thread)
    summary = run.run(stop=stop_event)                     # blocks; main thread
    print(summary.render()); sys.exit(summary.exit_code)

Every ``poll_s`` the driver reads the coordinator (clock, presence, answers, live order
parameters, slots) and the feed's notices, steps the machine and executes its commands. A stop
request (SIGINT/SIGTERM, :func:`chronos_py.protocol.signals.stop_on_signals`) aborts the running
trial (recorded as ``aborted``) and ends the session; it can be resumed. The operator's *end*
does the same with exit code 0.
"""

from __future__ import annotations

import sys
import threading
import time
from typing import TextIO

import numpy as np

from .commands import ApplyTrial, Ask, Observation, Record, SetState
from .feed import CoordinatorFeed
from .machine import SessionMachine
from .operator import OperatorDesk
from .records import SoloFrequency
from .session import TOPIC_SOLO, SessionPlan
from .summary import SessionSummary


class SessionRun:
    """One part of a session on ``coordinator``. ``recorder``: where the machine's records go
    (None: not recorded); ``feed``: the coordinator's sink (its /phases, admissions, rejections).
    ``console``: progress lines (None: silent). ``linger_s``: the coordinator keeps running this
    long after the end so that the clients receive the "end" state. ``stop_completes_trial``,
    ``open_ended_trials``: see :class:`SessionMachine`. ``announce``: print the session's
    opening lines (and carry a resumed session's Solo estimates into this file)."""

    def __init__(self, coordinator, plan: SessionPlan, recorder, feed: CoordinatorFeed, *,
                 console: TextIO | None = sys.stdout, poll_s: float = 0.01,
                 progress_every_s: float | None = None, linger_s: float = 1.0,
                 stop_completes_trial: bool = False, open_ended_trials: bool = False,
                 announce: bool = True):
        resume = plan.resume
        self.coordinator, self.plan, self.recorder, self.feed = coordinator, plan, recorder, feed
        self.machine = SessionMachine(
            plan.protocol, plan.schedule, plan.session_id,
            policy_paths={k: v["path"] for k, v in plan.policies.items()},
            completed=plan.completed, skipped=plan.skipped, repeats=plan.repeats,
            solo=resume.solo if resume else None,
            participant_info=resume.participant_info if resume else None, part=plan.part,
            previous_file=resume.source.name if resume else None, phase_log=feed.phase_log,
            recording=str(plan.recording_path), stop_completes_trial=stop_completes_trial,
            open_ended_trials=open_ended_trials, clock=coordinator.now_ns)
        self.console, self.poll_s, self.linger_s, self.announce = console, poll_s, linger_s, announce
        tty = bool(console is not None and getattr(console, "isatty", lambda: False)())
        self.progress_every_s = progress_every_s if progress_every_s is not None else (1.0 if tty else 2.0)

    @property
    def desk(self) -> OperatorDesk:
        """The operator's controls, participant information and status (thread-safe)."""
        return self.machine.desk

    def say(self, line: str) -> None:
        if self.console is not None:
            self.console.write(line + "\n")
            self.console.flush()

    def _announce(self) -> None:
        plan, resume = self.plan, self.plan.resume
        self.say(f"chronos-server: session {plan.session_id}, protocol {plan.protocol.name} "
                 f"({len(plan.schedule)} trials), recording {plan.recording_path}")
        if resume is None:
            return
        where = ("nothing left to run" if plan.first_trial is None
                 else f"starting at trial {plan.first_trial + 1}")
        self.say(f"chronos-server: resuming from {resume.source.name} (part {plan.part}): "
                 f"{len(resume.completed)} trials already done, {where}")
        # carry the Solo estimates over into this file, so every part is self-contained
        now = self.coordinator.now_ns()
        for p, per in sorted(self.machine.solo.items()):
            self._write(Record(TOPIC_SOLO, SoloFrequency(
                session_id=plan.session_id, participant=p, omega=float(np.mean(list(per.values()))),
                per_trial=list(per.values()), trials=list(per.keys()), time_ns=now), now))

    def _write(self, record: Record) -> None:
        if self.recorder is not None:
            self.recorder.write(record.topic, record.message, record.time_ns)

    def _observe(self) -> Observation:
        c = self.coordinator
        return Observation(now_ns=c.now_ns(), present=set(c.present()), answers=list(c.take_answers()),
                           live=tuple(c.live_order()), slot_identities=c.slot_identities,
                           notices=self.feed.take_notices())

    def run(self, stop: threading.Event | None = None) -> SessionSummary:
        """Run until the protocol ends, the operator ends it, or ``stop`` is set (blocking)."""
        machine = self.machine
        if self.announce:
            self._announce()
        last_progress: tuple = ()
        try:
            while not machine.done:
                if stop is not None and stop.is_set():
                    machine.request_stop("stopped by signal")
                obs = self._observe()
                for cmd in machine.step(obs):
                    self._execute(cmd)
                for line in machine.events:
                    self.say(line)
                machine.events.clear()
                if machine.state == "trial" and machine.started_ns is not None:
                    k = int((obs.now_ns - machine.started_ns) / 1e9 // self.progress_every_s)
                    if k >= 1 and (machine.current.index, k) != last_progress:
                        line = machine.progress(obs.now_ns, obs.live)
                        if line:
                            self.say(line)
                        last_progress = (machine.current.index, k)
                if machine.done:
                    break
                if stop is not None:
                    stop.wait(self.poll_s)
                else:
                    time.sleep(self.poll_s)
            # keep the coordinator running a moment so that every client receives the "end" state
            t_end = time.monotonic() + max(0.0, self.linger_s)
            while time.monotonic() < t_end:
                time.sleep(min(0.05, max(0.0, t_end - time.monotonic())))
        except BaseException as exc:
            if not machine.done:
                reason = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
                try:
                    for cmd in machine.abort(self.coordinator.now_ns(), set(self.coordinator.present()), reason):
                        self._execute(cmd)
                except Exception:  # noqa: BLE001 - already failing: keep the original error
                    pass
            raise
        return machine.summary

    def _execute(self, cmd) -> None:
        c = self.coordinator
        if isinstance(cmd, Record):
            self._write(cmd)
        elif isinstance(cmd, ApplyTrial):
            c.apply_trial(cmd.setup)
        elif isinstance(cmd, SetState):
            c.set_state(cmd.state, cmd.trial_index, cmd.until_ns, cmd.message,
                        n_trials=cmd.n_trials, condition=cmd.condition,
                        **({"expected": cmd.expected} if cmd.expected is not None else {}))
        elif isinstance(cmd, Ask):
            qid = c.ask(cmd.pid, cmd.trial_index, cmd.options, text=cmd.text,
                        timeout_s=cmd.timeout_s, labels=cmd.labels)
            self.machine.asked(cmd.pid, qid)
        else:
            raise TypeError(f"unknown command {cmd!r}")

