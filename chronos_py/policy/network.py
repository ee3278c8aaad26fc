"""The Q network (paper: 3 -> 128 ReLU -> 64 ReLU -> 11 linear).

Layer names ``l1``, ``l2``, ``l3`` (weights [out, in], y = W x + b).
"""

from __future__ import annotations

import torch
from torch import nn


class QNetwork(nn.Module):
    """MLP ``in_dim -> hidden[0] ReLU -> hidden[1] ReLU -> n_actions`` on float32 (B, in_dim).

    ``input_mask`` (in_dim,) multiplies the input first (a buffer saved with the module): 0 for a
    feature the policy must ignore (e.g. omega_a, see ``TrainConfig.ignore_omega_input``).
    """

    def __init__(self, in_dim: int = 3, n_actions: int = 11, hidden: tuple[int, int] = (128, 64),
                 input_mask: list[float] | None = None):
        super().__init__()
        mask = torch.ones(in_dim) if input_mask is None else torch.tensor(input_mask, dtype=torch.float32)
        self.register_buffer("input_mask", mask)
        self.l1 = nn.Linear(in_dim, hidden[0])
        self.l2 = nn.Linear(hidden[0], hidden[1])
        self.l3 = nn.Linear(hidden[1], n_actions)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.l3(torch.relu(self.l2(torch.relu(self.l1(x * self.input_mask)))))
