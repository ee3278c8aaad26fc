"""Interaction graphs as adjacency matrices.

``A[i, j] = 1`` means *j influences i* (i sees j). Matrices are float arrays of shape (n, n)
with a zero diagonal. An avatar, when attached, is appended as the last node.
"""

from __future__ import annotations

from itertools import combinations
from typing import Iterable, Literal, Sequence

import numpy as np

GraphKind = Literal["ring", "complete", "star", "path", "solo"]
AvatarMode = Literal["bidirectional", "pacemaker"]


def _check_n(n: int) -> None:
    if int(n) != n or n < 1:
        raise ValueError(f"graph size must be a positive integer, got {n!r}")


def ring(n: int, directed: bool = False) -> np.ndarray:
    """Ring: i sees i+1 (and i-1 unless ``directed``). Shape (n, n)."""
    _check_n(n)
    A = np.zeros((n, n))
    if n == 1:
        return A
    for i in range(n):
        A[i, (i + 1) % n] = 1.0
        if not directed:
            A[i, (i - 1) % n] = 1.0
    np.fill_diagonal(A, 0.0)
    return A


def complete(n: int) -> np.ndarray:
    """Complete graph, shape (n, n)."""
    _check_n(n)
    return np.ones((n, n)) - np.eye(n)


def solo(n: int) -> np.ndarray:
    """No interaction at all, shape (n, n)."""
    _check_n(n)
    return np.zeros((n, n))


def star(n: int, center: int = 0, directed: bool = False) -> np.ndarray:
    """Star around ``center``: leaves see the centre (and the centre sees them unless ``directed``)."""
    _check_n(n)
    if not 0 <= center < n:
        raise ValueError(f"star centre {center} outside 0..{n - 1}")
    A = np.zeros((n, n))
    for i in range(n):
        if i != center:
            A[i, center] = 1.0
            if not directed:
                A[center, i] = 1.0
    return A


def path(n: int, directed: bool = False) -> np.ndarray:
    """Path 0-1-...-(n-1): i sees i+1 (and i-1 unless ``directed``)."""
    _check_n(n)
    A = np.zeros((n, n))
    for i in range(n - 1):
        A[i, i + 1] = 1.0
        if not directed:
            A[i + 1, i] = 1.0
    return A


def from_edges(n: int, edges: Iterable[Sequence[int]], directed: bool = False) -> np.ndarray:
    """Custom graph from ``(i, j)`` pairs meaning *i sees j* (both ways unless ``directed``)."""
    _check_n(n)
    A = np.zeros((n, n))
    for k, edge in enumerate(edges):
        if len(edge) != 2:
            raise ValueError(f"edge #{k} {edge!r} is not a pair (i, j)")
        i, j = int(edge[0]), int(edge[1])
        if not (0 <= i < n and 0 <= j < n):
            raise ValueError(f"edge #{k} ({i}, {j}) has a node outside 0..{n - 1}")
        if i == j:
            raise ValueError(f"edge #{k} ({i}, {j}) is a self-loop")
        A[i, j] = 1.0
        if not directed:
            A[j, i] = 1.0
    return A


def from_adjacency(adjacency) -> np.ndarray:
    """Validate a custom 0/1 adjacency matrix (square, zero diagonal) and return it as floats."""
    A = np.asarray(adjacency, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"adjacency must be square, got shape {A.shape}")
    if not np.isin(A, (0.0, 1.0)).all():
        raise ValueError("adjacency entries must be 0 or 1")
    if np.any(np.diag(A) != 0):
        raise ValueError("adjacency diagonal must be zero (no self-loops)")
    return A.copy()


def make_graph(kind: str, n: int, directed: bool = False, edges=None, adjacency=None,
               center: int = 0) -> np.ndarray:
    """Build a graph by name: ring | complete | star | path | solo | custom."""
    if kind == "ring":
        return ring(n, directed)
    if kind == "complete":
        return complete(n)
    if kind == "star":
        return star(n, center=center, directed=directed)
    if kind == "path":
        return path(n, directed)
    if kind == "solo":
        return solo(n)
    if kind == "custom":
        if adjacency is not None:
            A = from_adjacency(adjacency)
            if A.shape[0] != n:
                raise ValueError(f"custom adjacency is {A.shape[0]}x{A.shape[0]}, group has {n}")
            return A
        if edges is not None:
            return from_edges(n, edges, directed)
        raise ValueError("custom graph needs 'edges' or 'adjacency'")
    raise ValueError(f"unknown graph kind {kind!r} (ring, complete, star, path, solo, custom)")


def with_avatar(A: np.ndarray, attach: Sequence[int] | None = None,
                mode: AvatarMode = "bidirectional") -> np.ndarray:
    """Append an avatar node (index n) attached to ``attach`` (default: everybody).

    ``bidirectional``: the attached humans see the avatar and the avatar sees them.
    ``pacemaker``: the attached humans see the avatar; the avatar sees nobody.
    Returns shape (n + 1, n + 1).
    """
    A = np.asarray(A, dtype=float)
    n = A.shape[0]
    idx = list(range(n)) if attach is None else [int(i) for i in attach]
    for i in idx:
        if not 0 <= i < n:
            raise ValueError(f"avatar attachment {i} outside 0..{n - 1}")
    if mode not in ("bidirectional", "pacemaker"):
        raise ValueError(f"unknown avatar mode {mode!r}")
    out = np.zeros((n + 1, n + 1))
    out[:n, :n] = A
    out[idx, n] = 1.0
    if mode == "bidirectional":
        out[n, idx] = 1.0
    return out


def laplacian(A: np.ndarray) -> np.ndarray:
    """Laplacian D - A of the undirected version of ``A`` (symmetrized: an edge either way)."""
    S = ((np.asarray(A) + np.asarray(A).T) > 0).astype(float)
    return np.diag(S.sum(axis=1)) - S


def algebraic_connectivity(A: np.ndarray) -> float:
    """lambda_2: second smallest eigenvalue of the (symmetrized) Laplacian."""
    n = np.asarray(A).shape[0]
    if n < 2:
        return 0.0
    ev = np.linalg.eigvalsh(laplacian(A))
    return float(np.sort(ev)[1])


def avatar_attachments(n: int, degree: int) -> list[tuple[int, ...]]:
    """Every set of ``degree`` humans (out of n) an avatar can be attached to."""
    if not 0 <= degree <= n:
        raise ValueError(f"avatar degree {degree} outside 0..{n}")
    return list(combinations(range(n), degree))
