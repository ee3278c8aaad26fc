"""The avatar controller interface: what every avatar (naive, fixed, CA, lead, planner) implements.

An :class:`AvatarController` is stepped by the simulator, the studies and the server alike:

* ``capabilities``: the :class:`Capability` set it declares (the callers branch on this set,
  never on which attributes happen to exist);
* ``omega_a`` (B,) rad/s: its current frequency (after ``reset``: the initial one);
* ``reset(batch)``: fresh state for B groups;
* ``step(theta, observed, dt) -> omega_a``: ``theta`` (B, n) the phases it perceives (rad, the
  avatar last), ``observed`` (n,) bool the nodes it observes (one mask per group (B, n) when it
  declares ``ROW_MASKS``), ``dt`` the step (s); returns its new frequency (B,) in rad/s. The
  caller integrates the phase.

Optional capabilities, each with the members it promises:

* ``COUPLING``: ``bind_coupling(K)``, the run's coupling matrix (n, n) or (B, n, n), avatar last,
  told before the run (a model-based avatar needs the graph and its own gains);
* ``CONTINUE``: ``continue_from(previous)``, start (now and at every later reset of the same batch
  size) where ``previous``, a controller of the same class, left: the next trial with the same
  people needs no new warm-up;
* ``ROW_MASKS``: ``step`` takes one observation mask per group (B, n), and each row of a batch
  steps as it would alone (so a study may batch groups that observe different nodes);
* ``FEATURES``: ``last_xi`` (B, d), the policy input of its last step (None before the first);
* ``Q_VALUES``: ``actions`` (A,) the frequency increments (rad/s), ``last_action`` (B,) the index
  chosen at its last step and ``last_q`` (B, A) the Q-values it chose from (None before the first).
"""

from __future__ import annotations

from enum import Enum
from typing import Protocol, runtime_checkable

import numpy as np


class Capability(str, Enum):
    """An optional part of the controller interface that a controller declares it has."""

    COUPLING = "coupling"
    CONTINUE = "continue"
    ROW_MASKS = "row_masks"
    FEATURES = "features"
    Q_VALUES = "q_values"


NO_CAPABILITIES: frozenset[Capability] = frozenset()

#: the members each capability promises (checked by :func:`check_controller`)
CAPABILITY_MEMBERS: dict[Capability, tuple[str, ...]] = {
    Capability.COUPLING: ("bind_coupling",),
    Capability.CONTINUE: ("continue_from",),
    Capability.ROW_MASKS: (),
    Capability.FEATURES: ("last_xi",),
    Capability.Q_VALUES: ("actions", "last_action", "last_q"),
}


@runtime_checkable
class AvatarController(Protocol):
    """The interface every avatar implements (see the module docstring)."""

    capabilities: frozenset[Capability]
    omega_a: np.ndarray

    def reset(self, batch: int) -> None: ...

    def step(self, theta: np.ndarray, observed: np.ndarray, dt: float) -> np.ndarray: ...


class CouplingAware(AvatarController, Protocol):
    """An :class:`AvatarController` that declares ``Capability.COUPLING``."""

    def bind_coupling(self, K: np.ndarray) -> None: ...


class Continuable(AvatarController, Protocol):
    """An :class:`AvatarController` that declares ``Capability.CONTINUE``."""

    def continue_from(self, previous: "Continuable") -> None: ...


class FeatureRecorder(AvatarController, Protocol):
    """An :class:`AvatarController` that declares ``Capability.FEATURES``."""

    last_xi: np.ndarray | None


class QValueRecorder(FeatureRecorder, Protocol):
    """An :class:`AvatarController` that declares ``Capability.Q_VALUES`` (and ``FEATURES``)."""

    actions: np.ndarray
    last_action: np.ndarray | None
    last_q: np.ndarray | None


def supports(controller: AvatarController, capability: Capability) -> bool:
    """Whether ``controller`` declares ``capability``."""
    return capability in controller.capabilities


def check_controller(controller: object) -> AvatarController:
    """``controller`` if it implements :class:`AvatarController` with every member its declared
    capabilities promise; TypeError naming the class and what is missing otherwise."""
    name = type(controller).__name__
    if not isinstance(controller, AvatarController):
        missing = [m for m in ("capabilities", "omega_a", "reset", "step") if not hasattr(controller, m)]
        raise TypeError(f"{name} is not an AvatarController: lacks {', '.join(missing)}")
    caps = controller.capabilities
    if not isinstance(caps, frozenset) or not all(isinstance(c, Capability) for c in caps):
        raise TypeError(f"{name}.capabilities must be a frozenset of Capability, got {caps!r}")
    for cap in caps:
        missing = [m for m in CAPABILITY_MEMBERS[cap] if not hasattr(controller, m)]
        if missing:
            raise TypeError(f"{name} declares {cap.value} but lacks {', '.join(missing)}")
    return controller
