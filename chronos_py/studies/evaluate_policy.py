"""``chronos-sim evaluate-policy``: a CA policy on the three literature groups (docs/model.md §8).

    chronos-sim evaluate-policy ca_dqn.pt --json

Set-up: ring of the group's humans, every oscillator starts at theta = pi/2, T = 300 s,
dt = 0.01 s, the avatar connected to all (it sees and is seen by everybody), every edge - the
avatar's included - carrying the group's per-edge gain (1.25/7, 4.40/7, 1.6 rad/s); avatar
theta_a(0) = pi/2, omega_a(0) = 0, omega_a clamped to the policy's bounds ([-15, 15]). Natural
frequencies are drawn afresh every step, omega_i(k) ~ N(mean_i, sigma^2) with the per-step jitter
sigma = ``--jitter-std`` (default 0.3 rad/s; the paper does not give it, docs/model.md §1).
Repetition r of every condition sees the same noise (common random numbers).

Conditions, all in ONE batched simulation per group (the policy is evaluated once per step on
its whole slice of the batch): no avatar, the policy, the naive avatar (docs/model.md §4, memory
1 - 30 dt), a sweep of fixed frequencies (the best one, chosen afterwards on mean <r_net>, is
reported), and optionally the authors' weights (``--reference-json``, a yardstick, never shipped).
Optionally every human perceives the others and the avatar ``--delay`` seconds late.
Output: <r_net>, <r_tot> (time averages over k = 0..T/dt, mean over repetitions) and the %
increase over no avatar next to the paper's Table 1.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from chronos_py.core import graphs
from chronos_py.core.avatars import CAController, NaiveController, mlp_q_function
from chronos_py.core.kuramoto import coupling_matrix
from chronos_py.core.simulation import simulate_group

from .common import MultiController, RowFixedController

DT = 0.01
REFERENCE_ENV = "CHRONOS_REFERENCE_JSON"


@dataclass(frozen=True)
class LiteratureGroup:
    key: str
    label: str
    omega: tuple[float, ...]  # mean natural frequencies (rad/s)
    edge_gain: float          # per-edge coupling (rad/s)
    paper_increase_r_net: float  # Table 1, %
    paper_increase_r_tot: float
    paper_ca_r_net: float     # reference <r_net> of the authors' CA, naive and best fixed
    paper_naive_r_net: float
    paper_best_fixed_r_net: float


LITERATURE_GROUPS: tuple[LiteratureGroup, ...] = (
    LiteratureGroup("alderisio_g1", "Alderisio 2017 group 1",
                    (4.2568, 4.3143, 4.6691, 4.2951, 4.3623, 2.9433, 4.2184), 1.25 / 7,
                    63.6, 68.7, 0.763, 0.773, 0.780),
    LiteratureGroup("alderisio_g2", "Alderisio 2017 group 2",
                    (2.7151, 2.9299, 4.0344, 2.1476, 3.9117, 3.7429, 3.2827), 4.40 / 7,
                    57.5, 58.0, 0.950, 0.950, 0.950),
    LiteratureGroup("calabrese", "Calabrese 2022",
                    (3.04, 6.36, 3.34, 9.91, 5.21), 1.6,
                    17.8, 20.0, 0.833, 0.854, 0.862),
)


class _SharedNoise:
    """omega(k) (B, n) = mean + sigma * z_r(k), z shared by repetition r across conditions."""

    def __init__(self, mean, sigma: float, reps: int, rows_per_rep: int, rng: np.random.Generator):
        self.mean = np.asarray(mean, float)
        self.sigma, self.reps, self.rng = float(sigma), reps, rng
        self.rep_of_row = np.tile(np.arange(reps), rows_per_rep)

    def __call__(self, k: int) -> np.ndarray:
        z = self.rng.standard_normal((self.reps, len(self.mean)))
        out = self.mean + self.sigma * z[self.rep_of_row]
        return out


def reference_controller_factory(path: str | Path):
    """CA controllers from an authors'-format weight JSON (keys l1.weight [out, in], ...)."""
    d = json.loads(Path(path).read_text())
    try:
        w = [(np.asarray(d[f"l{i}.weight"]), np.asarray(d[f"l{i}.bias"])) for i in (1, 2, 3)]
    except KeyError as exc:
        raise ValueError(f"{path}: reference weights lack {exc}") from None
    q = mlp_q_function(w)
    return lambda: CAController(q)


def evaluate_groups(avatars: dict, *, seconds: float = 300.0, jitter_std: float = 0.3,
                    reps: int = 5, seed: int = 0, sweep=None, delay_s: float = 0.0,
                    groups=LITERATURE_GROUPS, dt: float = DT, random_phases: bool = False) -> dict:
    """Simulate every group: no avatar, each avatar in ``avatars`` {label: factory}, the naive
    avatar and a fixed-frequency sweep. Returns {group key: {condition: {r_net, r_tot, ...}}}.

    ``random_phases``: every oscillator (the avatar too) starts at a phase drawn uniformly,
    repetition r with the same draw in every condition (trials from random phases); else all
    start at pi/2."""
    n_steps = int(round(seconds / dt))
    out: dict = {}
    for gi, g in enumerate(groups):
        n = len(g.omega)
        lo, hi = math.floor(min(g.omega) * 10 - 5) / 10, math.ceil(max(g.omega) * 10 + 5) / 10
        sw = np.asarray(sweep if sweep is not None else np.round(np.arange(lo, hi + 1e-9, 0.1), 3))
        A = graphs.ring(n)
        K0 = coupling_matrix(A, g.edge_gain, "none")
        K = coupling_matrix(graphs.with_avatar(A), g.edge_gain, "none")
        delay_steps = np.full(n, int(round(delay_s / dt))) if delay_s > 0 else None
        ss = np.random.SeedSequence([seed, gi])
        if random_phases:
            th0 = np.random.default_rng([seed, gi, 7]).uniform(-np.pi, np.pi, (reps, n + 1))
        else:
            th0 = np.full((reps, n + 1), np.pi / 2)
        # no avatar
        res0 = simulate_group(K0, th0[:, :n],
                              _SharedNoise(g.omega, jitter_std, reps, 1, np.random.default_rng(ss)),
                              n_steps, dt, delay_steps=delay_steps)
        labels = list(avatars) + ["naive"]
        parts = [(avatars[k](), reps) for k in avatars] + [(NaiveController(), reps)]
        parts.append((RowFixedController(np.repeat(sw, reps)), reps * len(sw)))
        rows = reps * (len(labels) + len(sw))
        ctrl = MultiController(parts)
        res = simulate_group(K, np.tile(th0, (rows // reps, 1)),
                             _SharedNoise(g.omega, jitter_std, reps, len(labels) + len(sw),
                                          np.random.default_rng(ss)),
                             n_steps, dt, controller=ctrl, delay_steps=delay_steps)
        base_net, base_tot = float(res0.mean_r_net.mean()), float(res0.mean_r_tot.mean())
        grp = {"none": {"r_net": base_net, "r_tot": base_tot}}

        def entry(net, tot, **extra):
            e = {"r_net": float(net), "r_tot": float(tot),
                 "increase_r_net_pct": 100.0 * (net - base_net) / base_net,
                 "increase_r_tot_pct": 100.0 * (tot - base_tot) / base_tot}
            e.update(extra)
            return e

        for i, lab in enumerate(labels):
            sl = slice(i * reps, (i + 1) * reps)
            grp[lab] = entry(res.mean_r_net[sl].mean(), res.mean_r_tot[sl].mean(),
                             r_net_per_rep=[round(float(x), 4) for x in res.mean_r_net[sl]])
        off = len(labels) * reps
        fnet = res.mean_r_net[off:].reshape(len(sw), reps).mean(1)
        ftot = res.mean_r_tot[off:].reshape(len(sw), reps).mean(1)
        j = int(np.argmax(fnet))
        grp["best_fixed"] = entry(fnet[j], ftot[j], omega=float(sw[j]))
        grp["paper"] = {"increase_r_net_pct": g.paper_increase_r_net,
                        "increase_r_tot_pct": g.paper_increase_r_tot,
                        "ca_r_net": g.paper_ca_r_net, "naive_r_net": g.paper_naive_r_net,
                        "best_fixed_r_net": g.paper_best_fixed_r_net}
        out[g.key] = grp
    return out


def summarize(groups_result: dict, label: str = "policy") -> dict:
    """Compact per-group summary for the policy metadata: r_net, r_tot, % increases, and whether the
    policy reaches the paper's CA and the best fixed frequency."""
    s = {}
    for key, grp in groups_result.items():
        p = grp[label]
        s[key] = {"r_net": round(p["r_net"], 4), "r_tot": round(p["r_tot"], 4),
                  "increase_r_net_pct": round(p["increase_r_net_pct"], 1),
                  "none_r_net": round(grp["none"]["r_net"], 4),
                  "naive_r_net": round(grp["naive"]["r_net"], 4),
                  "best_fixed_r_net": round(grp["best_fixed"]["r_net"], 4),
                  "best_fixed_omega": grp["best_fixed"]["omega"],
                  "meets_paper_ca": bool(p["r_net"] >= grp["paper"]["ca_r_net"] - 5e-4),
                  "meets_best_fixed": bool(p["r_net"] >= grp["best_fixed"]["r_net"] - 5e-4)}
    return s


def evaluate_policy_file(path, *, seconds: float = 300.0, jitter_std: float = 0.3, reps: int = 5,
                         seed: int = 0, delay_s: float = 0.0, reference_json=None,
                         sweep=None, random_phases: bool = False) -> dict:
    """Load a policy file and evaluate it (plus the reference weights when given)."""
    from chronos_py.policy import load_policy

    pol = load_policy(path)
    avatars = {"policy": pol.make_controller}
    if reference_json:
        avatars["reference"] = reference_controller_factory(reference_json)
    res = evaluate_groups(avatars, seconds=seconds, jitter_std=jitter_std, reps=reps, seed=seed,
                          delay_s=delay_s, sweep=sweep, random_phases=random_phases)
    settings = {"seconds": seconds, "dt": DT, "jitter_std": jitter_std, "repetitions": reps,
                "seed": seed, "delay_s": delay_s,
                "theta0": "uniform, per repetition" if random_phases else "pi/2", "omega_a0": 0.0,
                "graph": "ring", "avatar": "connected to all, bidirectional, per-edge group gain",
                "naive_memory": "1 - 30 dt", "fixed_sweep": "min(omega)-0.5 .. max(omega)+0.5 step 0.1 rad/s"}
    summary = {"settings": settings, "groups": summarize(res)}
    return {"policy": str(pol.name), "kind": pol.kind, "settings": settings, "groups": res,
            "summary": summary}


def _table(report: dict) -> str:
    lines = ["group            cond         <r_net>  <r_tot>  +r_net%  (paper Table 1 +r_net%, paper CA r_net)"]
    for key, grp in report["groups"].items():
        for cond in [c for c in grp if c != "paper"]:
            e = grp[cond]
            inc = f"{e['increase_r_net_pct']:+7.1f}" if "increase_r_net_pct" in e else "      -"
            extra = f" at {e['omega']:.1f} rad/s" if cond == "best_fixed" else ""
            paper = (f"  ({grp['paper']['increase_r_net_pct']:+.1f} %, {grp['paper']['ca_r_net']:.3f})"
                     if cond == "policy" else "")
            lines.append(f"{key:16s} {cond:12s} {e['r_net']:.4f}   {e['r_tot']:.4f}  {inc}{extra}{paper}")
    return "\n".join(lines)


def add_parser(sub) -> None:
    p = sub.add_parser("evaluate-policy", help="a CA policy on the three literature groups (Table 1)")
    p.add_argument("policy", help="policy .pt (path or bundled name)")
    p.add_argument("--json", action="store_true", help="print the full report as JSON")
    p.add_argument("--seconds", type=float, default=300.0, help="simulated time T (s)")
    p.add_argument("--jitter-std", type=float, default=0.3,
                   help="per-step Gaussian jitter sigma of natural frequencies (rad/s)")
    p.add_argument("--reps", type=int, default=5, help="repetitions per condition")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--delay", type=float, default=0.0,
                   help="humans' reaction delay tau (s): they see the others and the avatar late")
    p.add_argument("--random-phases", action="store_true",
                   help="every oscillator starts at a uniform random phase (the same draw per "
                        "repetition in every condition); default: all at pi/2")
    p.add_argument("--reference-json", default=os.environ.get(REFERENCE_ENV),
                   help=f"authors'-format weights JSON to add as a yardstick (env {REFERENCE_ENV})")
    p.add_argument("--update-metadata", action="store_true",
                   help="write the summary into the policy's metadata JSON (evaluation field)")
    p.set_defaults(run=run)


def run(args) -> int:
    if not (args.seconds > 0 and math.isfinite(args.seconds)):
        raise ValueError(f"--seconds must be > 0, got {args.seconds}")
    if args.jitter_std < 0 or args.reps < 1 or args.delay < 0:
        raise ValueError("--jitter-std and --delay must be >= 0, --reps >= 1")
    report = evaluate_policy_file(args.policy, seconds=args.seconds, jitter_std=args.jitter_std,
                                  reps=args.reps, seed=args.seed, delay_s=args.delay,
                                  reference_json=args.reference_json,
                                  random_phases=args.random_phases)
    if args.update_metadata:
        from chronos_py.policy.export import update_metadata
        from chronos_py.policy import load_policy

        update_metadata(load_policy(args.policy).path, evaluation=report["summary"])
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(_table(report))
    return 0
