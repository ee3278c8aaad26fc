"""An ensemble of Q heads for the lead-choosing CA, and a decision pessimistic where they disagree.

With ``ensemble_heads: K`` (K > 1) in a ``dqn_lead`` config, :func:`~.lead_dqn_trainer.train`
trains K independent :class:`~.lead_dqn_trainer.DuelingQ` networks (each its own initialisation,
target network and minibatch per gradient step, the same double-DQN / Huber rule); exploration
is epsilon-greedy on the heads' mean (:class:`MeanQ`). The exported module (:class:`EnsembleQ`,
kind ``ca_dqn_lead_v1`` as before: float32 (B, 18) -> (B, 7)) returns the decision's scores

    score[naive]  = mean_k Q_k(naive)
    score[lead a] = mean_k Q_k(a) - pessimism * std_k(Q_k(a) - Q_k(naive))

(std with the K - 1 divisor): with pessimism > 0 the controller's first maximum is naive unless
a lead's advantage is large against the heads' disagreement about it. ``pessimism`` is a decision
parameter only (training ignores it); the un-aggregated heads are kept beside the policy in
``<out>.heads.pt`` so that :func:`reexport` writes the same heads with another pessimism:

    python -m chronos_py.policy.lead_ensemble OUT.heads.pt NEW.pt --pessimism 1.5
"""

from __future__ import annotations

import argparse
import copy
import sys
from pathlib import Path

import torch
from torch import nn

from .lead_dqn import N_ACTIONS, N_FEATURES

HEADS_FORMAT = "ca_dqn_lead_heads_v1"


class MeanQ(nn.Module):
    """The heads' mean Q-values: the behaviour of training (epsilon-greedy on it)."""

    def __init__(self, heads):
        super().__init__()
        self.heads = nn.ModuleList(heads)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.stack([h(x) for h in self.heads]).mean(dim=0)


class EnsembleQ(nn.Module):
    """The exported decision of K folded heads (:func:`~.lead_dqn_trainer.fold_dueling`) as one
    wide network: the heads' first layers side by side, their second layers block-diagonal, and
    one output layer that gives, linear in the last hidden layer, the heads' mean Q (A columns)
    and each head's pessimism-scaled advantage over naive (K x A columns, naive's column zero).
    Score = mean - std over the heads of the scaled advantages: three linear layers, a std and
    a subtraction per call (the decision on the server's tick)."""

    def __init__(self, folded, pessimism: float):
        super().__init__()
        k = len(folded)
        if k < 2:
            raise ValueError("an ensemble needs at least 2 heads")
        if not pessimism >= 0:
            raise ValueError(f"pessimism must be >= 0, got {pessimism!r}")
        f0 = folded[0]
        n_in, h1, h2, n_a = f0.l1.in_features, f0.l1.out_features, f0.l2.out_features, f0.q.out_features
        self.l1 = nn.Linear(n_in, k * h1)
        self.l2 = nn.Linear(k * h1, k * h2)
        self.out = nn.Linear(k * h2, n_a + k * n_a)
        with torch.no_grad():
            self.l1.weight.copy_(torch.cat([f.l1.weight for f in folded]))
            self.l1.bias.copy_(torch.cat([f.l1.bias for f in folded]))
            self.l2.weight.copy_(torch.block_diag(*[f.l2.weight for f in folded]))
            self.l2.bias.copy_(torch.cat([f.l2.bias for f in folded]))
            w = torch.zeros(n_a + k * n_a, k * h2, dtype=torch.float64)
            b = torch.zeros(n_a + k * n_a, dtype=torch.float64)
            for i, f in enumerate(folded):
                wq, bq = f.q.weight.double(), f.q.bias.double()
                cols = slice(i * h2, (i + 1) * h2)
                w[:n_a, cols] = wq / k
                b[:n_a] += bq / k
                rows = slice(n_a + i * n_a, n_a + (i + 1) * n_a)
                w[rows, cols] = pessimism * (wq - wq[:1])
                b[rows] = pessimism * (bq - bq[:1])
            self.out.weight.copy_(w.float())
            self.out.bias.copy_(b.float())
        self.heads = k
        self.actions = n_a
        self.register_buffer("pessimism", torch.tensor(float(pessimism), dtype=torch.float32))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.out(torch.relu(self.l2(torch.relu(self.l1(x)))))
        scaled = y[:, self.actions:].reshape(-1, self.heads, self.actions)
        return y[:, :self.actions] - torch.std(scaled, dim=1)


def decision_scores(head_q, pessimism: float):
    """The rule of :class:`EnsembleQ` on numpy Q-values (K, B, A): the reference the tests check
    the module against."""
    import numpy as np

    q = np.asarray(head_q, np.float64)
    m = q.mean(axis=0)
    spread = (q[:, :, 1:] - q[:, :, :1]).std(axis=0, ddof=1)
    return np.concatenate([m[:, :1], m[:, 1:] - pessimism * spread], axis=1)


# ---- training ------------------------------------------------------------------------------------
class EnsembleLearner:
    """K heads, K target networks and one Adam over all of them (Adam is per parameter, so one
    optimiser is K independent ones). Heads and targets are built in order head 0, its target,
    head 1, ... from torch's seeded generator."""

    def __init__(self, cfg):
        from .lead_dqn_trainer import DuelingQ

        self.cfg = cfg
        self.heads, self.targets = [], []
        for _ in range(int(cfg.ensemble_heads)):
            q = DuelingQ(hidden=tuple(cfg.hidden))
            q_t = DuelingQ(hidden=tuple(cfg.hidden))
            q_t.load_state_dict(q.state_dict())
            self.heads.append(q)
            self.targets.append(q_t)
        self.behaviour = MeanQ(self.heads)
        self.opt = torch.optim.Adam(self.behaviour.parameters(), lr=cfg.lr)

    def grad_step(self, replay) -> float:
        """One gradient step of every head on its own minibatch (drawn in head order); returns
        the heads' mean Huber loss."""
        cfg = self.cfg
        total = None
        for q, q_t in zip(self.heads, self.targets):
            s, aa, r, s2 = replay.sample(cfg.batch_size)
            with torch.no_grad():
                a2 = q(s2).argmax(dim=1, keepdim=True)
                target = r + cfg.gamma * q_t(s2).gather(1, a2).squeeze(1)
            pred = q(s).gather(1, aa[:, None]).squeeze(1)
            loss = nn.functional.smooth_l1_loss(pred, target)
            total = loss if total is None else total + loss
        self.opt.zero_grad()
        total.backward()
        for q in self.heads:  # each head's gradient clipped alone, as a single network's is
            nn.utils.clip_grad_norm_(q.parameters(), 10.0)
        self.opt.step()
        return float(total.detach()) / len(self.heads)

    def update_targets(self) -> None:
        for q, q_t in zip(self.heads, self.targets):
            q_t.load_state_dict(q.state_dict())


# ---- export ----------------------------------------------------------------------------------------
def heads_path(policy_path: str | Path) -> Path:
    """``<name>.heads.pt`` beside ``<name>.pt``: the un-aggregated heads (not a policy file)."""
    p = Path(policy_path)
    return p.with_name(p.stem + ".heads.pt")


def ensemble_module(heads, pessimism: float) -> EnsembleQ:
    from .lead_dqn_trainer import fold_dueling

    return EnsembleQ([fold_dueling(h.eval()) for h in heads], pessimism).eval()


def save_ensemble(heads, out: str | Path, meta: dict, pessimism: float) -> Path:
    """Write ``out`` (the :class:`EnsembleQ` module) with ``meta``, and the heads' state dicts
    with ``meta`` to :func:`heads_path` (for :func:`reexport`)."""
    from .export import save_policy

    out = Path(out)
    meta = copy.deepcopy(meta)
    meta["training_config"]["pessimism"] = float(pessimism)
    out.parent.mkdir(parents=True, exist_ok=True)
    # the heads first: whatever happens to the module's export, the training is kept
    torch.save({"format": HEADS_FORMAT, "hidden": [heads[0].l1.out_features, heads[0].l2.out_features],
                "heads": [h.state_dict() for h in heads], "metadata": meta}, heads_path(out))
    save_policy(ensemble_module(heads, pessimism), out, meta)
    return out


def load_heads(path: str | Path):
    """The heads (DuelingQ, eval) and the metadata saved by :func:`save_ensemble`."""
    from .lead_dqn_trainer import DuelingQ

    path = Path(path)
    try:
        raw = torch.load(str(path), map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - torch raises many types; report them alike
        raise ValueError(f"{path}: not a heads file ({type(exc).__name__})") from None
    if not isinstance(raw, dict) or raw.get("format") != HEADS_FORMAT:
        raise ValueError(f"{path}: not a {HEADS_FORMAT} file")
    heads = []
    for sd in raw["heads"]:
        h = DuelingQ(N_FEATURES, N_ACTIONS, tuple(raw["hidden"]))
        h.load_state_dict(sd)
        heads.append(h.eval())
    return heads, raw["metadata"]


def reexport(heads_file: str | Path, out: str | Path, pessimism: float) -> Path:
    """The heads of ``heads_file`` exported to ``out`` with another ``pessimism`` (the metadata
    as trained, its name and ``training_config.pessimism`` updated)."""
    heads, meta = load_heads(heads_file)
    meta = copy.deepcopy(meta)
    meta["name"] = Path(out).stem
    return save_ensemble(heads, out, meta, pessimism)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="re-export a lead DQN ensemble with another pessimism")
    ap.add_argument("heads", help="the <name>.heads.pt written beside a trained ensemble")
    ap.add_argument("out", help="the new policy file (.pt)")
    ap.add_argument("--pessimism", type=float, required=True)
    a = ap.parse_args(argv)
    try:
        out = reexport(a.heads, a.out, a.pessimism)
    except ValueError as exc:
        print(f"lead_ensemble: error: {exc}", file=sys.stderr)
        return 2
    print(f"lead_ensemble: wrote {out} (pessimism {a.pessimism:g})", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
