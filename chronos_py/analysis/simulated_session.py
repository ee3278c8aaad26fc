"""Write a session recording from a core simulation, in the server's recording format.

    from chronos_py.analysis.simulated_session import write_simulated_session
    path = write_simulated_session("sim.mcap", seed=1)

No network and no server: the humans are a Kuramoto group (:mod:`chronos_py.core.simulation`)
whose phases become hand positions (asymmetric half-cycle amplitudes, motor noise); an
"online" Algorithm 1 runs on those positions per tick as the coordinator does, and the avatar is
the naive controller (also labelled CA in CA trials: the recording is a format fixture, not a CA
evaluation). Every record goes through the real :class:`chronos_py.recording.Recorder` with the
real message models (``chronos_py.wire``; the runner's ``chronos_py.protocol.records`` when
importable), on the topics of docs/recording.md. Used by the analysis and replay tests (fast and
deterministic, seeded) next to the real headless session.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from chronos_py.core.avatars import NaiveController
from chronos_py.policy import DEFAULT_CA_POLICY
from chronos_py.core.graphs import ring
from chronos_py.core.kuramoto import GaussianFrequencies, coupling_matrix
from chronos_py.core.order import order_parameter
from chronos_py.core.phase_estimation import (PhaseEstimatorParams, averaged_amplitudes,
                                              estimator_step, init_state, phase_to_position)
from chronos_py.core.simulation import simulate_group

DEFAULT_CONDITIONS = ("Solo", "Solo", "P", "CA", "NA", "CA-RC", "CA-RF",
                      "P", "CA", "NA", "CA-RC", "CA-RF")


def write_simulated_session(path: str | Path, *, seed: int = 0, n: int = 5,
                            conditions: Sequence[str] = DEFAULT_CONDITIONS, trial_s: float = 6.0,
                            rest_s: float = 0.5, c: float = 1.0, jitter_std: float = 0.3,
                            omega: Sequence[float] | None = None, motor_noise: float = 0.02,
                            tick_dt: float = 0.025, session_id: str = "simulated",
                            t0_ns: int = 1_765_500_000_000_000_000) -> Path:
    """Simulate and record a session; returns the path. Trials of ``trial_s`` seconds."""
    from chronos_py.recording import Recorder
    from chronos_py.wire.messages import BallSlot, ControlEvent, HandSample, View
    from chronos_py.wire.records import AvatarState, PhaseEstimates, SlotAssignment, TrialConfig

    try:
        from chronos_py.protocol.records import QuestionnaireResult, SoloFrequency, TrialEvent
    except ImportError:  # the runner's models are optional here
        QuestionnaireResult = SoloFrequency = TrialEvent = None

    rng = np.random.default_rng(seed)
    pids = list(range(1, n + 1))
    om = np.asarray(omega if omega is not None else np.linspace(3.4, 4.6, n), dtype=float)
    amp_pos = rng.uniform(2.0, 3.5, n)
    amp_neg = rng.uniform(2.0, 3.5, n)
    mean_w = om.mean()
    closest = pids[int(np.argmin(np.abs(om - mean_w)))]
    farthest = pids[int(np.argmax(np.abs(om - mean_w)))]
    A_ring = ring(n)
    path = Path(path)
    params = PhaseEstimatorParams()
    est = init_state(n, params)
    theta = rng.uniform(-np.pi, np.pi, n)
    has_state = "state" in PhaseEstimates.model_fields
    tick = 0
    now = t0_ns
    dt_ns = int(round(tick_dt * 1e9))
    n_trials = len(conditions)

    with Recorder(path, session_id=session_id, flush_interval_s=0) as rec:
        rec.add_metadata("simulated", {"seed": seed, "c": c, "jitter_std": jitter_std,
                                       "omega": om.tolist(), "note": "core simulation, not a server"})

        def run_segment(state: str, ti: int | None, A_h: np.ndarray, avatar: str,
                        replaced: int | None, attach: list[int], observes: list[int],
                        slots: dict[int, list[str]], seconds: float) -> list[float]:
            nonlocal theta, est, tick, now
            steps = int(round(seconds / tick_dt))
            has_av = avatar != "none"
            nn = n + int(has_av)
            A = np.zeros((nn, nn))
            A[:n, :n] = A_h
            if has_av:
                for p in attach:
                    A[p - 1, n] = 1.0
                for p in observes:
                    A[n, p - 1] = 1.0
            K = coupling_matrix(A, c, "none")
            if has_av:
                K[n] = coupling_matrix(A, 1.25, "degree")[n]
            th0 = np.concatenate([theta, [np.pi / 2]]) if has_av else theta.copy()
            ctrl = NaiveController() if has_av else None
            obs_mask = (A[n] > 0) if has_av else None
            res = simulate_group(K, th0[None], GaussianFrequencies(om, jitter_std, rng), steps,
                                 tick_dt, controller=ctrl, avatar_observes=obs_mask, store=True)
            th_all = res.theta[1:, 0, :]
            net = [p for p in pids if p != replaced]
            r_list = []
            for k in range(steps):
                th = th_all[k]
                x = np.where(np.abs(th[:n]) <= np.pi / 2, amp_pos, amp_neg) * np.cos(th[:n])
                x = np.clip(x + motor_noise * rng.standard_normal(n), -5.0, 5.0)
                for i, p in enumerate(pids):
                    recv = now - int(rng.integers(1_000_000, 20_000_000))
                    # client clock: the tick grid minus a constant offset (steps of exactly dt)
                    rec.write("/hand", HandSample(participant=p, seq=tick, client_time_ns=now - 25_000_000,
                                                  x=float(x[i]), device="synthetic"), recv)
                est = estimator_step(est, x, tick_dt, params)
                x_av = None
                if has_av:
                    m = np.isin(pids, observes)
                    ap, an = averaged_amplitudes(est.amp_p_pos, est.amp_p_neg, m)
                    x_av = float(phase_to_position(th[n], ap, an, limit=5.0))
                net_idx = [p - 1 for p in net]
                th_net = est.theta[net_idx]
                r_net = float(order_parameter(th_net))
                r_tot = float(order_parameter(np.concatenate([th_net, [th[n]]]))) if has_av else r_net
                r_list.append(r_net)
                extra = {"state": state, "trial_index": ti} if has_state else {}
                rec.write("/phases", PhaseEstimates(
                    tick=tick, server_time_ns=now, participants=pids, x=x.tolist(),
                    theta=est.theta.tolist(), amp_pos=est.amp_p_pos.tolist(),
                    amp_neg=est.amp_p_neg.tolist(), fresh=[True] * n, r_net=r_net, r_tot=r_tot,
                    **extra), now)
                if has_av:
                    rec.write("/avatar", AvatarState(
                        tick=tick, server_time_ns=now, kind=avatar, theta=float(th[n]),
                        omega=float(res.omega_a[k + 1, 0]), x=x_av, amp_pos=ap, amp_neg=an,
                        substeps=1), now)
                pos_of = {f"p{p}": float(x[p - 1]) for p in pids}
                if has_av:
                    pos_of["avatar"] = x_av
                for p in pids:
                    balls = [BallSlot(slot=s + 1, x=pos_of[ident])
                             for s, ident in enumerate(slots.get(p, []))] if state == "trial" else []
                    rec.write("/view", View(participant=p, tick=tick, server_time_ns=now, state=state,
                                            trial_index=ti, balls=balls,
                                            instruction="rest" if p == replaced else "move"), now)
                tick += 1
                now += dt_ns
            theta = th_all[-1, :n].copy()
            return r_list

        solo_w: dict[int, list[float]] = {p: [] for p in pids}
        for ti, cond in enumerate(conditions):
            replaced = {"CA-RC": closest, "CA-RF": farthest}.get(cond)
            avatar = {"CA": "ca", "NA": "naive", "CA-RC": "ca", "CA-RF": "ca"}.get(cond, "none")
            A_h = np.zeros((n, n)) if cond == "Solo" else A_ring.copy()
            if replaced is not None:
                r = replaced - 1
                attach = [pids[i] for i in range(n) if A_h[i, r]]
                observes = [pids[j] for j in range(n) if A_h[r, j]]
                A_h[r, :] = 0
                A_h[:, r] = 0
            elif avatar != "none":
                attach = observes = list(pids)
            else:
                attach = observes = []
            slots = {}
            srng = np.random.default_rng([seed, ti])
            for i, p in enumerate(pids):
                seen = [f"p{pids[j]}" for j in range(n) if A_h[i, j]]
                if p in attach:
                    seen.append("avatar")
                slots[p] = [seen[k] for k in srng.permutation(len(seen))]
            rec.write("/trial_config", TrialConfig(
                trial_index=ti, server_time_ns=now, condition=cond,
                graph="solo" if cond == "Solo" else "ring", directed=False, participants=pids,
                adjacency=A_h.astype(int).tolist(), avatar=avatar, avatar_attach=attach,
                avatar_observes=observes, replaced=replaced,
                policy=DEFAULT_CA_POLICY if avatar == "ca" else None, coupling=1.25), now)
            rec.write("/slots", SlotAssignment(trial_index=ti, server_time_ns=now, slot_seed=ti,
                                               slots={str(p): {str(k + 1): v for k, v in enumerate(s)}
                                                      for p, s in slots.items()}), now)
            rec.write("/control", ControlEvent(state="countdown", server_time_ns=now, trial_index=ti,
                                               n_trials=n_trials), now)
            run_segment("countdown", ti, np.zeros((n, n)), "none", None, [], [], {}, rest_s)
            started = now
            rec.write("/control", ControlEvent(state="trial", server_time_ns=now, trial_index=ti,
                                               n_trials=n_trials), now)
            r_list = run_segment("trial", ti, A_h, avatar, replaced, attach, observes, slots, trial_s)
            if cond == "Solo":
                for p in pids:
                    solo_w[p].append(float(om[p - 1]))
            if TrialEvent is not None:
                rec.write("/trial", TrialEvent(
                    session_id=session_id, trial_index=ti, n_trials=n_trials, condition=cond,
                    event="stopped", time_ns=now, block=0, repetition=0, planned_duration_s=trial_s,
                    started_ns=started, stopped_ns=now, present=pids,
                    r_net_mean=float(np.mean(r_list))), now)
            rec.write("/control", ControlEvent(state="rest", server_time_ns=now, trial_index=ti,
                                               n_trials=n_trials), now)
            if cond != "Solo" and QuestionnaireResult is not None:
                for p in pids:
                    ids = slots[p]
                    options = [0] + list(range(1, len(ids) + 1))
                    av_slot = ids.index("avatar") + 1 if "avatar" in ids else None
                    correct_opt = av_slot or 0
                    choice = int(rng.choice(options))
                    rec.write("/questionnaire", QuestionnaireResult(
                        session_id=session_id, trial_index=ti, condition=cond, participant=p,
                        question_id=f"q{ti}-{p}", options=options, n_options=len(options),
                        chance_level=1.0 / len(options), choice=choice, answered=True,
                        avatar_present=av_slot is not None, avatar_slot=av_slot,
                        correct_option=correct_opt, correct=choice == correct_opt,
                        slot_identities=ids, asked_ns=now, answered_ns=now + 500_000_000), now)
            run_segment("rest", ti, np.zeros((n, n)), "none", None, [], [], {}, rest_s)
            if cond == "Solo" and SoloFrequency is not None and ti == max(
                    i for i, cc in enumerate(conditions) if cc == "Solo"):
                for p in pids:
                    rec.write("/solo_frequency", SoloFrequency(
                        session_id=session_id, participant=p, omega=float(np.mean(solo_w[p])),
                        per_trial=solo_w[p], trials=[], time_ns=now), now)
        rec.write("/control", ControlEvent(state="end", server_time_ns=now, n_trials=n_trials), now)
    return path


__all__ = ["write_simulated_session", "DEFAULT_CONDITIONS"]
