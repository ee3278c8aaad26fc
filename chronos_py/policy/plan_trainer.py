"""Validation of the model-predictive avatar (``ca_plan_v1``) on fresh random training groups.

    chronos-train --config policies/ca_plan_obs.yaml --out policies/ca_plan_obs.pt

The planner has no weights: it fits its model of the group online (``chronos_py.core.planner``).
What is chosen offline is one of a few settings (``candidates``: overrides of
:class:`~chronos_py.core.planner.PlanParams`), by the fitness the lead trainer uses - mean d +
``loss_weight`` * mean min(d, 0), d = <r_net> - <r_net> of the naive avatar on the same group and
noise - on groups drawn exactly as ``chronos_py.policy.lead_trainer`` draws them (its config
fields), never on the literature groups. With one candidate this is a validation run.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, fields

import numpy as np

from chronos_py.core.avatars import NaiveController
from chronos_py.core.planner import PlanningController, PlanParams
from chronos_py.studies.common import MultiController

from .lead_trainer import LeadTrainConfig, draw_groups, simulate_on_groups


#: LeadTrainConfig fields the planner's validation does not use (the CEM's, and the ones it owns)
_NOT_USED = ("name", "seed", "eval_seconds", "eval_jitter_std", "generations", "population",
             "elite_fraction", "groups_per_generation", "init_mean", "init_std", "min_std", "fixed",
             "search")


@dataclass
class PlanTrainConfig:
    """``groups`` random groups per group size in ``lead.n_humans``, drawn by ``lead``'s fields."""

    name: str = "ca_plan"
    seed: int = 0
    groups: int = 16
    params: dict = field(default_factory=dict)        # PlanParams fields shared by all candidates
    candidates: list = field(default_factory=lambda: [{}])  # per-candidate overrides
    eval_seconds: float = 300.0     # literature-group evaluation for the metadata (0 = skip)
    eval_jitter_std: float = 0.3
    lead: LeadTrainConfig = field(default_factory=LeadTrainConfig)

    @classmethod
    def from_dict(cls, d: dict) -> "PlanTrainConfig":
        d = dict(d)
        d.pop("algorithm", None)
        own = {f.name for f in fields(cls)} - {"lead"}
        mine = {k: d.pop(k) for k in list(d) if k in own}
        lead = LeadTrainConfig.from_dict({"name": mine.get("name", "ca_plan"), "seed": mine.get("seed", 0), **d})
        cfg = cls(**mine, lead=lead)
        if cfg.groups < 1:
            raise ValueError("groups must be >= 1")
        if not isinstance(cfg.candidates, list) or not cfg.candidates:
            raise ValueError("candidates must be a non-empty list of PlanParams overrides")
        for c in [cfg.params, *cfg.candidates]:
            PlanParams.from_dict({**cfg.params, **c})  # raises on unknown or invalid fields
        return cfg

    def to_dict(self) -> dict:
        return {"algorithm": "plan", "name": self.name, "seed": self.seed, "groups": self.groups,
                "params": dict(self.params), "candidates": [dict(c) for c in self.candidates],
                "eval_seconds": self.eval_seconds, "eval_jitter_std": self.eval_jitter_std,
                **{k: v for k, v in self.lead.to_dict().items()
                   if k not in _NOT_USED}}


@dataclass
class PlanTrainResult:
    params: PlanParams
    table: list   # one dict per candidate: fitness, mean/worst difference to naive, per size
    wall_seconds: float


def evaluate_plan(cfg: PlanTrainConfig, params: list[PlanParams], n: int, rng: np.random.Generator,
                  noise_seed: int) -> np.ndarray:
    """<r_net> (P + 1, G): row 0 the naive avatar, then each parameter set, on the same groups/noise
    (the simulator tells each planner its groups' coupling matrices)."""
    groups = draw_groups(cfg.lead, n, cfg.groups, rng)
    G = groups.K.shape[0]
    parts = [(NaiveController(), G)] + [(PlanningController(p), G) for p in params]
    return simulate_on_groups(cfg.lead, groups, MultiController(parts), len(parts), noise_seed)


def train_plan(cfg: PlanTrainConfig, log=print) -> PlanTrainResult:
    t0 = time.perf_counter()
    cands = [PlanParams.from_dict({**cfg.params, **c}) for c in cfg.candidates]
    root = np.random.default_rng(cfg.seed)
    diffs = [[] for _ in cands]
    per_size = [{} for _ in cands]
    for n in cfg.lead.n_humans:
        r = evaluate_plan(cfg, cands, int(n), root, int(root.integers(2**31)))
        for i in range(len(cands)):
            d = r[i + 1] - r[0]
            diffs[i].append(d)
            per_size[i][str(n)] = {"mean_diff": float(d.mean()), "worst_diff": float(d.min()),
                                   "naive": float(r[0].mean())}
        log(f"plan: n = {n}: " + ", ".join(f"{i}: {per_size[i][str(n)]['mean_diff']:+.4f}"
                                            for i in range(len(cands))))
    table = []
    for i, c in enumerate(cfg.candidates):
        d = np.concatenate(diffs[i])
        fit = float(d.mean() + cfg.lead.loss_weight * np.minimum(d, 0.0).mean())
        table.append({"candidate": dict(c), "fitness": fit, "mean_diff": float(d.mean()),
                      "worst_diff": float(d.min()), "groups": int(d.size),
                      "share_at_least_naive": float((d >= -1e-4).mean()), "per_size": per_size[i]})
    best = int(np.argmax([t["fitness"] for t in table]))
    return PlanTrainResult(cands[best], table, time.perf_counter() - t0)
