import numpy as np
import pytest

from chronos_py.core import graphs


def test_ring_complete_star_path_shapes_and_degrees():
    assert graphs.ring(5).sum(axis=1).tolist() == [2] * 5
    assert graphs.ring(5, directed=True).sum(axis=1).tolist() == [1] * 5
    assert graphs.complete(4).sum() == 12
    s = graphs.star(5, center=2)
    assert s[2].sum() == 4 and s[:, 2].sum() == 4 and s.sum() == 8
    p = graphs.path(4)
    assert p.sum() == 6 and p[0, 1] == 1 and p[0, 3] == 0
    for A in (graphs.ring(6), graphs.complete(6), graphs.star(6), graphs.path(6)):
        assert np.all(np.diag(A) == 0)


def test_custom_graph_validation():
    A = graphs.from_edges(3, [(0, 1)], directed=True)
    assert A[0, 1] == 1 and A[1, 0] == 0
    with pytest.raises(ValueError, match="outside"):
        graphs.from_edges(3, [(0, 3)])
    with pytest.raises(ValueError, match="self-loop"):
        graphs.from_edges(3, [(1, 1)])
    with pytest.raises(ValueError, match="square"):
        graphs.from_adjacency(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="unknown graph"):
        graphs.make_graph("torus", 4)


def test_with_avatar_modes():
    A = graphs.ring(4)
    bi = graphs.with_avatar(A, [0, 2])
    assert bi.shape == (5, 5)
    assert bi[0, 4] == bi[2, 4] == 1 and bi[4, 0] == bi[4, 2] == 1 and bi[1, 4] == 0
    pm = graphs.with_avatar(A, None, mode="pacemaker")
    assert pm[:4, 4].sum() == 4 and pm[4].sum() == 0


def test_algebraic_connectivity_known_values():
    # complete graph K_n: lambda_2 = n; ring C_n: 2 - 2 cos(2 pi / n)
    assert graphs.algebraic_connectivity(graphs.complete(5)) == pytest.approx(5.0)
    assert graphs.algebraic_connectivity(graphs.ring(7)) == pytest.approx(2 - 2 * np.cos(2 * np.pi / 7))
    assert graphs.algebraic_connectivity(graphs.solo(3)) == pytest.approx(0.0, abs=1e-12)
    # adding an avatar connected to all of a ring raises lambda_2
    r7 = graphs.ring(7)
    assert graphs.algebraic_connectivity(graphs.with_avatar(r7)) > graphs.algebraic_connectivity(r7)


def test_avatar_attachments_count():
    from math import comb
    for d in range(8):
        assert len(graphs.avatar_attachments(7, d)) == comb(7, d)
