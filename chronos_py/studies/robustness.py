"""``chronos-sim robustness``: the paper's Fig. "robustness" — <r_net> over coupling c x spread.

    chronos-sim robustness --quick --out results/robustness

Five humans in a ring, omega_i drawn once per simulation from U[4 - d, 4 + d] (constant in time),
theta(0) = pi/2, T = 100 s, dt = 0.01 s, 15 simulations per pixel; without avatar and with the CA
connected to all (bidirectional, omega_a(0) = 0, theta_a(0) = pi/2). The paper does not give its
coupling normalization nor its axes' ranges: here every edge (the avatar's included) carries the
gain c (normalization ``none``, eq. (1), as in the CA's training with c = 1.25), c and d on
evenly spaced grids (default c = 0.05 .. 1.0, d = 0.1 .. 2.0 rad/s, 20 x 20). Simulation j
of a pixel uses the same frequencies with and without the avatar. All pixels x repetitions run
in one batch.
"""

from __future__ import annotations

import time

import numpy as np

from chronos_py.core.graphs import with_avatar
from chronos_py.core.kuramoto import GaussianFrequencies, coupling_matrix
from chronos_py.core.simulation import simulate_group
from chronos_py.profiles import load_profile

from . import common
from .common import md_table

NAME = "robustness"
PROFILE = "ring5_uniform_4pm0.6"
THRESHOLD = 0.9


def sizes(quick: bool) -> dict:
    if quick:
        return dict(n_c=4, n_d=4, reps=2, T=5.0)
    return dict(n_c=20, n_d=20, reps=15, T=100.0)


def _range(text: str) -> tuple[float, float]:
    try:
        lo, hi = (float(x) for x in text.split(":"))
    except ValueError:
        raise ValueError(f"range must be LOW:HIGH, got {text!r}") from None
    if not 0 <= lo < hi:
        raise ValueError(f"range needs 0 <= LOW < HIGH, got {text!r}")
    return lo, hi


def add_parser(sub) -> None:
    p = sub.add_parser(NAME, help="Fig. robustness: <r_net> over coupling x frequency spread")
    common.add_common_arguments(p)
    p.add_argument("--c-range", default="0.05:1.0", help="coupling grid LOW:HIGH (rad/s)")
    p.add_argument("--spread-range", default="0.1:2.0", help="delta_omega grid LOW:HIGH (rad/s)")
    p.add_argument("--grid", type=int, default=None, help="pixels per axis (default 20; quick 4)")
    p.set_defaults(run=run)


def run(args) -> int:
    avatars = common.resolve_avatars(args, compare=args.compare_policy is not None)
    out = run_study(args.out, avatars, quick=args.quick, seed=args.seed,
                    c_range=_range(args.c_range), d_range=_range(args.spread_range),
                    grid=args.grid, progress=not args.no_progress)
    print((out.out / "summary.md").read_text())
    return 0


def run_study(out, avatars, quick=False, seed=20240613, c_range=(0.05, 1.0), d_range=(0.1, 2.0),
              grid=None, progress=True) -> common.StudyOutput:
    t0 = time.perf_counter()
    out = common.out_dir(out)
    sz = sizes(quick)
    if grid:
        sz["n_c"] = sz["n_d"] = int(grid)
    prof = load_profile(PROFILE)
    n = prof.n_humans
    cs = np.linspace(*c_range, sz["n_c"])
    ds = np.linspace(*d_range, sz["n_d"])
    reps, T = sz["reps"], sz["T"]
    n_steps = int(round(T / common.DT))
    # rows: (i_d, i_c, rep) flattened
    C = np.repeat(np.tile(cs, len(ds)), reps)
    D = np.repeat(np.repeat(ds, len(cs)), reps)
    B = len(C)
    rng = np.random.default_rng(seed)
    means = 4.0 + D[:, None] * rng.uniform(-1.0, 1.0, size=(B, n))
    A = prof.adjacency()
    K0 = C[:, None, None] * A[None]
    Ka = C[:, None, None] * with_avatar(A)[None]
    theta0 = prof.initial_theta(rng, B)
    maps = {}
    bar = common.progress_bar(n_steps, "robustness none", progress)
    try:
        r0 = simulate_group(K0, theta0, _Progress(GaussianFrequencies(means), bar), n_steps, common.DT)
    finally:
        bar.close()
    maps["none"] = r0.mean_r_net.reshape(len(ds), len(cs), reps)
    observes = np.r_[np.ones(n, bool), False]
    th0a = np.concatenate([theta0, np.full((B, 1), np.pi / 2)], axis=1)
    for av in avatars:
        bar = common.progress_bar(n_steps, f"robustness {av.label} (B={B})", progress)
        try:
            ra = simulate_group(Ka, th0a, _Progress(GaussianFrequencies(means), bar), n_steps,
                                common.DT, av.make(), avatar_observes=observes)
        finally:
            bar.close()
        maps[av.label] = ra.mean_r_net.reshape(len(ds), len(cs), reps)
    area = {k: float((m.mean(axis=2) >= THRESHOLD).mean()) for k, m in maps.items()}
    rows = []
    for i, d in enumerate(ds):
        for j, c in enumerate(cs):
            row = {"delta_omega": d, "c": c}
            for k, m in maps.items():
                row[f"r_net_{k}"] = float(m[i, j].mean())
                row[f"r_net_std_{k}"] = float(m[i, j].std(ddof=1)) if reps > 1 else 0.0
            rows.append(row)
    common.write_csv(out / "robustness.csv", rows)
    settings = {"group": f"{n} humans, ring ({PROFILE})", "T (s)": T, "dt (s)": common.DT,
                "simulations per pixel": reps, "grid (c x delta_omega)": f"{len(cs)} x {len(ds)}",
                "c range (rad/s)": f"{cs[0]:.2f} .. {cs[-1]:.2f}",
                "delta_omega range (rad/s)": f"{ds[0]:.2f} .. {ds[-1]:.2f}",
                "coupling": "c on every edge, the avatar's too (normalization none)",
                "natural frequencies": "U[4 - d, 4 + d], constant; same draws with and without avatar",
                "theta(0)": "pi/2 (avatar too), omega_a(0) = 0", "seed": seed, "quick": quick,
                "avatars": {a.label: a.source for a in avatars}}
    common.write_json(out / "robustness.json", {"settings": settings, "c": cs, "delta_omega": ds,
                                                 "mean_r_net": {k: m.mean(axis=2) for k, m in maps.items()},
                                                 "area_fraction_ge_0.9": area})
    _figure(out, cs, ds, maps)
    md = [f"# Robustness (Fig. robustness)", "", common.settings_block(
        {k: v for k, v in settings.items() if k != "avatars"}),
          "- avatars: " + "; ".join(f"{k} = {v}" for k, v in settings["avatars"].items()), "",
          "Fraction of the (c, delta_omega) grid with <r_net> >= 0.9 (the paper's yellow area):", "",
          md_table(["condition", "paper", "ours", "difference"],
                   [["no avatar", "not given (figure only)", f"{area['none']:.3f}", "—"]]
                   + [[f"CA {k}", "not given; 'a significant increase'", f"{area[k]:.3f}",
                       f"{area[k] - area['none']:+.3f} vs no avatar"] for k in maps if k != "none"]),
          "", "![robustness](robustness.png)", ""]
    (out / "summary.md").write_text("\n".join(md))
    summ = {"area_none": area["none"], **{f"area_{k}": v for k, v in area.items() if k != "none"}}
    return common.StudyOutput(NAME, out, summ, time.perf_counter() - t0)


class _Progress:
    """A frequency source that also advances a progress bar every 100 steps."""

    def __init__(self, src, bar):
        self.src, self.bar = src, bar

    def __call__(self, k):
        if k % 100 == 0:
            self.bar.update(100)
        return self.src(k)


def _figure(out, cs, ds, maps) -> None:
    plt = common.figure()
    keys = list(maps)
    fig, axes = plt.subplots(1, len(keys), figsize=(3.6 * len(keys) + 0.8, 3.3), squeeze=False,
                             layout="constrained")
    ext = [cs[0], cs[-1], ds[0], ds[-1]]
    for ax, k in zip(axes[0], keys):
        m = maps[k].mean(axis=2)
        im = ax.imshow(m, origin="lower", extent=ext, aspect="auto", vmin=0, vmax=1, cmap="viridis")
        if len(cs) > 1 and len(ds) > 1:
            ax.contour(cs, ds, m, levels=[THRESHOLD], colors="w", linewidths=1)
        ax.set_title("no avatar" if k == "none" else f"CA: {k}", fontsize=9)
        ax.set_xlabel("c (rad/s)")
        ax.set_ylabel("δω (rad/s)")
    fig.colorbar(im, ax=axes[0].tolist(), label="⟨r_net⟩", shrink=0.9)
    common.save_figure(fig, out / "robustness.png")
