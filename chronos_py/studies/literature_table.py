"""``chronos-sim literature-table``: the paper's Table 1 on the three literature groups.

    chronos-sim literature-table --quick --out results/literature-table

Ring, avatar connected to all (bidirectional; each of its edges carries the group's per-edge gain),
theta(0) = pi/2 (avatar too, omega_a(0) = 0), T = 300 s, dt = 0.01 s, 5 repetitions,
omega_i(k) ~ N(mean_i, sigma^2) every step (sigma from the profile, 0.3 rad/s by default).
% increase over no avatar of <r_net>, <r_tot>, <rho_net>, <rho_tot> (window T_w) for each CA, the
naive avatar and the best fixed frequency (a sweep, chosen afterwards by <r_net>).
"""

from __future__ import annotations

import time

import numpy as np

from chronos_py.profiles import LITERATURE_GROUPS, load_profile

from . import common
from .common import fmt_pct, md_table, pct
from .runner import best_fixed, ca_conditions, fixed_condition, fixed_rho, rho_of, run_group

NAME = "literature-table"
# Table 1 of the paper: % increase with the CA.
PAPER_TABLE1 = {
    "alderisio2017_group1": {"r_net": 63.6, "r_tot": 68.7, "rho_net": 49.8, "rho_tot": 52.4},
    "alderisio2017_group2": {"r_net": 57.5, "r_tot": 58.0, "rho_net": 19.6, "rho_tot": 19.6},
    "calabrese2022": {"r_net": 17.8, "r_tot": 20.0, "rho_net": 10.4, "rho_tot": 10.4},
}
# Reference <r_net> of the authors' CA, the naive avatar and the best fixed frequency in these
# groups (sigma = 0.3, T = 300 s): a yardstick, not a number of the paper.
REFERENCE_R_NET = {
    "alderisio2017_group1": {"paper CA": 0.763, "naive": 0.773, "best fixed": 0.780},
    "alderisio2017_group2": {"paper CA": 0.950, "naive": 0.950, "best fixed": 0.950},
    "calabrese2022": {"paper CA": 0.833, "naive": 0.854, "best fixed": 0.862},
}
METRICS = ("r_net", "r_tot", "rho_net", "rho_tot")


def sizes(quick: bool) -> dict:
    if quick:
        return dict(T=8.0, reps=2, omegas=np.arange(2.0, 8.01, 1.5), window_s=2.0, store_every=10,
                    windows=(1.0, 2.0))
    return dict(T=300.0, reps=5, omegas=np.round(np.arange(1.0, 10.001, 0.1), 3), window_s=None,
                store_every=10, windows=(1.0, 2.0, 5.0, 10.0, 20.0, 50.0))


def add_parser(sub) -> None:
    p = sub.add_parser(NAME, help="Table 1: %% increase on the three literature groups")
    common.add_common_arguments(p)
    p.add_argument("--window", type=float, default=common.DEFAULT_WINDOW_S,
                   help="T_w of the group synchronization index (s, default %(default)s)")
    p.add_argument("--jitter-std", type=float, default=None,
                   help="override every profile's per-step frequency std (rad/s)")
    p.set_defaults(run=run)


def run(args) -> int:
    avatars = common.resolve_avatars(args)
    out = run_study(args.out, avatars, quick=args.quick, seed=args.seed, window_s=args.window,
                    jitter_std=args.jitter_std, progress=not args.no_progress)
    print((out.out / "summary.md").read_text())
    return 0


def _row_metrics(cr, idx=None):
    """Mean over repetitions of each metric (variant ``idx`` for a sweep)."""
    sel = (lambda a: a[idx]) if idx is not None else (lambda a: a[0])
    d = {"r_net": float(sel(cr.r_net).mean()), "r_tot": float(sel(cr.r_tot).mean()),
         "r_net_std": float(sel(cr.r_net).std(ddof=1)) if cr.r_net.shape[1] > 1 else 0.0}
    if cr.rho_net is not None:
        d["rho_net"] = float(sel(cr.rho_net).mean())
        d["rho_tot"] = float(sel(cr.rho_tot).mean())
    return d


def run_study(out, avatars, quick=False, seed=20240613, window_s=common.DEFAULT_WINDOW_S,
              jitter_std=None, progress=True, groups=LITERATURE_GROUPS) -> common.StudyOutput:
    t0 = time.perf_counter()
    out = common.out_dir(out)
    sz = sizes(quick)
    window = sz["window_s"] or window_s
    rows, results = [], {}
    for gi, g in enumerate(groups):
        prof = load_profile(g)
        conds = ca_conditions(avatars) + ca_conditions([common.naive_avatar()]) + [
            fixed_condition(sz["omegas"])]
        run = run_group(prof, conds, sz["reps"], sz["T"], seed + 1000 * gi, jitter_std=jitter_std,
                        store_every=sz["store_every"], window_s=window, desc=g, progress=progress)
        base = _row_metrics(run.baseline)
        base["rho_tot"] = base["rho_net"]
        res = {"none": base}
        for a in avatars + [common.naive_avatar()]:
            res[a.label] = _row_metrics(run.conditions[a.label])
        i, w = best_fixed(run.conditions["fixed"])
        bf = _row_metrics(run.conditions["fixed"], i)
        rn, rt = fixed_rho(run, "fixed", i, window)
        bf.update(rho_net=float(rn.mean()), rho_tot=float(rt.mean()), omega=w)
        res["best fixed"] = bf
        sweep = run.conditions["fixed"].r_net.mean(axis=1)
        # sensitivity of the rho gains to the window T_w (same stored phases)
        series = {"none": (run.baseline.theta[:, 0], False), "best fixed": (run.conditions["fixed"].theta[:, i], True)}
        series.update({lab: (run.conditions[lab].theta[:, 0], True) for lab in [a.label for a in avatars] + ["naive"]})
        sens = {}
        for tw in sz["windows"]:
            rb = rho_of(series["none"][0], run.store_dt, tw, False)
            sens[tw] = {"none": {"rho_net": rb[0], "rho_tot": rb[1]}}
            for lab, (th, av) in series.items():
                if lab != "none":
                    rr = rho_of(th, run.store_dt, tw, av)
                    sens[tw][lab] = {"rho_net": rr[0], "rho_tot": rr[1], "pct_rho_net": pct(rr[0], rb[0]),
                                     "pct_rho_tot": pct(rr[1], rb[1])}
        results[g] = {"conditions": res, "best_fixed_omega": w,
                      "sweep": {"omega": sz["omegas"], "r_net": sweep}, "rho_window_sensitivity": sens,
                      "jitter_std": prof.frequency_jitter_std if jitter_std is None else jitter_std}
        for label, m in res.items():
            row = {"group": g, "condition": label, **{k: m.get(k) for k in METRICS},
                   "r_net_std": m.get("r_net_std")}
            if label != "none":
                for k in METRICS:
                    row[f"pct_{k}"] = pct(m[k], base[k])
            if label == "best fixed":
                row["omega"] = w
            rows.append(row)
    common.write_csv(out / "table1.csv", rows)
    settings = {"T (s)": sz["T"], "repetitions": sz["reps"], "dt (s)": common.DT,
                "T_w (s)": window, "phase sampling for rho (s)": common.DT * sz["store_every"],
                "fixed sweep (rad/s)": f"{sz['omegas'][0]:.1f} .. {sz['omegas'][-1]:.1f}, "
                                       f"{len(sz['omegas'])} values",
                "seed": seed, "quick": quick,
                "avatars": {a.label: a.source for a in avatars}}
    common.write_json(out / "table1.json", {"settings": settings, "groups": results,
                                             "paper_table1": PAPER_TABLE1,
                                             "reference_r_net": REFERENCE_R_NET})
    _figure(out, results, [a.label for a in avatars])
    md = _summary(results, [a.label for a in avatars], settings)
    (out / "summary.md").write_text(md)
    primary = avatars[0].label
    summ = {g: {"pct_r_net_" + primary: pct(results[g]["conditions"][primary]["r_net"],
                                            results[g]["conditions"]["none"]["r_net"]),
                "paper_pct_r_net": PAPER_TABLE1[g]["r_net"]} for g in results}
    return common.StudyOutput(NAME, out, summ, time.perf_counter() - t0)


def _summary(results, ca_labels, settings) -> str:
    primary = ca_labels[0]
    lines = [f"# Table 1 — literature groups ({primary})", "",
             "Percent increase over the same group without avatar (common random numbers: "
             "repetition r of every condition sees the same frequency noise).", "",
             common.settings_block({k: v for k, v in settings.items() if k != "avatars"}),
             "- avatars: " + "; ".join(f"{k} = {v}" for k, v in settings["avatars"].items()), ""]
    for g, r in results.items():
        c = r["conditions"]
        base = c["none"]
        lines += [f"## {g} (sigma = {r['jitter_std']} rad/s)", ""]
        hdr = ["metric", "paper CA", f"ours {primary}", "difference"] + \
              [f"ours {lab}" for lab in ca_labels[1:]] + ["naive", f"best fixed (ω={r['best_fixed_omega']:.1f})"]
        body = []
        for k in METRICS:
            ours = pct(c[primary][k], base[k])
            body.append([f"⟨{k}⟩ % increase", fmt_pct(PAPER_TABLE1[g][k]), fmt_pct(ours),
                         f"{ours - PAPER_TABLE1[g][k]:+.1f} pts"]
                        + [fmt_pct(pct(c[lab][k], base[k])) for lab in ca_labels[1:]]
                        + [fmt_pct(pct(c["naive"][k], base[k])), fmt_pct(pct(c["best fixed"][k], base[k]))])
        lines += [md_table(hdr, body), ""]
        sens = r["rho_window_sensitivity"]
        lines += [f"Sensitivity of the ρ gains to T_w ({primary}; paper: ρ_net {fmt_pct(PAPER_TABLE1[g]['rho_net'])}, "
                  f"ρ_tot {fmt_pct(PAPER_TABLE1[g]['rho_tot'])}):", "",
                  md_table(["T_w (s)", "⟨ρ_net⟩ none", f"⟨ρ_net⟩ {primary}", "% ρ_net", "% ρ_tot",
                            "% ρ_net naive", "% ρ_net best fixed"],
                           [[f"{tw:g}", s["none"]["rho_net"], s[primary]["rho_net"], fmt_pct(s[primary]["pct_rho_net"]),
                             fmt_pct(s[primary]["pct_rho_tot"]), fmt_pct(s["naive"]["pct_rho_net"]),
                             fmt_pct(s["best fixed"]["pct_rho_net"])] for tw, s in sens.items()]), ""]
        y = REFERENCE_R_NET[g]
        hdr2 = ["⟨r_net⟩", "none"] + ca_labels + ["naive", "best fixed"]
        lines += [md_table(hdr2, [["ours"] + [base["r_net"]] + [c[lab]["r_net"] for lab in ca_labels]
                                  + [c["naive"]["r_net"], c["best fixed"]["r_net"]],
                                  ["reference (paper's CA, naive, best fixed)", None, y["paper CA"]] + [None] * (len(ca_labels) - 1)
                                  + [y["naive"], y["best fixed"]]]), ""]
    return "\n".join(lines) + "\n"


def _figure(out, results, ca_labels) -> None:
    plt = common.figure()
    fig, axes = plt.subplots(1, len(results), figsize=(4.2 * len(results), 3.4), squeeze=False)
    labels = ["paper CA"] + ca_labels + ["naive", "best fixed"]
    for ax, (g, r) in zip(axes[0], results.items()):
        c, base = r["conditions"], r["conditions"]["none"]
        x = np.arange(len(METRICS))
        wdt = 0.8 / len(labels)
        for j, lab in enumerate(labels):
            vals = [PAPER_TABLE1[g][k] if lab == "paper CA" else pct(c[lab][k], base[k]) for k in METRICS]
            ax.bar(x + (j - (len(labels) - 1) / 2) * wdt, vals, wdt, label=lab,
                   color="k" if lab == "paper CA" else None, alpha=0.8)
        ax.set_xticks(x, ["r_net", "r_tot", "ρ_net", "ρ_tot"])
        ax.set_title(g, fontsize=9)
        ax.axhline(0, color="gray", lw=0.5)
        ax.set_ylabel("% increase over no avatar")
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    common.save_figure(fig, out / "table1.png")
