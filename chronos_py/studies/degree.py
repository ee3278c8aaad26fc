"""``chronos-sim degree``: the paper's Fig. "box plot" — the avatar's node degree d_a, CA vs naive.

    chronos-sim degree --quick --out results/degree

Alderisio group 1 (ring of 7, per-edge gain 1.25/7, omega_i(k) ~ N(mean_i, sigma^2)),
theta(0) = pi/2, T = 100 s. For d_a = 1..7, every arrangement of the avatar's d_a edges
(C(7, d_a) sets of humans it is bidirectionally connected to), 5 simulations each, for the CA and
the naive avatar; all 127 x 5 x 2 simulations in one batch (one coupling matrix and observation
mask per row). One-tailed Welch t-tests of "CA > naive" per d_a; Delta lambda_2 = lambda_2(with
avatar) - lambda_2(without) (the caption's superscripts are swapped, docs/model.md §2).
"""

from __future__ import annotations

import time

import numpy as np

from chronos_py.core.controller import Capability, supports
from chronos_py.core.graphs import algebraic_connectivity, avatar_attachments, with_avatar
from chronos_py.core.simulation import simulate_group
from chronos_py.profiles import load_profile

from . import common
from .common import MultiController, SharedNoiseFrequencies, md_table

NAME = "degree"
PROFILE = "alderisio2017_group1"


class _FixedMask:
    """Wraps a controller with its own observation mask (for controllers without ``ROW_MASKS``);
    it declares ``COUPLING`` when the wrapped one does."""

    def __init__(self, inner, mask):
        self.inner, self.mask = inner, np.asarray(mask, bool)
        self.capabilities = inner.capabilities & {Capability.COUPLING}

    def bind_coupling(self, K):
        self.inner.bind_coupling(K)

    @property
    def omega_a(self):
        return self.inner.omega_a

    def reset(self, batch):
        self.inner.reset(batch)

    def step(self, theta, observed, dt):
        return self.inner.step(theta, self.mask, dt)


def sizes(quick: bool) -> dict:
    if quick:
        return dict(T=5.0, reps=2, degrees=(1, 6, 7))
    return dict(T=100.0, reps=5, degrees=tuple(range(1, 8)))


def add_parser(sub) -> None:
    p = sub.add_parser(NAME, help="Fig. box plot: avatar degree d_a, CA vs naive (group 1)")
    common.add_common_arguments(p)
    p.add_argument("--jitter-std", type=float, default=None, help="per-step frequency std (rad/s)")
    p.set_defaults(run=run)


def run(args) -> int:
    avatars = common.resolve_avatars(args, compare=args.compare_policy is not None)
    out = run_study(args.out, avatars, quick=args.quick, seed=args.seed,
                    jitter_std=args.jitter_std, progress=not args.no_progress)
    print((out.out / "summary.md").read_text())
    return 0


def _controller(av, masks):
    """One controller over rows with per-row masks (batched when the controller declares
    ``ROW_MASKS``)."""
    c = av.make()
    if supports(c, Capability.ROW_MASKS):
        return c
    parts = [(_FixedMask(av.make(), m), 1) for m in masks]
    return MultiController(parts)


def run_study(out, avatars, quick=False, seed=20240613, jitter_std=None,
              progress=True) -> common.StudyOutput:
    from scipy import stats

    t0 = time.perf_counter()
    out = common.out_dir(out)
    sz = sizes(quick)
    prof = load_profile(PROFILE)
    n, reps = prof.n_humans, sz["reps"]
    n_steps = int(round(sz["T"] / common.DT))
    std = prof.frequency_jitter_std if jitter_std is None else float(jitter_std)
    A = prof.adjacency()
    lam0 = algebraic_connectivity(A)
    arr = [(d, a) for d in sz["degrees"] for a in avatar_attachments(n, d)]
    # rows of one avatar kind: (arrangement, rep)
    K1 = np.stack([prof.coupling_matrix(avatar=True, attach=a) for _, a in arr])
    M1 = np.stack([np.r_[np.isin(np.arange(n), a), False] for _, a in arr])
    dlam = np.array([algebraic_connectivity(with_avatar(A, a)) - lam0 for _, a in arr])
    kinds = avatars + [common.naive_avatar()]
    K = np.tile(np.repeat(K1, reps, axis=0), (len(kinds), 1, 1))
    M = np.tile(np.repeat(M1, reps, axis=0), (len(kinds), 1))
    rep = np.tile(np.arange(reps), len(arr) * len(kinds))
    B = len(rep)
    per = len(arr) * reps
    means = prof.mean_frequencies(np.random.default_rng(seed), reps)
    ctrl = MultiController([(_controller(av, M[:per]), per) for av in kinds])
    theta0 = prof.initial_theta(np.random.default_rng(seed + 2), B, avatar=True)
    bar = common.progress_bar(n_steps, f"degree (B={B})", progress)
    try:
        res = simulate_group(K, theta0, SharedNoiseFrequencies(means[rep], std, rep, reps,
                                                               np.random.default_rng(seed + 1), bar),
                             n_steps, common.DT, ctrl, avatar_observes=M)
        r0 = simulate_group(prof.coupling_matrix(), prof.initial_theta(np.random.default_rng(seed + 2), reps),
                            SharedNoiseFrequencies(means, std, np.arange(reps), reps,
                                                   np.random.default_rng(seed + 1)), n_steps, common.DT)
    finally:
        bar.close()
    r = res.mean_r_net.reshape(len(kinds), len(arr), reps)
    none = float(r0.mean_r_net.mean())
    deg = np.array([d for d, _ in arr])
    rows, table = [], []
    primary = avatars[0].label
    for d in sz["degrees"]:
        sel = deg == d
        vals = {k.label: r[i][sel].ravel() for i, k in enumerate(kinds)}
        ca, na = vals[primary], vals["naive"]
        p = float(stats.ttest_ind(ca, na, equal_var=False, alternative="greater").pvalue) \
            if len(ca) > 1 and np.std(np.r_[ca, na]) > 0 else float("nan")
        row = {"d_a": d, "arrangements": int(sel.sum()), "n_per_condition": len(ca),
               "delta_lambda2_mean": float(dlam[sel].mean()), "delta_lambda2_min": float(dlam[sel].min()),
               "delta_lambda2_max": float(dlam[sel].max()), "p_ca_gt_naive": p}
        for k, v in vals.items():
            row[f"r_net_mean_{k}"] = float(v.mean())
            row[f"r_net_median_{k}"] = float(np.median(v))
        rows.append(row)
        paper = "CA > NA (p < 0.05)" if d <= 5 else "comparable"
        ours = ("CA > NA" if p < 0.05 else ("not significant")) if np.isfinite(p) else "—"
        table.append([d, int(sel.sum()), float(ca.mean()), float(na.mean()), float(dlam[sel].mean()),
                      f"{p:.3g}" if np.isfinite(p) else "—", paper, ours])
    common.write_csv(out / "degree.csv", rows)
    common.write_csv(out / "degree_runs.csv", [
        {"kind": k.label, "d_a": int(d), "attach": " ".join(map(str, a)), "rep": j, "r_net": float(r[i, m, j])}
        for i, k in enumerate(kinds) for m, (d, a) in enumerate(arr) for j in range(reps)])
    settings = {"group": PROFILE, "T (s)": sz["T"], "dt (s)": common.DT, "simulations per arrangement": reps,
                "d_a": list(sz["degrees"]), "sigma (rad/s)": std,
                "avatar": "bidirectional on its d_a edges, each with per-edge gain 1.25/7",
                "test": "one-tailed Welch t-test, H1: mean CA > mean naive, over all arrangements x runs",
                "no-avatar <r_net>": f"{none:.3f}", "seed": seed, "quick": quick,
                "avatars": {a.label: a.source for a in avatars}}
    common.write_json(out / "degree.json", {"settings": settings, "per_degree": rows,
                                             "lambda2_without": lam0, "no_avatar_r_net": none})
    _figure(out, sz["degrees"], deg, r, kinds, dlam, none, rows, primary)
    md = ["# Node degree (Fig. box plot)", "",
          common.settings_block({k: v for k, v in settings.items() if k != "avatars"}),
          "- avatars: " + "; ".join(f"{k} = {v}" for k, v in settings["avatars"].items()), "",
          md_table(["d_a", "arrangements", f"<r_net> {primary}", "<r_net> naive", "Δλ2", "p (CA > NA)",
                    "paper", "ours"], table),
          "", "![degree](degree.png)", ""]
    (out / "summary.md").write_text("\n".join(md))
    summ = {"p_values": {row["d_a"]: row["p_ca_gt_naive"] for row in rows}}
    return common.StudyOutput(NAME, out, summ, time.perf_counter() - t0)


def _figure(out, degrees, deg, r, kinds, dlam, none, rows, primary) -> None:
    plt = common.figure()
    fig, ax = plt.subplots(figsize=(8, 3.8))
    ia = [i for i, k in enumerate(kinds) if k.label in (primary, "naive")]
    w = 0.35
    for j, i in enumerate(ia):
        data = [r[i][deg == d].ravel() for d in degrees]
        pos = np.arange(len(degrees)) + (j - 0.5) * w
        bp = ax.boxplot(data, positions=pos, widths=w * 0.9, patch_artist=True, showfliers=False)
        for b in bp["boxes"]:
            b.set_facecolor("C3" if kinds[i].label == primary else "C0")
            b.set_alpha(0.6)
        ax.plot([], [], "s", color="C3" if kinds[i].label == primary else "C0", label=kinds[i].label)
    ax.axhline(none, color="gray", lw=0.8, label="no avatar")
    top = float(np.nanmax(r)) + 0.01
    for k, row in enumerate(rows):
        p = row["p_ca_gt_naive"]
        ax.text(k, top, f"{p:.2g}" if np.isfinite(p) else "—", ha="center", fontsize=7)
    ax.set_ylim(top=top + 0.03 * max(top - float(np.nanmin(r)), 0.05))
    ax.set_xticks(np.arange(len(degrees)), [str(d) for d in degrees])
    ax.set_xlabel("d_a (avatar's degree)")
    ax.set_ylabel("⟨r_net⟩")
    ax2 = ax.twinx()
    ax2.plot(np.arange(len(degrees)), [row["delta_lambda2_mean"] for row in rows], "-o", color="C2", ms=3)
    ax2.set_ylabel("Δλ2 (mean over arrangements)", color="C2")
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    common.save_figure(fig, out / "degree.png")
