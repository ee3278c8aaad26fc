"""``chronos-sim frequency-sweep``: the paper's Fig. "bell curve" — fixed-frequency agents vs the CA.

    chronos-sim frequency-sweep --quick --out results/frequency-sweep

Alderisio group 1 (ring of 7, per-edge gain 1.25/7, omega_i(k) ~ N(mean_i, sigma^2) every step),
theta(0) = pi/2, T = 300 s, 5 runs. An agent of constant frequency omega, connected to all
(bidirectional, like the CA), is swept over omega; the CA (and the naive avatar, for reference)
in the same batch. Plots mean +- std of <r_net>, the CA's omega_a(k) and the phases of run 1.
"""

from __future__ import annotations

import time

import numpy as np

from chronos_py.profiles import load_profile

from . import common
from .common import md_table
from .runner import best_fixed, ca_conditions, fixed_condition, mean_std, run_group

NAME = "frequency-sweep"
PROFILE = "alderisio2017_group1"
PAPER_CA_OMEGA = 4.0  # "frequencies that oscillate around 4 rad/s"
PAPER_GROUP_MEAN = 4.15  # "the participants' average of 4.15 rad/s"


def sizes(quick: bool) -> dict:
    if quick:
        return dict(T=8.0, reps=2, omegas=np.arange(3.0, 5.51, 0.5), transient_s=2.0)
    return dict(T=300.0, reps=5, omegas=np.round(np.arange(2.0, 7.001, 0.1), 3), transient_s=10.0)


def add_parser(sub) -> None:
    p = sub.add_parser(NAME, help="Fig. bell curve: fixed-frequency agent swept vs the CA (group 1)")
    common.add_common_arguments(p)
    p.add_argument("--jitter-std", type=float, default=None, help="per-step frequency std (rad/s)")
    p.set_defaults(run=run)


def run(args) -> int:
    avatars = common.resolve_avatars(args)
    out = run_study(args.out, avatars, quick=args.quick, seed=args.seed,
                    jitter_std=args.jitter_std, progress=not args.no_progress)
    print((out.out / "summary.md").read_text())
    return 0


def run_study(out, avatars, quick=False, seed=20240613, jitter_std=None,
              progress=True) -> common.StudyOutput:
    t0 = time.perf_counter()
    out = common.out_dir(out)
    sz = sizes(quick)
    prof = load_profile(PROFILE)
    conds = ca_conditions(avatars) + ca_conditions([common.naive_avatar()]) + [fixed_condition(sz["omegas"])]
    run = run_group(prof, conds, sz["reps"], sz["T"], seed, jitter_std=jitter_std, store_every=10,
                    desc=NAME, progress=progress)
    fx = run.conditions["fixed"]
    i_best, w_best = best_fixed(fx)
    sweep_mean, sweep_std = fx.r_net.mean(axis=1), fx.r_net.std(axis=1, ddof=1) if sz["reps"] > 1 else 0 * fx.r_net[:, 0]
    skip = int(round(sz["transient_s"] / run.store_dt))
    group_mean = float(np.mean(prof.frequencies.means))
    res = {"none": dict(zip(("mean", "std"), mean_std(run.baseline.r_net)))}
    for lab in [a.label for a in avatars] + ["naive"]:
        cr = run.conditions[lab]
        m, s = mean_std(cr.r_net)
        om = cr.omega_a[skip:, 0, :]  # (S, reps)
        res[lab] = {"mean": m, "std": s, "omega_a_mean": float(om.mean()),
                    "omega_a_std": float(om.std())}
    res["best fixed"] = {"mean": float(sweep_mean[i_best]), "std": float(sweep_std[i_best]),
                         "omega": w_best}
    rows = [{"omega": float(w), "r_net_mean": float(m), "r_net_std": float(s)}
            for w, m, s in zip(sz["omegas"], sweep_mean, sweep_std)]
    common.write_csv(out / "sweep.csv", rows)
    primary = avatars[0].label
    ca = run.conditions[primary]
    t = np.arange(ca.omega_a.shape[0]) * run.store_dt
    common.write_csv(out / "ca_run1.csv", [{"t": float(tt), "omega_a": float(w), **{
        f"theta_{i}": float(ca.theta[k, 0, 0, i]) for i in range(prof.n_humans + 1)}}
        for k, (tt, w) in enumerate(zip(t, ca.omega_a[:, 0, 0]))])
    settings = {"group": PROFILE, "T (s)": sz["T"], "runs": sz["reps"], "dt (s)": common.DT,
                "sigma (rad/s)": prof.frequency_jitter_std if jitter_std is None else jitter_std,
                "swept omega (rad/s)": f"{sz['omegas'][0]:.1f} .. {sz['omegas'][-1]:.1f}, {len(sz['omegas'])} values",
                "agent": "connected to all, bidirectional, per-edge gain 1.25/7",
                "omega_a statistics": f"after a {sz['transient_s']:.0f} s transient",
                "seed": seed, "quick": quick}
    common.write_json(out / "sweep.json", {"settings": settings, "results": res,
                                            "sweep": {"omega": sz["omegas"], "mean": sweep_mean, "std": sweep_std},
                                            "group_mean_frequency": group_mean})
    _figure(out, sz["omegas"], sweep_mean, sweep_std, res, run, [a.label for a in avatars], group_mean)
    c = res[primary]
    gap = c["mean"] - res["best fixed"]["mean"]
    md = ["# Frequency sweep (Fig. bell curve)", "", common.settings_block(settings), "",
          md_table(["quantity", "paper", "ours", "difference"], [
              ["CA <r_net> vs best fixed", "'close to the optimum'",
               f"{c['mean']:.3f} ± {c['std']:.3f} vs {res['best fixed']['mean']:.3f} (ω = {w_best:.1f})",
               f"{gap:+.3f}"],
              ["CA ω_a (mean ± std over time)", f"oscillates around {PAPER_CA_OMEGA}",
               f"{c['omega_a_mean']:.2f} ± {c['omega_a_std']:.2f}", f"{c['omega_a_mean'] - PAPER_CA_OMEGA:+.2f}"],
              ["participants' mean frequency", f"{PAPER_GROUP_MEAN}", f"{group_mean:.4f}",
               f"{group_mean - PAPER_GROUP_MEAN:+.4f}"],
              ["best fixed ω", "not given", f"{w_best:.1f}", "—"],
          ]), "", md_table(["condition", "<r_net> mean", "std", "mean ω_a"],
                           [[k, v["mean"], v["std"], v.get("omega_a_mean", v.get("omega"))]
                            for k, v in res.items()]),
          "", "![frequency sweep](frequency_sweep.png)", ""]
    (out / "summary.md").write_text("\n".join(md))
    summ = {"ca_r_net": c["mean"], "best_fixed_r_net": res["best fixed"]["mean"],
            "best_fixed_omega": w_best, "ca_omega_a_mean": c["omega_a_mean"]}
    return common.StudyOutput(NAME, out, summ, time.perf_counter() - t0)


def _figure(out, omegas, m, s, res, run, ca_labels, group_mean) -> None:
    plt = common.figure()
    fig = plt.figure(figsize=(9, 4))
    gs = fig.add_gridspec(2, 2, width_ratios=[1.3, 1])
    ax = fig.add_subplot(gs[:, 0])
    ax.plot(omegas, m, color="C0", label="fixed-frequency agent")
    ax.fill_between(omegas, m - s, m + s, color="C0", alpha=0.25)
    styles = {"naive": ("C2", ":")}
    for j, lab in enumerate(ca_labels + ["naive"]):
        col, ls = styles.get(lab, (["C3", "C1", "C4", "C5"][j % 4], "--"))
        v = res[lab]
        ax.axhline(v["mean"], color=col, ls=ls, label=lab)
        ax.axhspan(v["mean"] - v["std"], v["mean"] + v["std"], color=col, alpha=0.12)
    ax.axhline(res["none"]["mean"], color="gray", lw=0.8, label="no avatar")
    ax.set_xlabel("ω of the agent (rad/s)")
    ax.set_ylabel("⟨r_net⟩")
    ax.legend(fontsize=7)
    ca = run.conditions[ca_labels[0]]
    t = np.arange(ca.omega_a.shape[0]) * run.store_dt
    ax1 = fig.add_subplot(gs[0, 1])
    ax1.plot(t, ca.omega_a[:, 0, 0], color="C3", lw=0.7)
    ax1.axhline(group_mean, color="k", lw=0.6, ls=":")
    ax1.set_ylabel("ω_a (rad/s)")
    ax1.set_title(f"{ca_labels[0]}, run 1", fontsize=9)
    ax2 = fig.add_subplot(gs[1, 1])
    k = t <= min(30.0, t[-1])
    th = ca.theta[:, 0, 0, :]
    for i in range(th.shape[1] - 1):
        ax2.plot(t[k], th[k, i], ".", ms=0.8, color="0.5")
    ax2.plot(t[k], th[k, -1], ".", ms=1.0, color="C3")
    ax2.set_xlim(0, t[k][-1])
    ax2.set_ylabel("θ (rad)")
    ax2.set_xlabel("t (s) (phases: first 30 s)")
    fig.tight_layout()
    common.save_figure(fig, out / "frequency_sweep.png")
