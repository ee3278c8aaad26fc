"""The hand-written stand-in CA policy: a real TorchScript file with valid metadata, not trained.

Q(xi)_a = -(dw_a - want)^2 with want = -arg q - 0.2 (omega - 4): the avatar slows down when it is
ahead of its neighbours and drifts towards 4 rad/s. The cost of a policy step does not depend on
its weights, so the benchmarks use it where no trained policy is given; the tests use it where a
policy must behave predictably (tests/conftest.py: the ``tracking_policy`` fixture).

    from standin_policy import write_tracking_policy
    write_tracking_policy(Path("tracker.pt"), dt=0.025)
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["write_tracking_policy"]


def write_tracking_policy(path: Path, dt: float = 0.025, name: str = "tracking_standin") -> Path:
    """Write the stand-in policy (trained-for step ``dt`` seconds, degree normalization) to ``path``."""
    import torch

    from chronos_py.policy.export import build_metadata, save_policy

    class Tracker(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.register_buffer("actions", torch.linspace(-0.5, 0.5, 11))

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            want = -1.0 * x[:, 0:1] - 0.2 * (x[:, 2:3] - 4.0)
            return -(self.actions[None, :] - want) ** 2

    meta = build_metadata(dt=dt, omega_bounds=(-15.0, 15.0), normalization="degree",
                          training_config={"note": "hand-written stand-in, not trained"}, seed=0,
                          name=name, commit="standin")
    path = Path(path)
    save_policy(Tracker(), path, meta)
    return path
