"""The coordinator's trial model and the roster/edge parsers of the free session's flags.

The model and its routing live in :mod:`chronos_py.protocol.trial` (one model for the session
machine, the coordinator and the recording); ``TrialSpec`` and ``AvatarSpec`` are the names the
coordinator's callers use for them.
"""

from __future__ import annotations

from typing import Sequence

from chronos_py.core import graphs
from chronos_py.protocol.trial import AVATAR, AvatarSetup, Routing, TrialSetup, build_routing, from_setup

TrialSpec = TrialSetup
AvatarSpec = AvatarSetup

__all__ = ["AVATAR", "AvatarSpec", "Routing", "TrialSpec", "build_routing", "from_setup",
           "parse_edges", "parse_participants"]


def parse_participants(text: str) -> list[int]:
    """``"5"`` -> [1..5]; ``"1-5"`` -> [1..5]; ``"1,3,4"``; ``"2-3,7"``."""
    out: list[int] = []
    s = str(text).strip()
    if s.isdigit() and "," not in s:
        n = int(s)
        if n < 1:
            raise ValueError(f"participant count must be >= 1, got {text!r}")
        return list(range(1, n + 1))
    for part in s.split(","):
        part = part.strip()
        if "-" in part:
            a, b = part.split("-", 1)
            if not (a.isdigit() and b.isdigit()) or int(a) < 1 or int(b) < int(a):
                raise ValueError(f"bad participant range {part!r} in {text!r} (use e.g. 1-5)")
            out.extend(range(int(a), int(b) + 1))
        elif part.isdigit() and int(part) >= 1:
            out.append(int(part))
        else:
            raise ValueError(f"bad participant id {part!r} in {text!r}")
    if len(set(out)) != len(out):
        raise ValueError(f"participant ids repeat in {text!r}")
    return out


def parse_edges(text: str, pids: Sequence[int], directed: bool = False) -> tuple[tuple[int, ...], ...]:
    """Adjacency over ``pids`` order from ``"1-2,2-3"`` (participant ids; i-j: i sees j, and j
    sees i unless ``directed``)."""
    idx = {p: i for i, p in enumerate(pids)}
    edges = []
    for part in str(text).split(","):
        part = part.strip()
        if not part:
            continue
        a, sep, b = part.partition("-")
        if not sep or not a.strip().isdigit() or not b.strip().isdigit():
            raise ValueError(f"bad edge {part!r} in {text!r} (use e.g. 1-2,2-3)")
        i, j = int(a), int(b)
        for p in (i, j):
            if p not in idx:
                raise ValueError(f"edge {part!r}: participant {p} is not in the roster {list(pids)}")
        edges.append((idx[i], idx[j]))
    if not edges:
        raise ValueError("a custom graph needs at least one edge (--edges 1-2,2-3)")
    A = graphs.from_edges(len(pids), edges, directed)
    return tuple(tuple(int(v) for v in row) for row in A)
