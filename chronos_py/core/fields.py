"""Strict construction of config dataclasses from plain dicts (YAML, JSON metadata)."""

from __future__ import annotations

from dataclasses import fields


def reject_unknown_fields(cls, d: dict, label: str) -> None:
    """Raise ValueError naming every key of ``d`` that is not a field of dataclass ``cls``."""
    known = {f.name for f in fields(cls)}
    bad = sorted(set(d) - known)
    if bad:
        raise ValueError(f"unknown {label} field(s) {', '.join(bad)} (known: {', '.join(sorted(known))})")
