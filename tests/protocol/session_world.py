"""A simulated coordinator for the session machine: a fake clock stepped by ticks, presence,
slots from the real routing, scripted answers and the /phases records of natural oscillators."""

from __future__ import annotations

import math

from chronos_py.core.angles import wrap
from chronos_py.protocol.commands import ApplyTrial, Ask, Observation, Record, SetState
from chronos_py.protocol.machine import SessionMachine
from chronos_py.protocol.trial import build_routing
from chronos_py.wire.records import PhaseEstimates

NATURAL = {1: 3.0, 2: 3.9, 3: 4.2, 4: 4.6, 5: 6.0}  # rad/s; mean 4.34 -> closest p3, farthest p5
TICK = 25_000_000


class World:
    """What a coordinator would report: the clock, presence, slots, answers, /phases records."""

    def __init__(self, machine: SessionMachine, present=(1, 2, 3, 4, 5), answer_with=None, still=()):
        self.m, self.now, self.present = machine, 1_000_000_000_000, set(present)
        self.answers: list = []
        self.answer_with = answer_with  # pid -> choice function or None (never answer)
        self.routing: dict[int, list[str]] = {}
        self.cmds: list = []
        self.states: list[str] = []
        self.still = set(still)  # participants whose hand rests at x = 0

    def slot_identities(self, pid):
        return self.routing.get(pid, [])

    def apply(self, setup):
        self.routing = {p: build_routing(setup).identity_strings(p) for p in setup.participants}

    def run(self, max_s=600.0):
        t_end = self.now + int(max_s * 1e9)
        while not self.m.done and self.now < t_end:
            obs = Observation(self.now, set(self.present), self.answers, (0.5, 0.6), self.slot_identities)
            self.answers = []
            for c in self.m.step(obs):
                self.cmds.append(c)
                if isinstance(c, ApplyTrial):
                    self.apply(c.setup)
                elif isinstance(c, SetState):
                    self.states.append(c.state)
                elif isinstance(c, Ask):
                    self.m.asked(c.pid, f"q{c.pid}")
                    if self.answer_with:
                        self.answers.append((c.pid, c.trial_index, self.answer_with(c), self.now))
            if self.m.state == "trial":  # the coordinator's /phases at 40 Hz
                t_s = self.now / 1e9
                theta = [float(wrap(NATURAL[p] * t_s + p)) for p in sorted(NATURAL)]
                self.m.phase_log.add(PhaseEstimates(
                    tick=0, server_time_ns=self.now, participants=sorted(NATURAL),
                    x=[0.0 if p in self.still else 3.0 * math.cos(th) for p, th in zip(sorted(NATURAL), theta)],
                    theta=theta, amp_pos=[1.0] * 5, amp_neg=[1.0] * 5, fresh=[True] * 5, r_net=0.5, r_tot=0.5))
            self.now += TICK
        return self

    def records(self, kind):
        return [c.message for c in self.cmds if isinstance(c, Record) and isinstance(c.message, kind)]


