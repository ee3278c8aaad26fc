"""chronos-train: train the CA's Q network by DQN and export it as a TorchScript policy.

    chronos-train --config policies/ca_dqn_paper.yaml --out policies/ca_dqn_paper.pt

Writes ``<out>.pt`` (TorchScript), ``<out>.json`` (metadata: kind, actions, dt, omega bounds,
coupling normalization, the training config, seed, git commit, evaluation summary),
``<out>.curves.csv`` and ``<out>.curves.png``. The YAML holds the fields of
:class:`chronos_py.policy.trainer.TrainConfig` (``env:`` the fields of
:class:`chronos_py.policy.env.EnvConfig`); ``--seed`` / ``--episodes`` override them.

``algorithm: dqn_lead`` trains the default CA, the lead-choosing DQN
(:mod:`chronos_py.policy.lead_dqn_trainer`; ``--episodes`` overrides its iterations), and
``algorithm: plan`` picks the model-predictive avatar's setting
(:mod:`chronos_py.policy.plan_trainer`):

    chronos-train --config policies/ca_dqn_lead.yaml --out out/ca_dqn_lead.pt --curves out/curves.csv

``algorithm: cem_lead`` (the lead-law search of the retired ``ca_lead*`` policies) is refused
with a pointer to ``research/cem_lead.py``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import yaml


def load_config(path: str | Path, **overrides):
    from chronos_py.policy.trainer import TrainConfig

    p = Path(path)
    try:
        raw = yaml.safe_load(p.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ValueError(f"{p}: not valid YAML: {exc}") from None
    if not isinstance(raw, dict):
        raise ValueError(f"{p}: the config must be a mapping of TrainConfig fields")
    if raw.get("algorithm") == "dqn_lead":
        from chronos_py.policy.lead_dqn_trainer import config_from_dict

        if overrides.get("seed") is not None:
            raw["seed"] = overrides["seed"]
        if overrides.get("episodes") is not None:
            raw["iterations"] = overrides["episodes"]
        try:
            return config_from_dict(raw)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{p}: {exc}") from None
    if raw.get("algorithm") == "plan":
        from chronos_py.policy.plan_trainer import PlanTrainConfig

        for k in ("seed", "eval_seconds"):
            if overrides.get(k) is not None:
                raw[k] = overrides[k]
        try:
            return PlanTrainConfig.from_dict(raw)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{p}: {exc}") from None
    if raw.get("algorithm") == "cem_lead":
        raise ValueError(f"{p}: algorithm cem_lead (the lead-law search of the retired ca_lead "
                         "policies) is not in the package; run research/cem_lead.py (research/README.md)")
    raw.update({k: v for k, v in overrides.items() if v is not None})
    try:
        return TrainConfig.from_dict(raw)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{p}: {exc}") from None


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="chronos-train", description=__doc__.split("\n")[0])
    ap.add_argument("--config", required=True, help="training config YAML")
    ap.add_argument("--out", required=True, help="output policy path (.pt)")
    ap.add_argument("--seed", type=int, default=None, help="override the config's seed")
    ap.add_argument("--episodes", type=int, default=None, help="override the number of episodes")
    ap.add_argument("--eval-seconds", type=float, default=None,
                    help="literature-group evaluation length for the metadata (0 = skip)")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    ap.add_argument("--curves", default=None,
                    help="dqn_lead: write the per-iteration training curve to this CSV (kept out of "
                         "policies/, which the wheel ships)")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        cfg = load_config(args.config, seed=args.seed, episodes=args.episodes,
                          eval_seconds=args.eval_seconds)
        out = Path(args.out)
        if out.suffix != ".pt":
            raise ValueError(f"--out must end in .pt, got {out.name!r}")
    except (ValueError, FileNotFoundError) as exc:
        print(f"chronos-train: error: {exc}", file=sys.stderr)
        return 2
    from chronos_py.policy.export import build_metadata, save_policy
    from chronos_py.policy.trainer import train, write_curves

    from chronos_py.policy.plan_trainer import PlanTrainConfig

    from chronos_py.policy.lead_dqn_trainer import LeadDQNConfig

    if isinstance(cfg, LeadDQNConfig):
        return _train_dqn_lead(cfg, out, progress=not args.no_progress, curves=args.curves)
    if isinstance(cfg, PlanTrainConfig):
        _train_plan(cfg, out)
    else:
        from chronos_py.policy.kinds import known_kinds

        if cfg.env.kind not in known_kinds():
            print(f"chronos-train: error: history_length > 1 trains kind {cfg.env.kind!r}, retired "
                  f"from the package: train it with research/train.py", file=sys.stderr)
            return 2
        res = train(cfg, progress=not args.no_progress)
        summary = {"episodes": len(res.curves), "transitions": res.transitions,
                   "gradient_steps": res.gradient_steps, "wall_seconds": round(res.wall_seconds, 2),
                   "last_50_mean_r_net": float(sum(c["mean_r_net"] for c in res.curves[-50:]) / min(50, len(res.curves)))}
        meta = build_metadata(kind=cfg.env.kind, dt=cfg.env.dt, omega_bounds=cfg.env.omega_bounds,
                              normalization=cfg.env.normalization, training_config=cfg.to_dict(),
                              seed=cfg.seed, name=out.stem,
                              input_contract={"history_length": cfg.env.history_length,
                                              "history_stride": cfg.env.history_stride},
                              training_summary=summary)
        save_policy(res.network, out, meta)
        write_curves(res.curves, out.with_suffix(".curves.csv"), out.with_suffix(".curves.png"),
                     title=f"{out.stem} (seed {cfg.seed})")
        print(f"chronos-train: wrote {out} in {res.wall_seconds:.1f} s ({res.gradient_steps} gradient steps)",
              file=sys.stderr)
    if cfg.eval_seconds > 0:
        from chronos_py.policy.export import update_metadata
        from chronos_py.studies.evaluate_policy import evaluate_policy_file

        report = evaluate_policy_file(out, seconds=cfg.eval_seconds, jitter_std=cfg.eval_jitter_std,
                                      seed=cfg.seed)
        update_metadata(out, evaluation=report["summary"])
        print(json.dumps(report["summary"], indent=2))
    return 0


def _train_dqn_lead(cfg, out: Path, progress: bool, curves: str | None) -> int:
    """Dueling double DQN of the lead-choosing CA (kind ``ca_dqn_lead_v1``); writes the .pt and the
    .json, the curve only where ``--curves`` says."""
    from chronos_py.policy.lead_dqn_trainer import export, train
    from chronos_py.studies.common import write_csv

    res = train(cfg, progress=progress)
    export(res, cfg, out)
    if curves:
        Path(curves).parent.mkdir(parents=True, exist_ok=True)
        write_csv(Path(curves), res.curve)
    print(f"chronos-train: wrote {out} in {res.wall_seconds:.1f} s ({res.iterations} iterations, "
          f"{res.gradient_steps} gradient steps, {res.transitions} transitions)", file=sys.stderr)
    return 0


def _train_plan(cfg, out: Path) -> None:
    """Pick the planner's setting on fresh training groups; writes the .pt (kind ``ca_plan_v1``),
    the .json (the validation table in ``training_summary``) and the table as CSV."""
    from chronos_py.core.avatars import OMEGA_BOUNDS
    from chronos_py.policy.export import build_metadata, lead_law_module, save_policy
    from chronos_py.policy.kinds import KIND_PLAN
    from chronos_py.policy.plan_trainer import train_plan
    from chronos_py.studies.common import write_csv

    res = train_plan(cfg, log=lambda m: print(m, file=sys.stderr))
    params = res.params.to_dict()
    summary = {"groups_per_size": cfg.groups, "episode_seconds": cfg.lead.episode_seconds,
               "wall_seconds": round(res.wall_seconds, 2), "candidates": res.table}
    meta = build_metadata(kind=KIND_PLAN, dt=cfg.lead.dt, omega_bounds=OMEGA_BOUNDS, normalization="none",
                          training_config=cfg.to_dict(), seed=cfg.seed, name=out.stem,
                          training_summary=summary, plan_params=params)
    save_policy(lead_law_module(KIND_PLAN, params["gain"]), out, meta)
    write_csv(out.with_suffix(".curves.csv"),
              [{"candidate": json.dumps(t["candidate"]), **{k: v for k, v in t.items()
                                                            if k not in ("candidate", "per_size")}}
               for t in res.table])
    print(f"chronos-train: wrote {out} in {res.wall_seconds:.1f} s ({len(res.table)} candidates)",
          file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
