import numpy as np
import pytest

from chronos_py.server.trial import (AVATAR, AvatarSpec, TrialSpec, build_routing, from_setup,
                                     parse_participants)


def test_ring_slots_are_neighbours_shuffled_and_stable():
    spec = TrialSpec(participants=(1, 2, 3, 4, 5), graph="ring", slot_seed=7)
    r1, r2 = build_routing(spec), build_routing(spec)
    assert r1.slots == r2.slots  # stable for the same seed
    for viewer, seen in r1.slots.items():
        assert sorted(seen) == sorted([(viewer - 2) % 5 + 1, viewer % 5 + 1])
    # reshuffled between trials: some viewer's order changes over a few seeds
    orders = {tuple(build_routing(TrialSpec(participants=(1, 2, 3, 4, 5), graph="ring",
                                            slot_seed=s)).slots[1]) for s in range(10)}
    assert len(orders) == 2


def test_avatar_attached_to_all_and_identity_strings():
    spec = TrialSpec(participants=(1, 2, 3), graph="complete", slot_seed=1, avatar=AvatarSpec(kind="naive"))
    r = build_routing(spec)
    for v in (1, 2, 3):
        assert len(r.slots[v]) == 3 and AVATAR in r.slots[v]
        ids = r.identity_strings(v)
        assert "avatar" in ids and f"p{v}" not in ids
    assert set(r.avatar_observes) == {1, 2, 3}


def test_replaced_participant():
    spec = TrialSpec(participants=(1, 2, 3, 4, 5), graph="ring",
                     avatar=AvatarSpec(kind="ca", policy="x", replaces=3))
    r = build_routing(spec)
    assert r.replaced == 3 and r.slots[3] == []
    assert set(r.avatar_attach) == {2, 4}  # those who saw participant 3 now see the avatar
    assert set(r.avatar_observes) == {2, 4}  # the avatar sees whom 3 saw
    for v in (2, 4):
        assert AVATAR in r.slots[v] and 3 not in r.slots[v]
    for v in (1, 5):
        assert AVATAR not in r.slots[v]


def test_pacemaker_observes_nobody_and_custom_graph():
    spec = TrialSpec(participants=(4, 9), adjacency=((0, 1), (0, 0)), graph="custom",
                     avatar=AvatarSpec(kind="fixed", fixed_omega=4.0, mode="pacemaker", attach=(9,)))
    r = build_routing(spec)
    assert r.slots[4] == [9] and r.slots[9] == [AVATAR] and r.avatar_observes == ()


def test_from_setup_takes_the_recorded_form():
    recorded = {"trial_index": 3, "condition": "NA", "participant_ids": [1, 2],
                "graph_adjacency": [[0, 1], [1, 0]], "slot_seed": 11,
                "avatar": {"kind": "naive", "attach": [1, 2], "replaces": None}}
    spec = from_setup(recorded)
    assert spec.participants == (1, 2) and spec.trial_index == 3 and spec.slot_seed == 11
    assert spec.avatar.kind == "naive" and spec.avatar.attach == (1, 2)
    assert np.array_equal(spec.matrix(), [[0, 1], [1, 0]])
    assert from_setup(spec) is spec
    assert from_setup(spec.model_dump(by_alias=True)) == spec
    with pytest.raises(TypeError):
        from_setup(object())


def test_errors():
    with pytest.raises(ValueError, match="replaces participant 9"):
        build_routing(TrialSpec(participants=(1, 2), avatar=AvatarSpec(kind="naive", replaces=9)))
    with pytest.raises(ValueError, match="repeat"):
        build_routing(TrialSpec(participants=(1, 1)))
    assert parse_participants("3") == [1, 2, 3]
    assert parse_participants("2-4,7") == [2, 3, 4, 7]
    for bad in ("0", "a", "3-1", "1,1"):
        with pytest.raises(ValueError):
            parse_participants(bad)


def test_parse_edges_custom_graph():
    from chronos_py.server.trial import parse_edges
    A = parse_edges("1-2, 2-5", [1, 2, 5])
    assert A == ((0, 1, 0), (1, 0, 1), (0, 1, 0))
    assert parse_edges("1-2", [1, 2], directed=True) == ((0, 1), (0, 0))
    r = build_routing(TrialSpec(participants=(1, 2, 5), graph="custom", adjacency=A))
    assert sorted(r.slots[2]) == [1, 5] and r.slots[1] == [2]
    for bad in ("", "1-9", "1:2", "a-b"):
        with pytest.raises(ValueError):
            parse_edges(bad, [1, 2, 5])


from hypothesis import given, settings, strategies as st


@settings(max_examples=60, deadline=None)
@given(n=st.integers(2, 9), graph=st.sampled_from(["ring", "complete", "star", "path", "solo"]),
       seed=st.integers(0, 2**31 - 1), with_avatar=st.booleans(), directed=st.booleans())
def test_routing_slots_are_a_permutation_of_what_the_graph_shows(n, graph, seed, with_avatar, directed):
    pids = tuple(range(3, 3 + n))
    spec = TrialSpec(participants=pids, graph=graph, directed=directed, slot_seed=seed,
                     avatar=AvatarSpec(kind="naive") if with_avatar else None)
    A = spec.matrix()
    r = build_routing(spec)
    for i, v in enumerate(pids):
        expect = [pids[j] for j in range(n) if A[i, j] > 0] + (["avatar"] if with_avatar else [])
        assert sorted(map(str, r.slots[v])) == sorted(map(str, expect))
        assert v not in r.slots[v]
    assert build_routing(spec).slots == r.slots  # seeded: the same trial gives the same slots
