"""The cross-entropy search of the lead law's parameters that trained the retired ``ca_lead*``
policies (kinds ``ca_lead_v1`` and, with ``fixed: {sync_gate: 1}``, ``ca_lead_sync_v1``). Outside
the package: run it from the repository root with the package installed,

    python research/cem_lead.py --config research/policies/ca_lead.yaml --out research/policies/ca_lead.pt

What is searched: the parameters of :class:`chronos_py.core.lead.LeadParams` named in ``search``
(tracking gain, dither, the lag estimate's averaging, the lead per unit of omega * L, ...). The
groups are :func:`chronos_py.policy.lead_trainer.draw_groups`'s; a candidate's fitness is
``mean(d) + loss_weight * mean(min(d, 0))`` with d = <r_net>(candidate) - <r_net>(naive avatar)
per group, on the same groups and noise. Writes the .pt, the .json and ``<out>.curves.csv`` (one
row per generation), then evaluates the policy on the literature groups.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np
import yaml

from chronos_py.core.lead import LeadParams, LeadSeekingController
from chronos_py.policy.lead_trainer import (SEARCH_SPACE, LeadTrainConfig, TrainingGroups, draw_groups,
                                            simulate_on_groups)


def _to_unit(name: str, v: np.ndarray) -> np.ndarray:
    scale, lo, hi = SEARCH_SPACE[name]
    if scale == "log":
        return (np.log(v) - np.log(lo)) / (np.log(hi) - np.log(lo))
    return (np.asarray(v, float) - lo) / (hi - lo)


def _from_unit(name: str, u: np.ndarray) -> np.ndarray:
    scale, lo, hi = SEARCH_SPACE[name]
    u = np.clip(u, 0.0, 1.0)
    if scale == "log":
        return np.exp(np.log(lo) + u * (np.log(hi) - np.log(lo)))
    return lo + u * (hi - lo)


def evaluate_candidates(cfg: LeadTrainConfig, candidates: list[dict], groups: TrainingGroups,
                        noise_seed: int) -> np.ndarray:
    """<r_net> (P + 1, G): row 0 the naive avatar, then each candidate, on the same groups/noise."""
    G = groups.K.shape[0]
    P = len(candidates) + 1
    naive = {"gain": 0.0, "dither": 0.0, "lead0": 0.0}
    rows = [naive] + candidates
    arrays = {}
    for f in fields(LeadParams):
        vals = [r.get(f.name, cfg.fixed.get(f.name, getattr(LeadParams(), f.name))) for r in rows]
        arrays[f.name] = np.repeat(np.asarray(vals, float), G)
    return simulate_on_groups(cfg, groups, LeadSeekingController(LeadParams(**arrays)), P, noise_seed)


@dataclass
class LeadTrainResult:
    params: LeadParams
    history: list
    wall_seconds: float


def train_lead(cfg: LeadTrainConfig, progress: bool = True, log=print) -> LeadTrainResult:
    """Cross-entropy search over ``cfg.search`` (names of :data:`SEARCH_SPACE`); returns the final mean as the policy."""
    t0 = time.perf_counter()
    root = np.random.default_rng(cfg.seed)
    names = list(cfg.search)
    base = {**asdict(LeadParams()), **cfg.init_mean}
    mean = np.array([float(_to_unit(k, np.asarray(base[k], float))) for k in names])
    std = np.full(len(names), float(cfg.init_std))
    n_elite = max(1, int(round(cfg.elite_fraction * cfg.population)))
    history = []
    for gen in range(cfg.generations):
        g_rng, s_rng, n_rng = root.spawn(3)
        units = mean + std * s_rng.standard_normal((cfg.population, len(names)))
        units[0] = mean  # the current mean is always evaluated
        units = np.clip(units, 0.0, 1.0)
        cands = [{k: float(_from_unit(k, u[i])) for i, k in enumerate(names)} for u in units]
        diffs = []
        for n in cfg.n_humans:
            count = max(1, cfg.groups_per_generation // len(cfg.n_humans))
            groups = draw_groups(cfg, int(n), count, g_rng)
            r = evaluate_candidates(cfg, cands, groups, int(n_rng.integers(2**31)))
            diffs.append(r[1:] - r[0][None])
        d = np.concatenate(diffs, axis=1)  # (population, groups)
        fitness = d.mean(axis=1) + cfg.loss_weight * np.minimum(d, 0.0).mean(axis=1)
        order = np.argsort(-fitness)
        elite = units[order[:n_elite]]
        history.append({"generation": gen, "best_fitness": float(fitness[order[0]]),
                        "mean_candidate_fitness": float(fitness[0]),
                        "mean_gain_over_naive": float(d[0].mean()),
                        "worst_group_vs_naive": float(d[0].min()),
                        "mean": {k: float(_from_unit(k, mean[i])) for i, k in enumerate(names)},
                        "seconds": round(time.perf_counter() - t0, 1)})
        if progress:
            h = history[-1]
            log(f"gen {gen}: best {h['best_fitness']:+.4f}, mean-candidate {h['mean_candidate_fitness']:+.4f} "
                f"(gain over naive {h['mean_gain_over_naive']:+.4f}, worst {h['worst_group_vs_naive']:+.4f}) "
                + " ".join(f"{k}={v:.3g}" for k, v in h["mean"].items()) + f" [{h['seconds']} s]")
        mean = elite.mean(axis=0)
        std = np.maximum(elite.std(axis=0), cfg.min_std)
    final = {k: float(_from_unit(k, mean[i])) for i, k in enumerate(names)}
    params = LeadParams(**{**asdict(LeadParams()), **cfg.fixed, **final}).validate()
    return LeadTrainResult(params, history, time.perf_counter() - t0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="cem_lead", description=__doc__.split("\n")[0])
    ap.add_argument("--config", required=True, help="LeadTrainConfig YAML (algorithm: cem_lead)")
    ap.add_argument("--out", required=True, help="output policy path (.pt)")
    ap.add_argument("--generations", type=int, default=None, help="override the config's generations")
    ap.add_argument("--no-progress", action="store_true", help="no per-generation log")
    args = ap.parse_args(argv)
    from chronos_py.core.avatars import OMEGA_BOUNDS
    from chronos_py.policy.export import build_metadata, lead_law_module, save_policy, update_metadata
    from retired_kinds import KIND_LEAD, KIND_LEAD_SYNC  # registers the retired kinds
    from chronos_py.studies.common import write_csv

    raw = yaml.safe_load(Path(args.config).read_text()) or {}
    if args.generations is not None:
        raw["generations"] = args.generations
    try:
        cfg = LeadTrainConfig.from_dict(raw)
    except (TypeError, ValueError) as exc:
        print(f"cem_lead: error: {args.config}: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    res = train_lead(cfg, progress=not args.no_progress, log=lambda m: print(m, file=sys.stderr))
    params = res.params.to_dict()
    summary = {"generations": len(res.history), "population": cfg.population,
               "groups_per_generation": cfg.groups_per_generation,
               "episode_seconds": cfg.episode_seconds, "wall_seconds": round(res.wall_seconds, 2),
               "last_generation": res.history[-1] if res.history else None}
    kind = KIND_LEAD_SYNC if params.get("sync_gate", 0.0) > 0 else KIND_LEAD
    meta = build_metadata(kind=kind, dt=cfg.dt, omega_bounds=OMEGA_BOUNDS, normalization="none",
                          training_config=cfg.to_dict(), seed=cfg.seed, name=out.stem,
                          training_summary=summary, kind_fields={"lead_params": params})
    save_policy(lead_law_module(kind, params["gain"]), out, meta)
    rows = [{k: v for k, v in h.items() if k != "mean"} | {f"mean_{k}": v for k, v in h["mean"].items()}
            for h in res.history]
    write_csv(out.with_suffix(".curves.csv"), rows)
    print(f"cem_lead: wrote {out} in {res.wall_seconds:.1f} s ({len(res.history)} generations)",
          file=sys.stderr)
    if cfg.eval_seconds > 0:
        from chronos_py.studies.evaluate_policy import evaluate_policy_file

        report = evaluate_policy_file(out, seconds=cfg.eval_seconds, jitter_std=cfg.eval_jitter_std,
                                      seed=cfg.seed)
        update_metadata(out, evaluation=report["summary"])
        print(json.dumps(report["summary"], indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
