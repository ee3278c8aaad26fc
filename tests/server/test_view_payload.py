"""The coordinator's fast View payloads are byte for byte the View model's own encoding."""

import math

import numpy as np
from hypothesis import given, settings, strategies as st

from chronos_py.server.coordinator import _getter, _json_floats, view_head, view_templates
from chronos_py.wire import BallSlot, View, decode, encode
from chronos_py.wire.messages import TRIAL_STATES, X_LIMIT

positions = st.one_of(
    st.floats(min_value=-X_LIMIT, max_value=X_LIMIT, allow_nan=False, allow_infinity=False),
    st.sampled_from([0.0, -0.0, 1e-05, -1.5e-07, 1e-16, 5e-324, 2.5e-4, 1.0, -5.0, 5.0, 1 / 3]),
)


def _fast(pid, tick, t_ns, state, trial_index, xs, instruction="move"):
    tpl = view_templates(pid, len(xs), instruction)
    return tpl % ((view_head(tick, t_ns, state, trial_index),) + _getter(list(range(len(xs))))(_json_floats(xs)))


@settings(max_examples=300, deadline=None)
@given(pid=st.integers(1, 9999), tick=st.integers(0, 2**40), t_ns=st.integers(0, 2**63 - 1),
       state=st.sampled_from(TRIAL_STATES), trial_index=st.one_of(st.none(), st.integers(0, 10**6)),
       xs=st.lists(positions, max_size=40), instruction=st.sampled_from(["move", "rest"]))
def test_fast_view_equals_model_encoding(pid, tick, t_ns, state, trial_index, xs, instruction):
    model = View(participant=pid, tick=tick, server_time_ns=t_ns, state=state, trial_index=trial_index,
                 balls=[BallSlot(slot=k + 1, x=x) for k, x in enumerate(xs)], instruction=instruction)
    fast = _fast(pid, tick, t_ns, state, trial_index, xs, instruction)
    assert fast == encode(model)
    assert decode(fast, View) == model


def test_small_magnitudes_are_written_as_pydantic_writes_them():
    # Python's repr gives '1e-05' where the model writes 0.00001: the fast path must follow the model
    for x in (1e-05, 1.5e-07, -3e-06, 9.99e-05):
        assert _json_floats([x]) == [encode(BallSlot(slot=1, x=x)).split(b'"x":')[1][:-1]]


def test_getter_picks_in_slot_order():
    seq = [b"a", b"b", b"c", b"d"]
    assert _getter([])(seq) == ()
    assert _getter([2])(seq) == (b"c",)
    assert _getter([3, 0, -1])(seq) == (b"d", b"a", b"d")


def test_view_with_random_permutation_and_clipped_positions():
    rng = np.random.default_rng(3)
    x = np.clip(rng.normal(0, 4, 201), -X_LIMIT, X_LIMIT).tolist()
    idx = rng.permutation(201)[:150].tolist()
    xb = _json_floats(x)
    payload = view_templates(7, len(idx)) % ((view_head(12, 34, "trial", 2),) + _getter(idx)(xb))
    v = decode(payload, View)
    assert [b.slot for b in v.balls] == list(range(1, 151))
    assert all(b.x == x[i] or (b.x == 0 and x[i] == 0) for b, i in zip(v.balls, idx))
    assert not any(math.isnan(b.x) for b in v.balls)
    assert payload == encode(v)
