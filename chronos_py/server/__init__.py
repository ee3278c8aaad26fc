"""The networked real-time core: coordinator (40 Hz tick, Algorithm 1, avatar, views) over Zenoh.

See :class:`chronos_py.server.coordinator.Coordinator`, ``docs/coordinator.md`` (its API) and
``docs/wire-protocol.md`` (what it does each tick).
"""

from .coordinator import Coordinator
from .trial import AvatarSpec, TrialSpec, build_routing, parse_participants

__all__ = ["Coordinator", "AvatarSpec", "TrialSpec", "build_routing", "parse_participants"]
