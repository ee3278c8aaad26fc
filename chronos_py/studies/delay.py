"""``chronos-sim delay``: the literature groups when humans react late.

    chronos-sim delay --quick --out results/delay

Each literature group (ring, avatar connected to all, bidirectional, the group's per-edge gain,
omega_i(k) ~ N(mean_i, sigma^2), theta(0) = pi/2, T = 300 s, 5 repetitions) with every human
perceiving the others and the avatar tau seconds late (tau in {0, 0.1, 0.2, 0.3} s) while the
avatar sees current phases. Conditions: no avatar, every CA (the ``--policy``, each shipped policy,
the reference weights when given), the naive avatar and the best fixed frequency (a sweep, chosen
afterwards). ``--observation estimated``: the CA and naive avatars see the humans' phases as the
server gives them (Algorithm 1 on 40 Hz positions with motor noise, extrapolated inside a tick;
``chronos_py.core.observation``; the amplitudes of ``synthetic_delayed``'s humans) instead of the
true ones. Per group, one batch holds every avatar condition at every tau (and one the
no-avatar runs); repetition r sees the same noise everywhere (common random numbers).
"""

from __future__ import annotations

import time

import numpy as np

from chronos_py.profiles import LITERATURE_GROUPS, load_profile

from . import common
from .common import fmt_pct, md_table, pct
from .runner import (EstimatedObservationSpec, best_fixed, ca_conditions, fixed_condition, mean_std,
                     run_group_delays)

NAME = "delay"
# Reference values for group 1 (the authors' CA, no avatar, the naive avatar, the best fixed
# frequency; sigma = 0.3, T = 300 s): a yardstick, not a number of the paper.
REFERENCE_GROUP1 = {0.0: {"paper CA pct": 66.0},
                0.2: {"paper CA": 0.458, "none": 0.431, "naive": 0.623, "best fixed": 0.732,
                      "best fixed omega": 5.0}}
BAR_TAU, BAR_R_NET = 0.2, 0.70
#: --observation estimated takes the hand amplitudes of the networked proof's synthetic humans
OBSERVATION_PROFILE = "synthetic_delayed"


def sizes(quick: bool) -> dict:
    if quick:
        return dict(T=5.0, reps=2, taus=(0.0, 0.2), omegas=np.array([3.0, 4.5, 6.0]))
    return dict(T=300.0, reps=5, taus=(0.0, 0.1, 0.2, 0.3), omegas=np.round(np.arange(1.0, 10.001, 0.1), 3))


def add_parser(sub) -> None:
    p = sub.add_parser(NAME, help="literature groups x reaction delay tau, every avatar")
    common.add_common_arguments(p)
    p.add_argument("--jitter-std", type=float, default=None, help="per-step frequency std (rad/s)")
    p.add_argument("--observation", choices=("true", "estimated"), default="true",
                   help="what the avatars see: the humans' true phases, or what the server gives them "
                        "(Algorithm 1 on 40 Hz positions with motor noise; default %(default)s)")
    p.add_argument("--motor-noise", type=float, default=0.05,
                   help="with --observation estimated: position noise std (screen units; default %(default)s)")
    p.set_defaults(run=run)


def run(args) -> int:
    avatars = common.resolve_avatars(args)
    obs = (EstimatedObservationSpec.from_profile(OBSERVATION_PROFILE, args.motor_noise)
           if args.observation == "estimated" else None)
    out = run_study(args.out, avatars, quick=args.quick, seed=args.seed,
                    jitter_std=args.jitter_std, progress=not args.no_progress, observation=obs)
    print((out.out / "summary.md").read_text())
    return 0


def run_study(out, avatars, quick=False, seed=20240613, jitter_std=None, progress=True,
              groups=LITERATURE_GROUPS, observation: EstimatedObservationSpec | None = None
              ) -> common.StudyOutput:
    t0 = time.perf_counter()
    out = common.out_dir(out)
    sz = sizes(quick)
    labels = [a.label for a in avatars] + ["naive"]
    rows, results = [], {}
    for gi, g in enumerate(groups):
        prof = load_profile(g)
        results[g] = {}
        conds = ca_conditions(avatars) + ca_conditions([common.naive_avatar()]) + [
            fixed_condition(sz["omegas"])]
        runs = run_group_delays(prof, conds, sz["reps"], sz["T"], seed + 1000 * gi, sz["taus"],
                                jitter_std=jitter_std, desc=g, progress=progress, observation=observation)
        for tau, run in runs.items():
            res = {"none": dict(zip(("mean", "std"), mean_std(run.baseline.r_net)))}
            for lab in labels:
                res[lab] = dict(zip(("mean", "std"), mean_std(run.conditions[lab].r_net)))
                res[lab]["r_tot"] = float(run.conditions[lab].r_tot.mean())
            i, w = best_fixed(run.conditions["fixed"])
            m, s = mean_std(run.conditions["fixed"].r_net[i])
            res["best fixed"] = {"mean": m, "std": s, "omega": w}
            results[g][tau] = res
            for lab, v in res.items():
                rows.append({"group": g, "tau_s": tau, "condition": lab, "r_net_mean": v["mean"],
                             "r_net_std": v["std"], "pct_vs_none": pct(v["mean"], res["none"]["mean"])
                             if lab != "none" else 0.0, "omega": v.get("omega")})
    common.write_csv(out / "delay.csv", rows)
    settings = {"T (s)": sz["T"], "repetitions": sz["reps"], "dt (s)": common.DT,
                "tau (s)": list(sz["taus"]), "sigma (rad/s)": "profile (0.3)" if jitter_std is None else jitter_std,
                "delay": "every human perceives others and the avatar tau late; the avatar sees current phases"
                         + ("" if observation is None else " (as estimated, below)"),
                "fixed sweep (rad/s)": f"{sz['omegas'][0]:.1f} .. {sz['omegas'][-1]:.1f}, {len(sz['omegas'])} values",
                "seed": seed, "quick": quick,
                "avatars observe": "true phases" if observation is None else (
                    f"Algorithm 1 estimates at 40 Hz, motor noise {observation.motor_noise_std} "
                    f"(amplitudes + {list(observation.amp_pos)}, - {list(observation.amp_neg)})")}
    common.write_json(out / "delay.json", {"settings": settings,
                                            "avatars": {a.label: a.source for a in avatars},
                                            "results": {g: {str(t): v for t, v in r.items()} for g, r in results.items()},
                                            "reference_group1": REFERENCE_GROUP1})
    _figure(out, results, labels)
    md = ["# Reaction delay", "", common.settings_block(settings),
          "- avatars: " + "; ".join(f"{a.label} = {a.source}" for a in avatars), ""]
    for g, r in results.items():
        md += [f"## {g}", "", "⟨r_net⟩ (mean ± std over repetitions; % over no avatar):", ""]
        hdr = ["τ (s)", "none"] + labels + ["best fixed (ω)"]
        body = []
        for tau, res in r.items():
            base = res["none"]["mean"]
            body.append([tau, f"{base:.3f}"] + [
                f"{res[lab]['mean']:.3f} ± {res[lab]['std']:.3f} ({fmt_pct(pct(res[lab]['mean'], base))})"
                for lab in labels] + [f"{res['best fixed']['mean']:.3f} ({res['best fixed']['omega']:.1f})"])
        md += [md_table(hdr, body), ""]
    g1 = results.get("alderisio2017_group1", {})
    # the reference's "paper CA" is the authors' network; our paper-faithful retraining stands in
    paper = next((lab for lab in ("authors' weights", "ca_dqn_paper") if lab in labels), None)
    if g1:
        md += ["## Against the reference values (group 1)", ""]
        body = []
        if 0.0 in g1 and paper:
            ours = pct(g1[0.0][paper]["mean"], g1[0.0]["none"]["mean"])
            body.append(["τ = 0: paper CA % over none", "+66 %", f"{paper}: {fmt_pct(ours)}", "—"])
        if 0.2 in g1:
            y = REFERENCE_GROUP1[0.2]
            r2 = g1[0.2]
            rows_ = [("none", "none")] + ([(paper, "paper CA")] if paper else []) + [
                ("naive", "naive"), ("best fixed", "best fixed")]
            for lab, key in rows_:
                body.append([f"τ = 0.2: ⟨r_net⟩ {lab}", f"{y[key]:.3f}", f"{r2[lab]['mean']:.3f}",
                             f"{r2[lab]['mean'] - y[key]:+.3f}"])
            body.append(["τ = 0.2: best fixed ω", f"{y['best fixed omega']:.1f}",
                         f"{r2['best fixed']['omega']:.1f}", "—"])
        md += [md_table(["quantity", "reference", "ours", "difference"], body), ""]
    md += ["## The target: CA ≥ naive at every τ and group; ≥ 0.70 at τ = 0.2 in group 1", ""]
    body = []
    for lab in labels[:-1]:
        ok_naive = all(r[t][lab]["mean"] >= r[t]["naive"]["mean"] for r in results.values() for t in r)
        worst = min(r[t][lab]["mean"] - r[t]["naive"]["mean"] for r in results.values() for t in r)
        v = g1.get(BAR_TAU, {}).get(lab, {}).get("mean") if g1 else None
        body.append([lab, "yes" if ok_naive else "no", f"{worst:+.3f}",
                     f"{v:.3f}" if v is not None else "—",
                     ("yes" if v >= BAR_R_NET else "no") if v is not None else "—"])
    md += [md_table(["CA", "≥ naive everywhere", "worst (CA − naive)", "group 1, τ = 0.2", "≥ 0.70"], body),
           "", "![delay](delay.png)", ""]
    (out / "summary.md").write_text("\n".join(md))
    summ = {g: {str(t): {k: v["mean"] for k, v in res.items()} for t, res in r.items()} for g, r in results.items()}
    return common.StudyOutput(NAME, out, summ, time.perf_counter() - t0)


def _figure(out, results, labels) -> None:
    plt = common.figure()
    fig, axes = plt.subplots(1, len(results), figsize=(4.0 * len(results) + 2.0, 3.3), squeeze=False)
    for ax, (g, r) in zip(axes[0], results.items()):
        taus = list(r)
        # one colour per CA (tab20 without its greys, which mark "none"), solid and dash-dot alternating
        cmap = plt.get_cmap("tab20")
        palette = [cmap(i) for i in (0, 2, 4, 6, 8, 10, 12, 16, 18, 1, 3, 5, 7, 9, 11, 13, 17, 19)]
        ca_style = {lab: dict(color=palette[i % len(palette)], ls="-" if i % 2 == 0 else "-.")
                    for i, lab in enumerate(labels[:-1])}
        for lab in ["none"] + labels + ["best fixed"]:
            m = np.array([r[t][lab]["mean"] for t in taus])
            s = np.array([r[t][lab]["std"] for t in taus])
            style = {"none": dict(color="gray"), "naive": dict(color="k", ls=":"),
                     "best fixed": dict(color="k", ls="--")}.get(lab, ca_style.get(lab))
            ax.errorbar(taus, m, yerr=s, marker="o", ms=3, capsize=2, label=lab, **style)
        ax.set_title(g, fontsize=9)
        ax.set_xlabel("τ (s)")
        ax.set_ylabel("⟨r_net⟩")
    handles, names = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, names, fontsize=7, loc="center left", bbox_to_anchor=(0.85, 0.5))
    fig.tight_layout(rect=(0, 0, 0.85, 1))
    common.save_figure(fig, out / "delay.png")
