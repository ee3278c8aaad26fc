"""Participant profiles: the bundled files load, their numbers are the literature's, bad files are
reported with file, field and reason."""

import math

import numpy as np
import pytest
import yaml

from chronos_py import resources
from chronos_py.core.graphs import ring
from chronos_py.profiles import (LITERATURE_GROUPS, ProfileError, list_profiles, load_profile,
                                 parse_profile)


def test_every_bundled_profile_loads():
    names = list_profiles()
    assert set(LITERATURE_GROUPS) <= set(names)
    assert "uniform_4pm0.6" in names
    for n in names:
        p = load_profile(n)
        assert p.name == n
        K = p.coupling_matrix(avatar=True)
        assert K.shape == (p.n_humans + 1, p.n_humans + 1)


def test_literature_numbers_and_per_edge_gains():
    g1 = load_profile("alderisio2017_group1")
    assert g1.frequencies.means[5] == 2.9433 and g1.n_humans == 7
    assert g1.per_edge_gain() == pytest.approx(1.25 / 7)
    K = g1.coupling_matrix(avatar=True)
    np.testing.assert_allclose(K[:7, :7], ring(7) * 1.25 / 7)
    np.testing.assert_allclose(K[:7, 7], 1.25 / 7)  # avatar edges carry the group's gain
    np.testing.assert_allclose(K[7, :7], 1.25 / 7)
    assert load_profile("alderisio2017_group2").per_edge_gain() == pytest.approx(4.4 / 7)
    cal = load_profile("calabrese2022")
    assert cal.per_edge_gain() == 1.6 and cal.frequencies.means == [3.04, 6.36, 3.34, 9.91, 5.21]


def test_draws_are_seeded_and_in_range():
    p = load_profile("uniform_4pm0.6")
    a = p.mean_frequencies(np.random.default_rng(3), 1000)
    b = p.mean_frequencies(np.random.default_rng(3), 1000)
    np.testing.assert_array_equal(a, b)
    assert a.shape == (1000, 2) and a.min() >= 3.4 and a.max() <= 4.6
    th = p.initial_theta(np.random.default_rng(1), 50, avatar=True)
    assert th.shape == (50, 3)
    assert th[:, :2].min() >= math.pi / 4 and th[:, :2].max() <= 3 * math.pi / 4
    np.testing.assert_allclose(th[:, 2], math.pi / 2)
    g1 = load_profile("alderisio2017_group1")
    src = g1.frequency_source(np.random.default_rng(0), 4000)
    w = src(0)
    np.testing.assert_allclose(w.std(axis=0), 0.3, rtol=0.08)
    np.testing.assert_allclose(w.mean(axis=0), g1.frequencies.means, atol=0.03)


def test_synthetic_traits_default_and_per_human():
    assert load_profile("alderisio2017_group1").human(3).amplitude_pos == 3.0
    trio = load_profile("synthetic_trio")
    assert trio.human(2).reaction_delay_s == 0.3
    assert trio.human(0).amplitude_pos != trio.human(0).amplitude_neg
    with pytest.raises(IndexError):
        trio.human(3)


def _base():
    return yaml.safe_load(resources.find("participants", "calabrese2022.yaml").read_text())


@pytest.mark.parametrize("mutate, field, reason", [
    (lambda d: d["coupling"].update(c=-1), "coupling.c", "greater than or equal to 0"),
    (lambda d: d["frequencies"].update(means=[1.0, 2.0]), "(top level)", "n_humans is 5"),
    (lambda d: d.update(colour="red"), "colour", "Extra inputs"),
    (lambda d: d["graph"].update(kind="torus"), "graph.kind", "ring"),
    (lambda d: d.update(humans=[{"amplitude_pos": 0}] * 5), "humans[0].amplitude_pos", "greater than 0"),
    (lambda d: d.update(frequencies={"kind": "uniform", "low": 5, "high": 4}), "frequencies.uniform",
     "must be >= low"),
])
def test_bad_file_names_file_field_and_reason(tmp_path, mutate, field, reason):
    d = _base()
    mutate(d)
    f = tmp_path / "bad.yaml"
    f.write_text(yaml.safe_dump(d))
    with pytest.raises(ProfileError) as exc:
        load_profile(f)
    msg = str(exc.value)
    assert str(f) in msg and f"field '{field}" in msg and reason in msg, msg


def test_not_yaml_not_mapping_and_missing(tmp_path):
    f = tmp_path / "x.yaml"
    f.write_text("name: [unclosed")
    with pytest.raises(ProfileError, match="not valid YAML"):
        load_profile(f)
    f.write_text("- 1\n- 2\n")
    with pytest.raises(ProfileError, match="expected a mapping"):
        load_profile(f)
    with pytest.raises(ProfileError, match="not found"):
        load_profile("no_such_group")
    with pytest.raises(ProfileError, match="field 'coupling'"):
        parse_profile({"name": "x", "n_humans": 2, "frequencies": {"kind": "fixed", "means": [1, 2]}})
