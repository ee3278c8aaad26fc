"""Choose the lead DQN ensemble's pessimism on training-distribution groups (never the literature groups).

    python research/select_pessimism.py OUT.heads.pt --pessimism 0 0.5 1 1.5 2 3

The heads of the file (``<out>.heads.pt``, written beside an ``ensemble_heads`` > 1 policy), behind
each pessimism (:class:`chronos_py.policy.lead_ensemble.EnsembleQ`, the exported decision), run
greedily on groups drawn by the trainer's own sampler (``sample_groups`` with the file's training
config) beside naive twins under the same noise: 32 groups each of 5 and 7 humans, 60 s, seed
1000, once with no delay (``zero_delay_probability`` 1) and once with one (``zero_delay_probability``
0, tau U[0, 0.35] s). Every pessimism sees the same groups and noise.

Per pessimism, over the 128 group-episodes of both conditions, d = <r_net> CA - naive per group:
the mean of d over the episode and over its first 30 s, "fit" = mean d + 3 * mean min(d, 0) (the
plan trainer's criterion: its weight on the groups the CA loses) over each, the paired standard
error of the mean against the first pessimism listed, the share of groups below naive
(d < -1e-4) and the naive share of the decisions; then the same per condition.

The choice, fixed before any run: the pessimism with the highest sum of the two fits (episode
and first 30 s, weighted alike); a tie (within 1e-5) goes to the smaller pessimism.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from chronos_py.policy.lead_dqn_trainer import config_from_dict, run_episode, sample_groups
from chronos_py.policy.lead_ensemble import ensemble_module, load_heads

CONDITIONS = (("no delay", 1.0), ("delay U[0,0.35] s", 0.0))


def score(heads_file: str, pessimisms, groups: int, seconds: float, seed: int):
    heads, meta = load_heads(heads_file)
    cfg = config_from_dict(dict(meta["training_config"]))
    cfg = replace(cfg, groups=groups, episode_seconds=seconds)
    first_n = int(round(30 / cfg.controller_params().decision_s))
    rows = []
    for cond, p0 in CONDITIONS:
        c = replace(cfg, zero_delay_probability=p0)
        for n in c.n_humans:
            ss = np.random.SeedSequence([seed, int(n), int(p0)])
            g = sample_groups(c, int(n), np.random.default_rng(ss.spawn(1)[0]))
            for p in pessimisms:
                q = ensemble_module(heads, p)
                _, a, rew, r_ca, r_nv = run_episode(c, g, q, 0.0, np.random.default_rng(1),
                                                    np.random.default_rng([seed, int(n), 7]))
                rows.append({"condition": cond, "n": int(n), "pessimism": p,
                             "diff": (r_ca - r_nv).tolist(),
                             "diff30": rew[:first_n].mean(axis=0).tolist(),
                             "naive_share": float((a == 0).mean())})
    return rows


def fit(d: np.ndarray) -> float:
    return float(d.mean() + 3.0 * np.minimum(d, 0.0).mean())


def table(rows, cond: str | None = None):
    """Per pessimism: (p, mean d, se, mean d30, se30, fit, fit30, below, naive share)."""
    sel = [r for r in rows if cond is None or r["condition"] == cond]
    ps = list(dict.fromkeys(r["pessimism"] for r in sel))

    def cat(p, key):
        return np.concatenate([r[key] for r in sel if r["pessimism"] == p])

    out = []
    for p in ps:
        d, d30 = cat(p, "diff"), cat(p, "diff30")
        se = [float(np.std(x - cat(ps[0], k), ddof=1) / np.sqrt(len(x))) for x, k in ((d, "diff"), (d30, "diff30"))]
        ns = float(np.mean([r["naive_share"] for r in sel if r["pessimism"] == p]))
        out.append((p, float(d.mean()), se[0], float(d30.mean()), se[1], fit(d), fit(d30),
                    float((d < -1e-4).mean()), ns))
    return out


def choose(rows) -> float:
    t = table(rows)
    best = max(f + f30 for _, _, _, _, _, f, f30, _, _ in t)
    return min(p for p, _, _, _, _, f, f30, _, _ in t if f + f30 >= best - 1e-5)


def summarise(rows) -> str:
    out = []
    for cond in (None,) + tuple(c for c, _ in CONDITIONS):
        out += ["", f"**{cond or 'both conditions'}**", "",
                "| pessimism | mean CA − naive | first 30 s | fit | fit, first 30 s | groups below naive | naive share |",
                "|---|---|---|---|---|---|---|"]
        for p, d, se, d30, se30, f, f30, below, ns in table(rows, cond):
            out.append(f"| {p:g} | {d:+.4f} ± {se:.4f} | {d30:+.4f} ± {se30:.4f} | {f:+.4f} | "
                       f"{f30:+.4f} | {below:.2f} | {ns:.2f} |")
    out += ["", f"chosen (highest fit + fit over the first 30 s): pessimism {choose(rows):g}"]
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("heads", help="<out>.heads.pt of an ensemble policy")
    ap.add_argument("--pessimism", type=float, nargs="+", default=[0.0, 0.5, 1.0, 1.5, 2.0, 3.0])
    ap.add_argument("--groups", type=int, default=32, help="groups per group size and condition")
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--json", type=Path, default=None, help="write the per-group rows here")
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    rows = score(a.heads, a.pessimism, a.groups, a.seconds, a.seed)
    if a.json:
        a.json.write_text(json.dumps(rows))
    print(summarise(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
