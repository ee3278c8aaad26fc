"""Shared helpers for the server tests: real Zenoh on loopback, a scripted participant client,
and a small real TorchScript policy (a hand-written phase-tracking Q function, exported with the
policy engineer's exporter and loaded back by the runtime)."""

from __future__ import annotations

import threading
import time
from collections import deque

import zenoh

from chronos_py.wire import ClockPing, ClockPong, View, decode, encode, keys
from chronos_py.wire.zconfig import make_config


def router_config(port: int) -> zenoh.Config:
    return make_config("router", [f"tcp/127.0.0.1:{port}"], [], multicast_scouting=False)


def client_config(port: int) -> zenoh.Config:
    return make_config("client", [], [f"tcp/127.0.0.1:{port}"], multicast_scouting=False)




class ScriptedClient:
    """One participant: presence token, hand publisher, view collector, clock pong responder."""

    def __init__(self, port: int, pid: int, session: str = "t", instance: int | None = None):
        self.pid, self.session, self.instance = pid, session, instance
        self.z = zenoh.open(client_config(port))
        self.views: deque = deque(maxlen=100000)
        self.raw_views: deque = deque(maxlen=100000)
        self.other: deque = deque()
        self.pub = self.z.declare_publisher(keys.hand(session, pid))
        self.subs = [
            self.z.declare_subscriber(keys.view(session, pid), self._on_view),
            self.z.declare_subscriber(keys.clock_ping(session, pid), self._on_ping),
            self.z.declare_subscriber(keys.prompt(session, pid), self._on_other),
            self.z.declare_subscriber(keys.ack(session, pid), self._on_other),
            self.z.declare_subscriber(keys.status(session, pid), self._on_other),
        ]
        self.token = None
        self.seq = 0

    def join(self):
        self.token = self.z.liveliness().declare_token(keys.presence(self.session, self.pid))

    def leave(self):
        if self.token is not None:
            self.token.undeclare()
            self.token = None

    def _on_view(self, s):
        b = s.payload.to_bytes()
        self.raw_views.append(b)
        self.views.append((time.monotonic_ns(), decode(b, View)))

    def _on_ping(self, s):
        t1 = time.monotonic_ns()
        p = decode(s.payload.to_bytes(), ClockPing)
        self.z.put(keys.clock_pong(self.session, self.pid),
                   encode(ClockPong(participant=self.pid, seq=p.seq, server_time_ns=p.server_time_ns,
                                    client_receive_ns=t1, client_send_ns=time.monotonic_ns())))

    def _on_other(self, s):
        self.other.append((str(s.key_expr), s.payload.to_bytes()))

    def send(self, x: float, seq: int | None = None):
        from chronos_py.wire import HandSample
        s = self.seq if seq is None else seq
        self.pub.put(encode(HandSample(participant=self.pid, seq=s, client_time_ns=time.monotonic_ns(),
                                       x=x, device="file", instance=self.instance)))
        self.seq = s + 1

    def close(self):
        self.leave()
        for s in self.subs:
            s.undeclare()
        self.z.close()


def run_clients(clients, duration_s: float, x_of, rate_hz: float = 40.0, stop: threading.Event | None = None):
    """Publish ``x_of(pid, t)`` for every client at ``rate_hz`` for ``duration_s`` (absolute deadlines)."""
    period = 1.0 / rate_hz
    t0 = time.monotonic()
    k = 0
    while time.monotonic() - t0 < duration_s and not (stop and stop.is_set()):
        target = t0 + k * period
        dt = target - time.monotonic()
        if dt > 0:
            time.sleep(dt)
        t = k * period
        for c in clients:
            c.send(x_of(c.pid, t))
        k += 1
    return k


def wait_for(cond, timeout=5.0, step=0.02):
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if cond():
            return True
        time.sleep(step)
    return cond()


def offline_r_net(profile, seed: int, countdown_s: float, trial_s: float, batch: int = 40,
                  controller=None, avatar_coupling: float = 1.25, pipeline_steps: int = 1,
                  dt: float = 0.025):
    """⟨r_net⟩ over the trial of an offline simulation of the synthetic humans of ``profile``.

    The same model as chronos-synth, without the network: the same mean frequencies and initial
    phases (same seed), per-step Gaussian jitter (``batch`` realizations), coupling over what each
    human sees (ring neighbours, plus the avatar when there is one) with the profile's
    normalization, each human perceiving the others ``reaction delay + pipeline_steps`` steps late,
    and — as the server does — r_net computed from Algorithm 1 phase estimates of the positions
    (asymmetric amplitudes + motor noise). Returns the (batch,) array of ⟨r_net⟩.
    """
    import numpy as np

    from chronos_py.clients.synth_model import humans_from_profile
    from chronos_py.core import graphs, kuramoto
    from chronos_py.core.order import order_parameter
    from chronos_py.core.phase_estimation import estimate_phases
    from chronos_py.core.simulation import simulate_group

    n = profile.n_humans
    hp = humans_from_profile(profile, list(range(1, n + 1)), seed)
    A = profile.adjacency()
    if controller is not None:
        A = graphs.with_avatar(A)
    K = kuramoto.coupling_matrix(A, profile.coupling.c, profile.coupling.normalization, group_size=n)
    if controller is not None:
        K[-1] = avatar_coupling * A[-1] / A[-1].sum()  # the server's avatar: c / neighbours
    rng = np.random.default_rng(seed + 1000)
    means = np.tile([hp[p].omega_mean for p in range(1, n + 1)], (batch, 1))
    freqs = kuramoto.GaussianFrequencies(means, profile.frequency_jitter_std, rng)
    theta0 = np.tile([hp[p].theta0 for p in range(1, n + 1)], (batch, 1))
    if controller is not None:
        theta0 = np.concatenate([theta0, np.full((batch, 1), np.pi / 2)], axis=1)
    delays = np.array([round(hp[p].reaction_delay_s / dt) + pipeline_steps for p in range(1, n + 1)])
    steps = int(round((countdown_s + trial_s) / dt))
    res = simulate_group(K, theta0, freqs, steps, dt, controller=controller, delay_steps=delays, store=True)
    th = res.theta[:, :, :n]  # (S, B, n)
    a_pos = np.array([hp[p].amplitude_pos for p in range(1, n + 1)])
    a_neg = np.array([hp[p].amplitude_neg for p in range(1, n + 1)])
    c = np.cos(th)
    x = np.where(c >= 0, a_pos, a_neg) * c
    x = x + np.array([hp[p].motor_noise_std for p in range(1, n + 1)]) * rng.standard_normal(x.shape)
    S = x.shape[0]
    est, _, _ = estimate_phases(x.reshape(S, -1), dt)
    est = est.reshape(S, batch, n)
    k0 = int(round(countdown_s / dt))
    return order_parameter(est[k0:]).mean(axis=0)
