import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from chronos_py.core import theorem


def test_constants():
    assert theorem.CHI == pytest.approx(1.871859, abs=1e-6)
    assert theorem.NU == pytest.approx(1.760173, abs=1e-6)
    # chi maximizes sin x + sin(x/2) on [-pi, pi]; nu is that maximum
    x = np.linspace(-np.pi, np.pi, 200001)
    f = np.sin(x) + np.sin(x / 2)
    assert x[np.argmax(f)] == pytest.approx(theorem.CHI, abs=1e-4)
    assert f.max() == pytest.approx(theorem.NU, abs=1e-9)


def test_readme_example_locks_stably():
    r = theorem.analyse(4.6, 3.4, 0.5)
    assert r.theta12 == pytest.approx(0.8831, abs=1e-4)
    assert r.locks and all(ev < 0 for ev in r.eigenvalues)


@given(st.floats(-3, 3), st.floats(0.05, 3))
def test_locked_solution_solves_equation_and_jacobian_is_triangular(dw, c):
    if not theorem.lock_exists(4 + dw / 2, 4 - dw / 2, c):
        with pytest.raises(ValueError, match="no phase lock"):
            theorem.locked_theta12(4 + dw / 2, 4 - dw / 2, c)
        return
    t = theorem.locked_theta12(4 + dw / 2, 4 - dw / 2, c)
    assert abs(t) < theorem.CHI
    assert 2 * np.sin(t) + 2 * np.sin(t / 2) == pytest.approx(dw / c, abs=1e-9)
    J = theorem.jacobian(t, t / 2, c)
    assert J[0, 1] == pytest.approx(0, abs=1e-12)
    assert J[0, 0] == pytest.approx(-c * (2 * np.cos(t) + np.cos(t / 2)))
    assert J[1, 1] == pytest.approx(-3 * c * np.cos(t / 2))


def test_bound_is_strict():
    c = 1.0
    assert not theorem.lock_exists(2 * theorem.NU, 0.0, c)  # at equality an eigenvalue is 0
    assert theorem.lock_exists(2 * theorem.NU - 1e-9, 0.0, c)
