"""The analysis figures, each as PNG (>= 1200 px wide) and SVG, written by ``chronos-analyze --out``.

* ``conditions``: the paper's order parameter per condition, every trial of the recorded session
  a point, the model replications beside them, boxes of both, n stated;
* ``r_of_t``: r_net(t) and r_tot(t) of every trial (the recorded phases);
* ``solo_frequencies``: each participant's natural frequency per Solo trial and their mean;
* ``questionnaire``: how often the avatar was picked out, per condition, against chance
  (1 / the number of options shown).

Inputs: the groups of :func:`chronos_py.analysis.report.analyse_session` and, for the time series
and per-trial frequencies, the :class:`~chronos_py.analysis.session.SessionData` they came from.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np

DPI = 150
WIDTH_IN = 10.0  # 1500 px at DPI
REC_COLOR, SYN_COLOR, NET_COLOR, TOT_COLOR = "#1b6ca8", "#d9822b", "#1b6ca8", "#b03a2e"

R_CAPTION = ("⟨r⟩: time average over a trial of the order parameter r(t) = |(1/N) Σ_k exp(iθ_k(t))|, "
             "θ_k the phases of the N nodes; ⟨r_net⟩ over the network's humans (the participant an "
             "avatar replaces excluded), ⟨r_tot⟩ over humans and avatar. The paper's metric: ⟨r_net⟩ "
             "where an avatar is added (CA, NA), ⟨r_tot⟩ otherwise (P, CA-RC, CA-RF).")


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def recorded_label(group: dict) -> str:
    """What the recorded series is: a session of people, or of synthetic humans."""
    devices = set(group.get("input_devices") or [])
    if devices and devices <= {"synthetic"}:
        return "recorded session, synthetic humans"
    if "synthetic" in devices:
        return "recorded session, people and synthetic humans"
    return "recorded session"


def _save(fig, out: Path, name: str) -> list[str]:
    import matplotlib

    png, svg = out / f"{name}.png", out / f"{name}.svg"
    fig.savefig(png, dpi=DPI)
    with matplotlib.rc_context({"svg.fonttype": "none"}):  # text stays text: editable, searchable
        fig.savefig(svg)
    _plt().close(fig)
    return [str(png), str(svg)]


def _layout(fig, top_in: float, bottom_in: float) -> None:
    """tight_layout leaving ``top_in`` inches above the axes (titles, legends) and ``bottom_in``
    below them (the caption)."""
    h = fig.get_size_inches()[1]
    fig.tight_layout(rect=(0, bottom_in / h, 1, 1 - top_in / h))


def _caption(fig, text: str, y: float = 0.01) -> None:
    import textwrap

    fig.text(0.01, y, "\n".join(textwrap.wrap(text, 170)), fontsize=7.5, va="bottom", ha="left",
             color="#333333")


def _finite(xs) -> list[float]:
    return [float(x) for x in xs if x is not None and math.isfinite(float(x))]


def conditions_figure(groups: Sequence[dict], out: Path) -> list[str]:
    plt = _plt()
    n = max(1, len(groups))
    fig, axes = plt.subplots(n, 1, figsize=(WIDTH_IN, 4.2 * n + 0.5), squeeze=False)
    rng = np.random.default_rng(0)  # horizontal jitter of the points only
    for ax, g in zip(axes[:, 0], groups):
        conds = list(g["conditions"])
        reps = g.get("replications_per_trial") or 0
        cp = g.get("coupling", {})
        syn_label = (f"model replication (Kuramoto, fitted c = {cp['c']:.2f}, {reps} per trial)"
                     if reps and cp.get("c") is not None else "model replication")
        labels = []
        for k, c in enumerate(conds):
            e = g["conditions"][c]
            real, syn = _finite(e["real"]), _finite(e["synthetic"])
            for vals, off, color, hollow in ((real, -0.17, REC_COLOR, False),
                                             (syn, 0.17, SYN_COLOR, True)):
                if not vals:
                    continue
                ax.boxplot([vals], positions=[k + off], widths=0.26, showfliers=False,
                           medianprops={"color": color}, boxprops={"color": color},
                           whiskerprops={"color": color}, capprops={"color": color})
                x = k + off + rng.uniform(-0.07, 0.07, len(vals))
                ax.scatter(x, vals, s=22 if not hollow else 14, zorder=3,
                           facecolors="none" if hollow else color, edgecolors=color, linewidths=1)
            w = e.get("wilcoxon_vs_P")
            if w:
                txt = (f"p = {w['pvalue']:.2g}" if w.get("informative", True)
                       else f"p = {w['pvalue']:.2g}\n(n = {w['n']}: uninformative)")
                ax.text(k, 1.02, f"Wilcoxon vs P\n{txt}", ha="center", va="bottom", fontsize=7)
            sym = "⟨r_net⟩" if e["metric"] == "r_net" else "⟨r_tot⟩"
            labels.append(f"{c}\n{sym}\nn = {len(real)} trial{'s' if len(real) != 1 else ''}"
                          + (f"\n{len(syn)} replications" if syn else ""))
        ax.set_xticks(range(len(conds)), labels, fontsize=8)
        ax.set_xlim(-0.6, len(conds) - 0.4)
        ax.set_ylim(0, 1.18 if any(g["conditions"][c].get("wilcoxon_vs_P") for c in conds) else 1.02)
        ax.set_yticks(np.linspace(0, 1, 6))
        ax.set_ylabel("order parameter ⟨r⟩\n(the paper's metric, see the x labels)", fontsize=9)
        ax.set_title(f"group {g['group']}: the paper's order parameter per condition", fontsize=10)
        ax.grid(axis="y", alpha=0.3)
        ax.scatter([], [], color=REC_COLOR, s=22, label=f"{recorded_label(g)} — one point per trial")
        ax.scatter([], [], facecolors="none", edgecolors=SYN_COLOR, s=14,
                   label=f"{syn_label} — one point per replication")
        ax.legend(fontsize=8, loc="lower left", framealpha=0.9)
    _layout(fig, 0.0, 0.5)
    _caption(fig, R_CAPTION + " Boxes: median and quartiles, whiskers to the extremes.")
    return _save(fig, out, "conditions")


def r_of_t_figure(groups: Sequence[dict], sessions: Sequence, out: Path) -> list[str]:
    from .metrics import order_series

    plt = _plt()
    panels = [(g, tr) for g, s in zip(groups, sessions) for tr in s.trials]
    if not panels:
        return []
    ncol = min(6, len(panels))
    nrow = math.ceil(len(panels) / ncol)
    width_in, height_in = (WIDTH_IN if ncol < 6 else 12.0), 1.9 * nrow + 0.95
    fig, axes = plt.subplots(nrow, ncol, figsize=(width_in, height_in), squeeze=False)
    # fixed margins (inches) instead of tight_layout: the panels are a regular grid, and measuring
    # every tick label of every panel is most of this figure's drawing time
    left, right, top, bottom, col_gap, row_gap = 0.62, 0.12, 0.82, 0.7, 0.16, 0.5
    panel_w = (width_in - left - right - (ncol - 1) * col_gap) / ncol
    panel_h = (height_in - top - bottom - (nrow - 1) * row_gap) / nrow
    fig.subplots_adjust(left=left / width_in, right=1 - right / width_in, top=1 - top / height_in,
                        bottom=bottom / height_in, wspace=col_gap / panel_w, hspace=row_gap / panel_h)
    for ax in axes.flat[len(panels):]:
        ax.axis("off")
    multi = len(groups) > 1
    max_points = int(2 * DPI * width_in / ncol)  # two per pixel column of a panel
    for i, (ax, (g, tr)) in enumerate(zip(axes.flat, panels)):
        r_net, r_tot = order_series(tr.theta, tr.has_avatar)
        t = np.arange(len(r_net)) * tr.dt
        ax.plot(*_envelope(t, r_net, max_points), color=NET_COLOR, lw=0.9)
        if tr.has_avatar:
            ax.plot(*_envelope(t, r_tot, max_points), color=TOT_COLOR, lw=0.9)
        cond = tr.condition or "?"
        ax.set_title((f"{g['group']} · " if multi else "") + f"trial {tr.index} · {cond}"
                     + ("" if tr.complete else " (unfinished)"), fontsize=8)
        ax.set_ylim(0, 1.02)
        ax.set_yticks((0.0, 0.5, 1.0), ("0", "0.5", "1") if i % ncol == 0 else ())
        ax.xaxis.set_major_locator(_plt_ticker().MaxNLocator(4))
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    for ax in axes[:, 0]:
        ax.set_ylabel("r(t)", fontsize=8)
    for ax in axes[-1, :]:
        ax.set_xlabel("time in trial (s)", fontsize=8)
    h = [plt.Line2D([], [], color=NET_COLOR, label="r_net(t): the network's humans"),
         plt.Line2D([], [], color=TOT_COLOR, label="r_tot(t): humans and avatar (trials with an avatar)")]
    height = fig.get_size_inches()[1]
    fig.suptitle(f"Order parameter over time, every trial ({recorded_label(groups[0])}; the "
                 "server's Algorithm 1 phases)", fontsize=10, x=0.01, y=1 - 0.08 / height, ha="left",
                 va="top")
    fig.legend(handles=h, loc="upper left", bbox_to_anchor=(0.01, 1 - 0.34 / height), fontsize=8,
               ncol=2, frameon=False)
    _caption(fig, "r(t) = |(1/N) Σ_k exp(iθ_k(t))| at each 25 ms tick; a participant without a "
                  "sample for 0.5 s is left out at that tick, as on the server.")
    return _save(fig, out, "r_of_t")


def _plt_ticker():
    import matplotlib.ticker

    return matplotlib.ticker


def _envelope(t: np.ndarray, y: np.ndarray, max_points: int) -> tuple[np.ndarray, np.ndarray]:
    """``(t, y)`` with at most about ``max_points`` points: a series longer than that is cut into
    buckets, each kept as its minimum and maximum in time order, so the drawn line covers exactly
    the range the full series covers at every pixel column (no dip or peak is lost)."""
    n = len(y)
    if n <= max_points:
        return t, y
    buckets = max(1, max_points // 2)
    edges = np.linspace(0, n, buckets + 1).astype(int)
    keep = []
    for a, b in zip(edges[:-1], edges[1:]):
        seg = y[a:b]
        if not np.isfinite(seg).any():
            keep.append(a)  # a gap stays a gap
            continue
        lo, hi = a + int(np.nanargmin(seg)), a + int(np.nanargmax(seg))
        keep.extend(sorted({lo, hi}))
    idx = np.asarray(keep)
    return t[idx], y[idx]


def _solo_per_trial(session) -> dict[int, list[float]]:
    acc: dict[int, list[float]] = {}
    for tr in session.trials:
        if not tr.is_solo or len(tr.tick) < 2:
            continue
        un = np.unwrap(tr.theta, axis=0)
        span = (len(tr.tick) - 1) * tr.dt
        for k, p in enumerate(tr.humans):
            if np.isfinite(un[[0, -1], k]).all():
                acc.setdefault(p, []).append(float((un[-1, k] - un[0, k]) / span))
    return acc


def solo_figure(groups: Sequence[dict], sessions: Sequence | None, out: Path) -> list[str]:
    plt = _plt()
    if not any(g.get("solo_frequencies") for g in groups):
        return []
    n = len(groups)
    fig, axes = plt.subplots(1, n, figsize=(max(WIDTH_IN, 5.5 * n), 4.8), squeeze=False)
    for i, (ax, g) in enumerate(zip(axes[0], groups)):
        means = {int(k[1:]): v for k, v in g.get("solo_frequencies", {}).items() if v is not None}
        per = _solo_per_trial(sessions[i]) if sessions else {}
        pids = sorted(set(means) | set(per))
        for x, p in enumerate(pids):
            vals = per.get(p, [])
            if vals:
                ax.scatter(np.full(len(vals), x) + np.linspace(-0.12, 0.12, len(vals)), vals,
                           color=REC_COLOR, s=20, zorder=3)
            if p in means:
                ax.hlines(means[p], x - 0.3, x + 0.3, color="black", lw=2)
        ax.set_xticks(range(len(pids)), [f"p{p}\nn = {len(per.get(p, []))}" for p in pids], fontsize=8)
        ax.set_ylabel("natural frequency ω (rad/s)", fontsize=9)
        sec = ax.secondary_yaxis("right", functions=(lambda w: w / (2 * np.pi), lambda f: f * 2 * np.pi))
        sec.set_ylabel("Hz", fontsize=9)
        ax.set_title(f"group {g['group']}: Solo frequency per participant", fontsize=10)
        ax.grid(axis="y", alpha=0.3)
        ax.scatter([], [], color=REC_COLOR, s=20, label=f"one Solo trial ({recorded_label(g)})")
        ax.plot([], [], color="black", lw=2, label="mean over the Solo trials")
        ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, frameon=False)
    _layout(fig, 0.0, 0.45)
    _caption(fig, "ω of a Solo trial: the mean phase velocity (unwrapped recorded phase, end minus "
                  "start, over the trial's duration); n = Solo trials per participant. These are "
                  "the frequencies the replacement rule (CA-RC closest to, CA-RF farthest from the "
                  "group mean) and the model replications use.")
    return _save(fig, out, "solo_frequencies")


def _wilson(k: float, n: int, z: float = 1.96) -> tuple[float, float]:
    if n == 0:
        return float("nan"), float("nan")
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return c - h, c + h


def questionnaire_figure(groups: Sequence[dict], out: Path) -> list[str]:
    plt = _plt()
    if not any(g.get("questionnaire") for g in groups):
        return []
    n = len(groups)
    fig, axes = plt.subplots(1, n, figsize=(max(WIDTH_IN, 5.0 * n), 5.0), squeeze=False)
    for ax, g in zip(axes[0], groups):
        q = g.get("questionnaire", {})
        conds = [c for c in q if q[c].get("n")]
        for x, c in enumerate(conds):
            e = q[c]
            k, m = e["proportion"] * e["n"], e["n"]
            lo, hi = _wilson(k, m)
            ax.bar(x, 100 * e["proportion"], width=0.55, color=REC_COLOR, alpha=0.85)
            ax.errorbar(x, 100 * e["proportion"], yerr=[[100 * (e["proportion"] - lo)],
                                                        [100 * (hi - e["proportion"])]],
                        color="black", capsize=4, lw=1)
            ax.hlines(100 * e["chance"], x - 0.38, x + 0.38, color=SYN_COLOR, lw=2.2, ls="--")
            p = e.get("pvalue")
            ax.text(x, 103, f"{round(k)} of {m} correct" + (f"\np = {p:.2g}" if p is not None else ""),
                    ha="center", va="bottom", fontsize=7.5)
        ax.set_xticks(range(len(conds)), conds, fontsize=9)
        ax.set_xlim(-0.6, len(conds) - 0.4)
        ax.set_ylim(0, 122)
        ax.set_yticks(range(0, 101, 20))
        ax.set_ylabel("correct answers (%)", fontsize=9)
        ax.set_title(f"group {g['group']}: “which ball was the virtual player?”", fontsize=10)
        ax.grid(axis="y", alpha=0.3)
        ax.bar([], [], color=REC_COLOR, alpha=0.85, label=f"share correct — {recorded_label(g)}; error bar: 95 % CI (Wilson)")
        ax.plot([], [], color=SYN_COLOR, lw=2.2, ls="--", label="chance = 1 / number of options shown")
        ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=2, frameon=False)
    _layout(fig, 0.0, 0.45)
    _caption(fig, "Correct: the avatar's ball chosen when an avatar was shown, \"none\" when none "
                  "was (P). Chance: the mean over the answers of 1 / (balls shown + 1 for none). "
                  "p: one-sided z-test of the number correct against the recorded chance levels. "
                  "Unanswered prompts are left out.")
    return _save(fig, out, "questionnaire")


def make_figures(groups: Sequence[dict], out_dir: str | Path, sessions: Sequence | None = None
                 ) -> list[str]:
    """Write every figure (PNG and SVG); returns the paths written, PNG before SVG per figure."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if not groups:
        return []
    paths = conditions_figure(groups, out)
    if sessions:
        paths += r_of_t_figure(groups, sessions, out)
    paths += solo_figure(groups, sessions, out)
    paths += questionnaire_figure(groups, out)
    return paths
