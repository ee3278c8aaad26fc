"""The screen model (messages -> which screen, which balls, link status) and the renderer
(offscreen, SDL dummy driver): balls drawn where the snapshot puts them (pixel colours), the
questionnaire's targets map clicks to the right option."""

from __future__ import annotations

import os

os.environ["SDL_VIDEODRIVER"] = "dummy"
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import pygame  # noqa: E402
import pytest  # noqa: E402

from chronos_py.clients.gui.screen import COLORS, Layout, Renderer, hit_test, init_pygame  # noqa: E402
from chronos_py.clients.gui.state import ClientModel, Snapshot  # noqa: E402
from chronos_py.wire.messages import (Admission, AnswerAck, BallSlot, ControlEvent,  # noqa: E402
                                      QuestionnairePrompt, QuestionOption, View)

S = 1_000_000_000
OFF = 1_700_000_000 * S  # server clock (Unix epoch ns) - local clock, in these tests


def view(tick, state, balls=(), trial=0, t=0, instruction="move"):
    return View(participant=3, tick=tick, server_time_ns=OFF + t, state=state, trial_index=trial,
                balls=[BallSlot(slot=s, x=x) for s, x in balls], instruction=instruction)


def control(state, t=0, ends=None, trial=0, present=(1, 2, 3), expected=3):
    return ControlEvent(state=state, server_time_ns=OFF + t, trial_index=trial, n_trials=5,
                        ends_at_ns=None if ends is None else OFF + ends, present=list(present), expected=expected)


def prompt(qid="q0", trial=0, deadline=60 * S, t=0):
    return QuestionnairePrompt(participant=3, question_id=qid, trial_index=trial, text="Which ball?",
                               options=[QuestionOption(value=v, label=f"ball {v}") for v in (1, 2)]
                               + [QuestionOption(value=0, label="none")],
                               server_time_ns=OFF + t, deadline_ns=OFF + deadline)


# --------------------------------------------------------------------------- the model
def test_model_screens_follow_the_session():
    m = ClientModel(3, "tcp/x:7447")
    assert m.snapshot(0).screen == "connecting" and m.snapshot(0).link == "connecting"
    m.set_link(True, 1)
    assert m.snapshot(0).screen == "connecting"  # session open but nothing from the server yet
    m.on_control(control("waiting", present=(1, 3)), 1 * S)
    s = m.snapshot(1 * S)
    assert (s.screen, s.link, s.present, s.expected) == ("waiting", "connected", 2, 3)
    m.on_control(control("countdown", t=2 * S, ends=5 * S), 2 * S)
    m.on_view(view(80, "countdown", [(2, 1.0), (1, -2.0)], t=2 * S), 2 * S)
    s = m.snapshot(3 * S + S // 2)
    assert s.screen == "countdown" and s.remaining_s == pytest.approx(1.5)
    assert s.balls == ((1, -2.0), (2, 1.0)) and s.n_rows == 2  # slot order, whatever the wire order
    m.on_view(view(200, "trial", [(1, 0.5), (2, -0.5)], t=5 * S), 5 * S)
    assert m.snapshot(5 * S).screen == "trial" and m.snapshot(5 * S).tick == 200
    # The server goes silent -> "lost" after STALE_NS; the screen keeps its state.
    s = m.snapshot(9 * S)
    assert s.link == "lost" and s.screen == "trial"
    m.set_server_alive(False, 9 * S)
    assert m.snapshot(9 * S).link == "lost"
    m.set_server_alive(True, 10 * S)
    m.on_view(view(400, "rest", t=10 * S), 10 * S)
    s = m.snapshot(10 * S)
    assert s.link == "connected" and s.screen == "rest" and s.balls == ()


def test_model_questionnaire_answer_ack_and_timeout():
    m = ClientModel(3)
    m.set_link(True)
    m.on_view(view(10, "trial", [(1, 0.0), (2, 1.0)]), 0)
    assert m.begin_answer(1, 0) is None  # nothing asked
    m.on_view(view(11, "questionnaire", t=S), S)
    assert m.snapshot(S).screen == "rest"  # questionnaire state, but no prompt for us yet
    m.on_prompt(prompt(), S)
    s = m.snapshot(S)
    assert s.screen == "questionnaire" and s.prompt.question_id == "q0" and s.answer is None
    a = m.begin_answer(2, S)
    assert (a.question_id, a.choice, a.acked) == ("q0", 2, False)
    assert m.pending_answer() == a
    m.on_ack(AnswerAck(participant=3, question_id="q0", accepted=True, server_time_ns=OFF + S), S)
    s = m.snapshot(S)
    assert s.answer.acked and s.answer.accepted and m.pending_answer() is None
    assert m.begin_answer(1, S) is None  # acknowledged: final
    # A new trial clears the question.
    m.on_view(view(12, "countdown", trial=1, t=2 * S), 2 * S)
    assert m.snapshot(2 * S).screen == "countdown" and m.snapshot(2 * S).prompt is None
    # A question that times out unanswered disappears.
    m.on_view(view(13, "questionnaire", trial=1, t=3 * S), 3 * S)
    m.on_prompt(prompt("q1", trial=1, deadline=4 * S, t=3 * S), 3 * S)
    assert m.snapshot(3 * S).screen == "questionnaire"
    assert m.snapshot(5 * S).screen == "rest"


def test_model_rejections_and_late_join():
    m = ClientModel(7)
    m.set_link(True)
    m.on_admission(Admission(participant=7, status="unknown_participant", message="expected 1-3",
                             server_time_ns=OFF), 0)
    s = m.snapshot(0)
    assert s.screen == "rejected" and s.admission == "unknown_participant" and s.admission_message == "expected 1-3"
    m2 = ClientModel(3)
    m2.on_admission(Admission(participant=3, status="accepted", server_time_ns=OFF), 0)
    # "taken" without an instance, after we were accepted, is about the newcomer, not us.
    m2.on_admission(Admission(participant=3, status="taken", server_time_ns=OFF), S)
    assert m2.snapshot(S).admission == "accepted"
    m3 = ClientModel(3)
    m3.reject_locally("taken", "held elsewhere")
    assert m3.snapshot(0).screen == "rejected"
    # the holder's "accepted", broadcast on the same key, does not undo our refusal
    m3.on_admission(Admission(participant=3, status="accepted", server_time_ns=OFF), S, instance=5)
    assert m3.snapshot(S).screen == "rejected"
    m5 = ClientModel(3)
    m5.on_admission(Admission(participant=3, status="taken", instance=5, server_time_ns=OFF), 0, instance=6)
    assert m5.snapshot(0).admission is None  # about another instance
    m5.on_admission(Admission(participant=3, status="taken", instance=6, server_time_ns=OFF), 0, instance=6)
    assert m5.snapshot(0).screen == "rejected"
    # an "accepted" naming another instance is about the other client with our number
    m6 = ClientModel(3)
    m6.on_admission(Admission(participant=3, status="accepted", instance=5, server_time_ns=OFF), 0, instance=6)
    assert m6.snapshot(0).admission is None
    m6.on_admission(Admission(participant=3, status="accepted", instance=6, server_time_ns=OFF), 0, instance=6)
    assert m6.snapshot(0).admission == "accepted"
    m4 = ClientModel(2)
    m4.set_link(True)
    m4.on_admission(Admission(participant=2, status="late_join", server_time_ns=OFF), 0)
    m4.on_view(view(5, "trial", [(1, 0.0)]), 0)
    s = m4.snapshot(0)
    assert s.screen == "trial" and s.admission == "late_join"
    m4.on_view(view(900, "countdown", [(1, 0.0)], trial=1), S)
    assert m4.snapshot(S).admission == "accepted"  # the next trial: playing now, no late-join banner


# --------------------------------------------------------------------------- the renderer
@pytest.fixture(scope="module")
def renderer():
    init_pygame()
    surf = pygame.Surface((800, 500))
    yield Renderer(surf)
    pygame.display.quit()


def _color_at(surf, xy):
    return tuple(surf.get_at(xy))[:3]


def test_layout_maps_x_and_rows():
    lay = Layout(800, 500)
    assert lay.x_to_px(-5) == lay.track_left and lay.x_to_px(5) == lay.track_right
    assert lay.x_to_px(0) == 400 and lay.x_to_px(99) == lay.track_right
    ys, own = lay.rows_y(3)
    assert ys == sorted(ys) and own > ys[-1] and ys[0] > lay.bar_h
    assert lay.height - lay.footer_h > own


@pytest.mark.parametrize("balls", [((1, -4.0), (2, 0.0), (3, 3.3)), ((2, 2.0),), ((1, 5.0), (4, -5.0))])
def test_balls_are_drawn_where_the_view_puts_them(renderer, balls):
    n_rows = max(s for s, _ in balls)
    snap = Snapshot(screen="trial", link="connected", participant=3, balls=balls, n_rows=n_rows)
    renderer.draw(snap, own_x=-1.25)
    lay, surf = renderer.layout, renderer.surface
    ys, own_y = lay.rows_y(n_rows)
    for slot, x in balls:
        assert _color_at(surf, (lay.x_to_px(x), ys[slot - 1])) == COLORS["other"]
    assert _color_at(surf, (lay.x_to_px(-1.25), own_y)) == COLORS["own"]
    # rows with no ball hold no orange pixel (a slot left empty stays empty)
    for slot in set(range(1, n_rows + 1)) - {s for s, _ in balls}:
        row = [_color_at(surf, (px, ys[slot - 1])) for px in range(lay.track_left, lay.track_right)]
        assert COLORS["other"] not in row
    # exactly one blue ball
    row = [_color_at(surf, (px, own_y)) for px in range(0, lay.width)]
    blue = [i for i, c in enumerate(row) if c == COLORS["own"]]
    assert blue and max(blue) - min(blue) <= 2 * lay.radius(n_rows) + 1


def test_rest_instruction_hides_the_balls(renderer):
    snap = Snapshot(screen="trial", link="connected", participant=3, balls=(), n_rows=2, instruction="rest")
    renderer.draw(snap, own_x=0.0)
    px = pygame.PixelArray(renderer.surface)
    try:
        assert not any(renderer.surface.map_rgb(COLORS["other"]) == v for col in px for v in col)
    finally:
        px.close()


def test_link_indicator_colour(renderer):
    lay = renderer.layout
    for link in ("connected", "connecting", "lost"):
        renderer.draw(Snapshot(screen="waiting", link=link, participant=3), own_x=0.0)
        bar = [_color_at(renderer.surface, (x, lay.bar_h // 2)) for x in range(lay.width // 2, lay.width)]
        assert COLORS[link] in bar
        others = {COLORS[k] for k in ("connected", "connecting", "lost")} - {COLORS[link]}
        assert not others.intersection(bar)


def test_questionnaire_targets_map_clicks_to_the_right_option(renderer):
    p = prompt()
    snap = Snapshot(screen="questionnaire", link="connected", participant=3, prompt=p, n_rows=2)
    targets = renderer.draw(snap, own_x=0.0)
    assert sorted(v for v, _ in targets) == [0, 1, 2]
    lay = renderer.layout
    ys, _ = lay.rows_y(2)
    cx = lay.width // 2
    for slot in (1, 2):
        assert _color_at(renderer.surface, (cx, ys[slot - 1])) == COLORS["other"]
        assert hit_test(targets, (cx, ys[slot - 1])) == slot
    btn = lay.none_button(2)
    assert hit_test(targets, btn.center) == 0
    assert hit_test(targets, (2, 2)) is None
    # Every screen draws (no exceptions, something besides the background).
    for screen in ("connecting", "rejected", "waiting", "countdown", "rest", "end"):
        renderer.draw(Snapshot(screen=screen, link="connected", participant=3, remaining_s=2.2), own_x=0.0)
        body = [_color_at(renderer.surface, (x, y)) for x in range(0, lay.width, 2)
                for y in range(lay.bar_h + 1, lay.height - lay.footer_h, 2)]
        ink = sum(c != body[0] for c in body)
        assert 0.002 < ink / len(body) < 0.5, screen  # some text or balls, not a blank screen
