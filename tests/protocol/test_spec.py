"""Protocol files: the bundled ones load; every kind of mistake gets file, line, path and reason."""

from __future__ import annotations

import re

import pytest

from chronos_py.protocol.schedule import make_schedule
from chronos_py.protocol.spec import ProtocolError, load_protocol, parse_protocol
from chronos_py.resources import bundled_names, data_dir

GOOD = """\
version: 1
name: lab
participants: 3
seed: 1
timing: {trial_s: 2, countdown_s: 1, rest_s: 0}
graphs:
  ring: {kind: ring}
  none: {kind: solo}
policies:
  ca: {file: pol.pt}
avatars:
  ca: {kind: ca, policy: ca}
  fx: {kind: fixed, omega: 4.0}
conditions:
  Solo: {graph: none, questionnaire: false, estimates_frequency: true}
  P: {graph: ring}
  CA-RC: {graph: ring, avatar: ca, replace: closest}
  FX: {graph: ring, avatar: fx, attach: [1, 2]}
blocks:
  - {conditions: [Solo], repeats: 2, order: fixed}
  - {conditions: [P, CA-RC, FX], repeats: 2}
"""


def test_bundled_protocols_load_and_match_the_paper():
    five = load_protocol("five_conditions.yaml")
    assert five.participants == 5 and five.timing.trial_s == 30 and five.timing.countdown_s == 5
    sched = make_schedule(five)
    assert [t.condition for t in sched.trials[:5]] == ["Solo"] * 5
    rest = [t.condition for t in sched.trials[5:]]
    assert sorted(set(rest)) == ["CA", "CA-RC", "CA-RF", "NA", "P"]
    assert all(rest.count(c) == 5 for c in set(rest)) and len(rest) == 25
    assert rest != ["P", "CA", "NA", "CA-RC", "CA-RF"] * 5  # mixed
    assert five.conditions["CA-RF"].replace == "farthest"
    assert five.conditions["CA"].attach == "all" and five.avatars["naive"].kind == "naive"
    demo = load_protocol("demo")  # bare name without suffix
    assert set(demo.conditions) == set(five.conditions)
    assert make_schedule(demo).counts() == {c: 1 for c in five.conditions}
    assert demo.timing.trial_s <= 5
    for f in data_dir("protocols").glob("*.yaml"):
        load_protocol(f)


def test_schedule_is_seeded_and_deterministic():
    spec = parse_protocol(GOOD, "lab.yaml")
    a, b = make_schedule(spec), make_schedule(spec)
    assert a == b
    orders = {tuple(t.condition for t in make_schedule(spec, seed=s).trials) for s in range(20)}
    assert len(orders) > 3
    assert [t.condition for t in a.trials[:2]] == ["Solo", "Solo"]
    assert [t.index for t in a.trials] == list(range(8))
    assert len({t.slot_seed for t in a.trials}) == 8


def _err(text: str) -> ProtocolError:
    with pytest.raises(ProtocolError) as ei:
        parse_protocol(text, "lab.yaml")
    return ei.value


def _edit(old: str, new: str) -> str:
    assert old in GOOD, old
    return GOOD.replace(old, new, 1)


@pytest.mark.parametrize("text, line, path, reason", [
    # YAML syntax
    (GOOD + "  - {conditions: [P\n", None, "", "invalid YAML"),
    # unknown key, top level and nested
    (_edit("seed: 1", "seed: 1\nsede: 2"), 5, "sede", "unknown key"),
    (_edit("ring: {kind: ring}", "ring: {kind: ring, directd: true}"), 7, "graphs.ring.directd", "unknown key"),
    # missing required field
    (_edit("participants: 3\n", ""), None, "participants", "required field missing"),
    # wrong type
    (_edit("participants: 3", "participants: three"), 3, "participants", "valid integer"),
    (_edit("seed: 1", "seed: -4"), 4, "seed", "greater than or equal"),
    # bad literal
    (_edit("{kind: ring}", "{kind: circle}"), 7, "graphs.ring.kind", "'ring'"),
    # YAML 1.1 boolean trap: `no` is not a boolean here
    (_edit("questionnaire: false, estimates", "questionnaire: no, estimates"), 15,
     "conditions.Solo.questionnaire", "valid boolean"),
    # duplicate key
    (_edit("seed: 1", "seed: 1\nseed: 2"), 5, "seed", "duplicate key"),
    # undefined references
    (_edit("P: {graph: ring}", "P: {graph: rign}"), 16, "conditions.P.graph", "unknown graph 'rign'"),
    (_edit("avatar: fx, attach", "avatar: fy, attach"), 18, "conditions.FX.avatar", "unknown avatar 'fy'"),
    (_edit("{kind: ca, policy: ca}", "{kind: ca, policy: cb}"), 12, "avatars.ca.policy", "unknown policy 'cb'"),
    (_edit("[P, CA-RC, FX]", "[P, CA-RC, FX, Q]"), 21, "blocks[1].conditions[3]", "unknown condition 'Q'"),
    # inconsistent values
    (_edit("{kind: fixed, omega: 4.0}", "{kind: fixed}"), 13, "avatars.fx.omega", "needs omega"),
    (_edit("{kind: ca, policy: ca}", "{kind: ca}"), 12, "avatars.ca.policy", "needs a policy"),
    (_edit("attach: [1, 2]", "attach: [1, 7]"), 18, "conditions.FX.attach[1]", "not a participant id"),
    (_edit("P: {graph: ring}", "P: {graph: ring, replace: closest}"), 16, "conditions.P.replace",
     "replace needs an avatar"),
    (_edit("- {conditions: [Solo], repeats: 2, order: fixed}\n", ""), 20, "blocks[0].conditions[1]",
     "no earlier block"),
    (_edit("participants: 3", "participants: 3\nparticipant_ids: [1, 2]"), 4, "participant_ids",
     "lists 2 ids"),
    (_edit("FX: {graph: ring, avatar: fx, attach: [1, 2]}", "FX: {graph: ring, avatar: fx, attach: [1, 2]}\n"
           "  X: {graph: ring}"), 19, "conditions.X", "no block uses it"),
    (_edit("timing: {trial_s: 2,", "timing: {trial_s: .inf,"), 5, "timing.trial_s", "finite"),
    (_edit("repeats: 2}", "repeats: 0}"), 21, "blocks[1].repeats", "greater than or equal to 1"),
    # participant information fields
    (_edit("seed: 1", "seed: 1\nparticipant_fields: [age, age]"), 5, "participant_fields", "unique"),
    (_edit("seed: 1", "seed: 1\nparticipant_fields: [subject_code]"), 5, "participant_fields",
     "always asked"),
    (_edit("seed: 1", "seed: 1\nparticipant_fields: [hand edness]"), 5, "participant_fields[0]",
     "pattern"),
    # starting without the missing needs trials that go on without them
    (_edit("rest_s: 0}", "rest_s: 0, on_wait_timeout: start}\nparticipant_loss: abort"), 5,
     "timing.on_wait_timeout", "participant_loss: continue"),
])
def test_each_kind_of_mistake_is_named(text, line, path, reason):
    e = _err(text)
    problems = e.problems
    hit = [p for p in problems if p[1] == path and reason.lower() in p[2].lower()]
    assert hit, f"expected {path}: {reason} in {problems}"
    if line is not None:
        assert hit[0][0] == line, problems
    msg = str(e)
    assert "lab.yaml" in msg and path in msg


def test_top_level_not_a_mapping_and_several_problems_listed():
    assert "mapping" in str(_err("- 1\n- 2\n"))
    e = _err(_edit("seed: 1", "seed: x\nfoo: 1"))
    assert len(e.problems) == 2 and str(e).startswith("2 problems in lab.yaml")


def test_unknown_file_says_what_is_bundled(tmp_path):
    # the message lists the bundled protocols by the bare names that load_protocol accepts
    with pytest.raises(FileNotFoundError) as e:
        load_protocol("no_such_protocol.yaml")
    msg = str(e.value)
    assert "'no_such_protocol.yaml' not found" in msg
    names = msg.split("bundled protocols: ")[1].rstrip(")").split(", ")
    assert names == bundled_names("protocols") and "demo" in names
    assert load_protocol("demo") == load_protocol("demo.yaml")
    p = tmp_path / "mine.yaml"
    p.write_text(GOOD.replace("seed: 1", "seed: true"))
    with pytest.raises(ProtocolError, match=re.escape(f"{p}:4: seed:")):
        load_protocol(p)


def test_module_cli_checks_a_file_and_prints_the_schedule(tmp_path, capsys):
    from chronos_py.protocol.__main__ import main
    assert main(["five_conditions.yaml"]) == 0
    out = capsys.readouterr().out
    assert "30 trials" in out and out.count("Solo") == 5 and "replacing the closest" in out
    bad = tmp_path / "bad.yaml"
    bad.write_text(GOOD.replace("seed: 1", "seed: 1\nsede: 2"))
    assert main([str(bad)]) == 2
    assert f"{bad}:5: sede: unknown key" in capsys.readouterr().err
