"""The Rerun entities and timelines of a chronos-py session (shared by replay and the live view).

Timelines: ``wall_clock`` (the server clock, Unix epoch), ``tick`` (the server's tick number) and,
for every trial k, ``trial_kk`` (seconds since that trial's first tick in state ``trial``).

Entities (scalars are one row per tick):

====================================  ===========  ============================================
``participants/p<id>/position``       Scalars      latest hand position the server used (screen units)
``participants/p<id>/phase``          Scalars      Algorithm-1 phase (rad)
``avatar/position``                   Scalars      the avatar's shown position
``avatar/phase``                      Scalars      theta_a (rad)
``avatar/omega``                      Scalars      omega_a (rad/s)
``order/r_net``, ``order/r_tot``      Scalars      the server's online order parameters
``views/p<id>``                       Points2D     what participant id saw: own ball (blue) at
                                                   (x, 0), slot k's ball (orange) at (x, -k)
``events``                            TextLog      state changes, trial events
``events/questionnaire``              TextLog      answers (correct or not, chance level)
``events/presence``                   TextLog      joins and leaves
``events/rejected``                   TextLog      refused input (kind, count)
====================================  ===========  ============================================
"""

from __future__ import annotations

APPLICATION_ID = "chronos-py"
WALL_CLOCK = "wall_clock"
TICK = "tick"
OWN_COLOR = (40, 110, 230, 255)
BALL_COLOR = (245, 150, 30, 255)
BALL_RADIUS = 0.18


def trial_timeline(index: int) -> str:
    return f"trial_{int(index):02d}"


def participant_position(pid: int | str) -> str:
    return f"participants/p{pid}/position"


def participant_phase(pid: int | str) -> str:
    return f"participants/p{pid}/phase"


def view(pid: int | str) -> str:
    return f"views/p{pid}"


AVATAR_POSITION = "avatar/position"
AVATAR_PHASE = "avatar/phase"
AVATAR_OMEGA = "avatar/omega"
R_NET = "order/r_net"
R_TOT = "order/r_tot"
EVENTS = "events"
EVENTS_QUESTIONNAIRE = "events/questionnaire"
EVENTS_PRESENCE = "events/presence"
EVENTS_REJECTED = "events/rejected"


def describe_control(d: dict) -> str:
    """One line for a state change (ControlEvent / StateChange as dict)."""
    s = f"state {d.get('state')}"
    if d.get("trial_index") is not None:
        s += f", trial {d['trial_index']}"
        if d.get("n_trials"):
            s += f"/{d['n_trials']}"
    if d.get("condition"):
        s += f" ({d['condition']})"
    return s


def describe_trial_event(d: dict) -> str:
    s = f"trial {d.get('trial_index')} {d.get('event')}: {d.get('condition')}"
    if d.get("r_net_mean") is not None:
        s += f", online <r_net> = {d['r_net_mean']:.3f}"
    if d.get("reason"):
        s += f" ({d['reason']})"
    return s


def describe_answer(d: dict) -> str:
    choice = d.get("choice")
    c = "none" if choice == 0 else ("no answer" if choice is None else f"slot {choice}")
    ok = d.get("correct")
    verdict = "correct" if ok else ("wrong" if ok is not None else "unscored")
    chance = d.get("chance_level")
    ch = f", chance {chance:.2f}" if isinstance(chance, (int, float)) else ""
    return f"p{d.get('participant')} trial {d.get('trial_index')}: {c} ({verdict}{ch})"


def blueprint(pids):
    """A default viewer layout: time series on the left, what each participant saw and the
    event log on the right."""
    import rerun.blueprint as rrb

    pids = sorted(pids)
    views = [rrb.Spatial2DView(origin=view(p), name=f"p{p} saw",
                               visual_bounds=rrb.VisualBounds2D(x_range=[-5.5, 5.5], y_range=[-7, 1]))
             for p in pids]
    return rrb.Blueprint(rrb.Horizontal(
        rrb.Vertical(
            rrb.TimeSeriesView(name="positions", contents=["participants/*/position", AVATAR_POSITION]),
            rrb.TimeSeriesView(name="phases (rad)", contents=["participants/*/phase", AVATAR_PHASE]),
            rrb.TimeSeriesView(name="order parameters", contents=["order/**"]),
            rrb.TimeSeriesView(name="avatar ω_a (rad/s)", contents=[AVATAR_OMEGA]),
        ),
        rrb.Vertical(
            rrb.Grid(*views) if views else rrb.Spatial2DView(origin="views"),
            rrb.TextLogView(name="events", origin=EVENTS),
            row_shares=[3, 1],
        ),
        column_shares=[3, 2],
    ), collapse_panels=False)
