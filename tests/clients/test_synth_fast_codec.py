"""The synthetic humans' fast codec paths agree with the wire models."""

import json

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from chronos_py.clients.synth_model import ViewArrays, view_arrays
from chronos_py.wire import BallSlot, HandSample, View, WireError, decode, encode
from chronos_py.wire.codec import hand_payload, json_floats
from chronos_py.wire.messages import TRIAL_STATES, X_LIMIT

positions = st.one_of(
    st.floats(min_value=-X_LIMIT, max_value=X_LIMIT, allow_nan=False, allow_infinity=False),
    st.sampled_from([0.0, -0.0, 1e-05, -1.5e-07, 5e-324, 5.0, -5.0]))

views = st.builds(
    lambda pid, tick, t, state, ti, xs, instr: View(
        participant=pid, tick=tick, server_time_ns=t, state=state, trial_index=ti,
        balls=[BallSlot(slot=k + 1, x=x) for k, x in enumerate(xs)], instruction=instr),
    st.integers(1, 9999), st.integers(0, 2**40), st.integers(-2**63, 2**63 - 1),
    st.sampled_from(TRIAL_STATES), st.one_of(st.none(), st.integers(0, 10**6)),
    st.lists(positions, max_size=30), st.sampled_from(["move", "rest"]))


def _same(a: ViewArrays, b: ViewArrays) -> bool:
    return (a[:5] == b[:5] and np.array_equal(a.slots, b.slots) and a.slots.dtype == b.slots.dtype
            and np.array_equal(a.x, b.x))


@settings(max_examples=300, deadline=None)
@given(v=views)
def test_fast_view_equals_the_model(v):
    assert _same(view_arrays(encode(v)), ViewArrays.from_view(v))


GOOD = {"v": 1, "participant": 3, "tick": 5, "server_time_ns": 10, "state": "trial", "trial_index": 0,
        "balls": [{"slot": 1, "x": 0.5}, {"slot": 2, "x": -1.25}], "instruction": "move"}


def _mut(**kw):
    d = json.loads(json.dumps(GOOD))
    for k, v in kw.items():
        if v is KeyError:
            d.pop(k)
        else:
            d[k] = v
    return json.dumps(d).encode()


@pytest.mark.parametrize("payload", [
    b"{nope", b"[]", b'{"v":1}', _mut(v=2), _mut(participant=0), _mut(participant=True),
    _mut(participant=10**30), _mut(tick=-1), _mut(state="dancing"), _mut(trial_index=-3),
    _mut(instruction="jump"), _mut(balls={"slot": 1}), _mut(balls=[{"slot": 1}]),
    _mut(balls=[{"slot": 1, "x": 0.5, "y": 2}]), _mut(balls=[{"slot": 0, "x": 0.5}]),
    _mut(balls=[{"slot": 1001, "x": 0.5}]), _mut(balls=[{"slot": True, "x": 0.5}]),
    _mut(balls=[{"slot": 1, "x": 5.5}]), _mut(balls=[{"slot": 1, "x": "1"}]),
    _mut(balls=[{"slot": 1, "x": 2}]), _mut(balls=[{"slot": 1.0, "x": 0.5}]), _mut(balls=[[1, 0.5]]),
    _mut(extra=1), _mut(state=KeyError), _mut(balls=KeyError), _mut(v=KeyError),
    b'{"v":1,"participant":3,"tick":5,"server_time_ns":10,"state":"trial","balls":[{"slot":1,"x":NaN}]}',
    b'{"v":1,"participant":3,"tick":5,"server_time_ns":10,"state":"trial","balls":[{"slot":1,"x":Infinity}]}',
])
def test_fast_view_refuses_or_accepts_exactly_as_the_model(payload):
    try:
        want = ViewArrays.from_view(decode(payload, View))
    except WireError as e:
        with pytest.raises(WireError) as got:
            view_arrays(payload)
        assert got.value.kind == e.kind
    else:
        assert _same(view_arrays(payload), want)


@settings(max_examples=300, deadline=None)
@given(pid=st.integers(1, 9999), seq=st.integers(0, 2**62), t=st.integers(-2**63, 2**63 - 1), x=positions,
       device=st.sampled_from(["mouse", "synthetic", "other"]),
       instance=st.one_of(st.none(), st.integers(1, 2**53 - 1)))
def test_hand_payload_equals_the_model(pid, seq, t, x, device, instance):
    m = HandSample(participant=pid, seq=seq, client_time_ns=t, x=x, device=device, instance=instance)
    assert hand_payload(pid, seq, t, json_floats([x])[0], device, instance) == encode(m)


# ---- the server's own fixed layout (chronos_py.wire.viewbuf), read with numpy

def _block_payload(pid, m, xs, head=None, instr="move", seed=0):
    from chronos_py.wire.viewbuf import ViewBlock, fixed_x, view_head, view_suffix

    idx = np.random.default_rng(seed).permutation(len(xs))[:m] - 1  # -1: the last x, the avatar's
    block = ViewBlock([pid], idx[None, :], [view_suffix(instr)])
    block.set_head(head or view_head(5, 10, "trial", 0))
    block.fill(fixed_x(np.asarray(xs, float)))
    return block.payload(0)


@settings(max_examples=200, deadline=None)
@given(pid=st.integers(1, 9999), data=st.data(), m=st.integers(1, 120), instr=st.sampled_from(["move", "rest"]))
def test_block_payloads_are_read_from_their_layout_exactly_as_the_model_reads_them(pid, data, m, instr):
    from chronos_py.clients.synth_model import _block_view

    xs = data.draw(st.lists(positions, min_size=m + 1, max_size=m + 1))
    payload = _block_payload(pid, m, xs, instr=instr, seed=m)
    fast = _block_view(payload)
    assert fast is not None  # the layout path, not the JSON fallback
    assert _same(fast, ViewArrays.from_view(decode(payload, View)))
    assert _same(view_arrays(payload), fast)


def _altered():
    good = _block_payload(3, 12, np.linspace(-5, 5, 13))
    i = good.index(b'"x":') + 4  # the first x text
    yield good.replace(b'"x":', b'"x" :', 1)  # still JSON, not the layout: the JSON path
    yield good[:i] + b" 6.00000" + good[i + 8:]  # out of range
    yield good[:i] + b"-0.00000" + good[i + 8:]  # -0.0: allowed
    yield good[:i] + b" 1.0000e" + good[i + 8:]  # not a number
    yield good[:i] + b"+1.00000" + good[i + 8:]  # not JSON
    yield good[:i] + b" 1.00 00" + good[i + 8:]
    yield good.replace(b'{"slot": 2,', b'{"slot": 3,', 1)  # slots out of order: valid JSON, a View
    yield good.replace(b'{"slot": 2,', b'{"slot":02,', 1)  # not JSON
    yield good.replace(b'],"instruction":"move"}', b'],"instruction":"move","balls":[]}')  # a later key
    yield good.replace(b'{"v":1,', b'{"v":1,"balls":[{"slot":1,"x":0.5}],', 1)  # an earlier key: ours wins
    yield good.replace(b'"balls":[', b'"balls":[{"slot":1,"x":0.5},', 1)  # an extra, unpadded ball
    yield good[:-1]  # truncated
    yield good.replace(b'"state":"trial"', b'"state":"dancing"')
    yield good.replace(b'"participant":3,', b'"participant":0,')


@pytest.mark.parametrize("payload", list(_altered()))
def test_altered_block_payloads_are_refused_or_accepted_exactly_as_the_model(payload):
    test_fast_view_refuses_or_accepts_exactly_as_the_model(payload)


def test_the_layout_path_reads_a_two_hundred_ball_view():
    from chronos_py.clients.synth_model import _block_view

    xs = np.random.default_rng(1).uniform(-5, 5, 201)
    payload = _block_payload(17, 200, xs, seed=2)
    fast = _block_view(payload)
    assert fast is not None and fast.slots.tolist() == list(range(1, 201))
    assert _same(fast, ViewArrays.from_view(decode(payload, View)))
