"""The View payloads of ``chronos_py.wire.viewbuf`` (what the coordinator sends) are Views the model accepts,
with every x as the model would carry it rounded to 1e-5, whatever the slots, ids and heads."""

import json

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from chronos_py.wire.viewbuf import (HEAD_WIDTH, X_RESOLUTION, X_WIDTH, ViewBlock, ball_texts, fixed_x,
                                       view_head, view_prefix, view_suffix)
from chronos_py.wire import BallSlot, View, decode
from chronos_py.wire.messages import MAX_PARTICIPANT_ID, TRIAL_STATES, X_LIMIT

positions = st.one_of(
    st.floats(min_value=-X_LIMIT, max_value=X_LIMIT, allow_nan=False, allow_infinity=False),
    st.sampled_from([0.0, -0.0, 1e-05, -1.5e-07, -4.9e-06, -5.1e-06, 1e-16, 5e-324, 2.5e-4, 1.0, -5.0, 5.0,
                     1 / 3, 4.999996, -4.999996]),
)


def _expected(x: float) -> float:
    return round(min(max(x, -X_LIMIT), X_LIMIT), 5) + 0.0  # + 0.0: -0.0 is written as 0


@settings(max_examples=300, deadline=None)
@given(xs=st.lists(positions, min_size=1, max_size=60))
def test_fixed_x_is_eight_json_characters_within_the_resolution(xs):
    texts = fixed_x(np.array(xs)).view("S8").tolist()
    for x, t in zip(xs, texts):
        assert len(t) == X_WIDTH
        value = json.loads(t)
        assert abs(value - x) <= X_RESOLUTION / 2 + 1e-12
        assert value == pytest.approx(_expected(x), abs=1e-12)


def test_fixed_x_clips_and_never_writes_a_non_finite_value():
    texts = fixed_x(np.array([7.0, -12.0, np.nan, np.inf, -np.inf])).view("S8").tolist()
    assert [json.loads(t) for t in texts] == [5.0, -5.0, 0.0, 0.0, 0.0]


@settings(max_examples=200, deadline=None)
@given(data=st.data(), n_viewers=st.integers(1, 6), m=st.integers(0, 25),
       tick=st.integers(0, 2**40), t_ns=st.integers(0, 2**63 - 1), state=st.sampled_from(TRIAL_STATES),
       trial_index=st.one_of(st.none(), st.integers(0, 10**6)))
def test_a_block_writes_each_viewer_the_view_the_model_describes(data, n_viewers, m, tick, t_ns, state,
                                                                 trial_index):
    pids = data.draw(st.lists(st.integers(1, MAX_PARTICIPANT_ID), min_size=n_viewers, max_size=n_viewers, unique=True))
    xs = data.draw(st.lists(positions, min_size=m + 1, max_size=m + 1))  # rows, the avatar last
    idx = np.array([data.draw(st.lists(st.integers(-1, m), min_size=m, max_size=m)) for _ in pids],
                   dtype=np.int64).reshape(len(pids), m)
    instr = [data.draw(st.sampled_from(["move", "rest"])) for _ in pids]
    block = ViewBlock(pids, idx, [view_suffix(i) for i in instr])
    head = view_head(tick, t_ns, state, trial_index)
    assert block.set_head(head)
    xq = fixed_x(np.array(xs))
    block.fill(xq)
    for j, pid in enumerate(pids):
        payload = block.payload(j)
        assert len(payload) == block.length
        model = View(participant=pid, tick=tick, server_time_ns=t_ns, state=state, trial_index=trial_index,
                     balls=[BallSlot(slot=k + 1, x=_expected(xs[i])) for k, i in enumerate(idx[j])],
                     instruction=instr[j])
        assert decode(payload, View) == model
        # the same view unpadded (the path for views with a ball left out) says the same
        plain = view_prefix(pid) + head + ball_texts(idx[j], xq) + view_suffix(instr[j])
        assert decode(plain, View) == model


def test_refilling_some_rows_leaves_the_others_and_the_head_as_they_were():
    idx = np.array([[0, 1, -1], [2, -1, 0], [1, 2, -1]])
    block = ViewBlock([1, 2, 3], idx, [view_suffix()] * 3)
    block.set_head(view_head(5, 10, "trial", 0))
    x = np.array([0.5, -1.0, 2.0, 4.0])
    block.fill(fixed_x(x))
    before = [block.payload(j) for j in range(3)]
    x2 = x.copy()
    x2[2] = -3.25
    block.fill(fixed_x(x2), np.array([1]))
    assert block.payload(0) == before[0] and block.payload(2) == before[2]
    v = decode(block.payload(1), View)
    assert [b.x for b in v.balls] == [-3.25, 4.0, 0.5] and v.tick == 5


def test_a_head_that_does_not_fit_is_refused_not_truncated():
    block = ViewBlock([1], np.array([[0]]), [view_suffix()])
    assert block.set_head(view_head(1, 2, "trial", None))
    too_long = view_head(10**(HEAD_WIDTH), 2, "trial", None)
    assert not block.set_head(too_long)
    block.fill(fixed_x(np.array([1.0, 0.0])))
    assert decode(block.payload(0), View).tick == 1


def test_unshown_rows_are_left_out_of_the_unpadded_balls():
    xq = fixed_x(np.array([0.5, -1.0, 2.0]))
    balls = ball_texts([1, -1, 0], xq, shown=np.array([True, False, True]))
    v = decode(view_prefix(4) + view_head(1, 2, "trial", 0) + balls + view_suffix(), View)
    assert [(b.slot, b.x) for b in v.balls] == [(2, 2.0), (3, 0.5)]


def test_two_hundred_balls_keep_every_x_at_its_place():
    rng = np.random.default_rng(3)
    x = np.clip(rng.normal(0, 4, 201), -X_LIMIT, X_LIMIT)
    idx = np.stack([rng.permutation(201)[:200] - 1 for _ in range(5)])  # -1: the avatar
    block = ViewBlock([10, 20, 30, 40, 50], idx, [view_suffix()] * 5)
    block.set_head(view_head(12, 34, "trial", 2))
    block.fill(fixed_x(x))
    for j in range(5):
        v = decode(block.payload(j), View)
        assert [b.slot for b in v.balls] == list(range(1, 201))
        assert np.allclose([b.x for b in v.balls], x[idx[j]], atol=X_RESOLUTION / 2 + 1e-12)
