"""Whole-session analysis: numbers (JSON-able dict), markdown report and figures.

:func:`analyse_session` computes, for one recorded session (= one group of the paper):
per-trial metrics from three phase sources, the Solo frequencies, the coupling estimate, synthetic
replications of every non-Solo trial, per-condition summaries with the paper's metric, one-sided
exact Wilcoxon tests of each condition against P, one-way ANOVA synthetic vs real per condition
(Bonferroni over the conditions tested), and z-tests of the questionnaire answers per condition.
:func:`render_markdown` and :func:`make_figures` turn a list of those (one per group) into the
report.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import replace
from pathlib import Path
from typing import Sequence

import numpy as np

from chronos_py.core.kuramoto import coupling_matrix

from .coupling import (CouplingSegment, estimate_coupling, estimate_coupling_and_lag,
                       jitter_from_cycles)
from .metrics import (DEFAULT_WINDOW_S, SOURCES, online_means, paper_metric, trial_metrics,
                      trial_phases)
from .replication import replicate_trial
from .session import SessionData, TrialData
from .stats import one_way_anova, wilcoxon_signed_rank, z_test_answers

BASELINE = "P"
CONDITION_ORDER = ("P", "CA", "NA", "CA-RC", "CA-RF")
RHO_OF = {"r_net": "rho_net", "r_tot": "rho_tot"}
#: ``coupling_source="auto"``: Hilbert phases (trimmed 1 s at each end) when the median trial lasts
#: at least this long, else the recorded Algorithm-1 phases (the Hilbert phase of a few cycles is
#: dominated by its edge effects; measured on simulated sessions, see docs/analysis.md).
AUTO_HILBERT_MIN_S = 15.0
#: Per-step frequency jitter (rad/s) of the replications when the Solo trials are too short to
#: measure it (the participant profiles' default ``frequency_jitter_std``).
DEFAULT_JITTER = 0.3
#: ``coupling_lag="auto"`` scans perception lags 0 .. MAX_LAG_S (one tick apart), keeps the best fit.
MAX_LAG_S = 0.3
#: Fewer non-zero paired differences than this and the exact one-sided Wilcoxon test cannot give
#: p < 0.05 (its smallest p is 0.5^n): its p is shown marked as uninformative.
MIN_WILCOXON_N = 5



def _nanmean(values) -> float:
    """Mean ignoring NaN (e.g. rho of a trial shorter than T_w); NaN when nothing is left."""
    v = np.asarray(values, dtype=float)
    return float(np.nanmean(v)) if np.isfinite(v).any() else float("nan")

def _clean(x):
    """JSON-safe: NaN/inf -> None, numpy -> python."""
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(float(x)) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.ndarray):
        return _clean(x.tolist())
    return x


def coupling_segments(session: SessionData, source: str = "hilbert", trim_s: float = 1.0,
                      normalization: str = "none") -> list[CouplingSegment]:
    """One :class:`CouplingSegment` per trial (humans fitted; the avatar as a neighbour only).

    ``trim_s`` drops that much from each end of a trial when the source is the Hilbert phase
    (its edge effects), if the trial is long enough to keep 4 trim lengths.
    """
    segs = []
    for tr in session.trials:
        th = trial_phases(tr, source)
        k = int(round(trim_s / tr.dt)) if source == "hilbert" else 0
        if k and th.shape[0] >= 4 * k:
            th = th[k:-k]
        G = coupling_matrix(tr.adjacency, 1.0, normalization, group_size=tr.n_humans)
        fit = np.array([True] * tr.n_humans + [False] * int(tr.has_avatar))
        # a participant out for a while (NaN) splits the trial into contiguous stretches
        ok = np.all(np.isfinite(th), axis=1)
        edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(int), [0]])))
        for a, b in zip(edges[::2], edges[1::2]):
            if b - a >= 3:
                segs.append(CouplingSegment(th[a:b], G, tr.nodes, fit, tr.dt,
                                            label=f"trial {tr.index} [{a}:{b}]"))
    return segs


def _order_conditions(names) -> list[str]:
    names = [n for n in dict.fromkeys(names) if n is not None]
    known = [c for c in CONDITION_ORDER if c in names]
    return known + sorted(n for n in names if n not in CONDITION_ORDER)


def analyse_session(session: SessionData, *, window_s: float = DEFAULT_WINDOW_S,
                    n_replications: int = 5, seed: int = 0, sim_dt: float = 0.01,
                    coupling_source: str = "auto", coupling_window_s: float = 0.5,
                    jitter_std: float | None = None, replicate: bool = True,
                    coupling_normalization: str = "none",
                    coupling_lag: float | str = "auto") -> dict:
    """All the numbers of one session (one group) as a JSON-able dict."""
    notes = list(session.notes)
    rng = np.random.default_rng(seed)
    all_trials = session.trials
    session = replace(session, trials=[t for t in session.trials if t.complete])
    trials_out = []
    per_trial: dict[int, dict] = {}
    for tr in all_trials:
        m = trial_metrics(tr, window_s)
        on_net, on_tot = online_means(tr)
        row = {"index": tr.index, "condition": tr.condition, "humans": tr.humans,
               "replaced": tr.replaced, "avatar": tr.avatar, "policy": tr.policy,
               "n_ticks": int(len(tr.tick)), "duration_s": tr.duration_s,
               "paper_metric": paper_metric(tr), "solo": tr.is_solo, "complete": tr.complete,
               "metrics": {s: m[s].to_dict() for s in SOURCES},
               "online": {"r_net": on_net, "r_tot": on_tot}}
        trials_out.append(row)
        per_trial[tr.index] = row
    solo = session.solo_frequencies()

    # coupling
    if coupling_source == "auto":
        durations = [tr.duration_s for tr in session.trials]
        coupling_source = "hilbert" if durations and np.median(durations) >= AUTO_HILBERT_MIN_S else "recorded"
    coupling: dict = {"source": coupling_source, "normalization": coupling_normalization}
    est = None
    try:
        segs = coupling_segments(session, coupling_source, normalization=coupling_normalization)
        # jitter windows: 1 s and 4 s, shrunk to fit short trials (D/8, D/2)
        d = float(np.median([tr.duration_s for tr in session.trials])) if session.trials else 8.0
        jw = (min(1.0, d / 8), min(4.0, d / 2))
        kw = dict(window_s=min(coupling_window_s, jw[0]), sim_dt=sim_dt, jitter_windows_s=jw)
        if coupling_lag == "auto":
            lags = [round(k * session.dt, 6) for k in range(int(round(MAX_LAG_S / session.dt)) + 1)]
            est, scan = estimate_coupling_and_lag(segs, lags, **kw)
            coupling["lag_scan"] = [{"lag_s": k, "c": c_, "residual_ms": r_} for k, (c_, r_) in scan.items()]
            coupling["c_without_lag"] = scan[lags[0]][0]
        else:
            est = estimate_coupling(segs, lag_s=float(coupling_lag), **kw)
        coupling.update(est.to_dict())
    except ValueError as exc:
        coupling["error"] = str(exc)
        notes.append(f"coupling not estimated: {exc}")

    # replications
    reps: dict[int, dict] = {}
    solo_signals = [(tr.x_raw[:, k], tr.dt) for tr in session.trials if tr.is_solo
                    for k in range(tr.n_humans)]
    jit_cycles, n_cycles = jitter_from_cycles(solo_signals, sim_dt)
    coupling["jitter_from_cycles"] = jit_cycles
    coupling["solo_cycles"] = n_cycles
    if jitter_std is not None:
        jit, how = float(jitter_std), "given"
    elif math.isfinite(jit_cycles):
        jit, how = jit_cycles, "Solo cycle durations"
    else:
        jit, how = DEFAULT_JITTER, "default (too few Solo cycles to estimate it)"
        notes.append(f"only {n_cycles} Solo cycles (< 10): replications use the default frequency "
                     f"jitter {DEFAULT_JITTER} rad/s (the participant profiles' default); give "
                     "--jitter to override. The coupling-fit residual estimate "
                     f"({_f(est.jitter_std if est else None)} rad/s) is reported but not used: it is "
                     "dominated by phase-estimation noise.")
    coupling["jitter_used"], coupling["jitter_method"] = jit, how
    if replicate and est is not None and est.identifiable and math.isfinite(est.c):
        for tr in session.trials:
            if tr.is_solo:
                continue
            try:
                r = replicate_trial(tr, est.c, solo, jit, rng, n_replications, sim_dt,
                                    normalization=coupling_normalization, window_s=window_s,
                                    lag_s=est.lag_s)
            except ValueError as exc:
                notes.append(f"trial {tr.index} not replicated: {exc}")
                continue
            notes.extend(r.notes)
            reps[tr.index] = {"controller": r.controller, "values": r.values}
            per_trial[tr.index]["synthetic"] = {"controller": r.controller,
                                                "mean": {k: _nanmean(v) for k, v in r.values.items()}}
    elif replicate:
        notes.append("no replications: the coupling could not be estimated")

    # per condition
    by_cond: OrderedDict[str, list[TrialData]] = OrderedDict()
    for tr in session.trials:
        if not tr.is_solo:
            by_cond.setdefault(tr.condition or "?", []).append(tr)
    conds = _order_conditions(by_cond)
    conditions: dict[str, dict] = {}
    for c in conds:
        trs = by_cond[c]
        metric = paper_metric(trs[0])
        rho = RHO_OF[metric]
        real = [per_trial[t.index]["metrics"]["recorded"][metric] for t in trs]
        real_rho = [per_trial[t.index]["metrics"]["recorded"][rho] for t in trs]
        syn = [v for t in trs if t.index in reps for v in reps[t.index]["values"][metric]]
        syn_rho = [v for t in trs if t.index in reps for v in reps[t.index]["values"][rho]]
        entry = {"metric": metric, "n_trials": len(trs), "trials": [t.index for t in trs],
                 "real": real, "real_mean": _nanmean(real), "real_std": _nanstd(real),
                 "real_rho": real_rho, "real_rho_mean": _nanmean(real_rho),
                 "real_rho_std": _nanstd(real_rho),
                 "by_source": {s: _nanmean([per_trial[t.index]["metrics"][s][metric] for t in trs])
                               for s in SOURCES},
                 "synthetic": syn, "synthetic_mean": _nanmean(syn), "synthetic_std": _nanstd(syn),
                 "synthetic_rho_mean": _nanmean(syn_rho), "synthetic_rho_std": _nanstd(syn_rho)}
        conditions[c] = entry
    # Wilcoxon vs P (paired in order of occurrence)
    if BASELINE in conditions:
        base = conditions[BASELINE]["real"]
        for c, e in conditions.items():
            if c == BASELINE:
                continue
            k = min(len(base), len(e["real"]))
            if k == 0:
                continue
            pairs = [(a, b) for a, b in zip(e["real"][:k], base[:k])
                     if a is not None and b is not None and math.isfinite(a) and math.isfinite(b)]
            if not pairs:
                continue
            w = wilcoxon_signed_rank([a for a, _ in pairs], [b for _, b in pairs], "greater")
            # the exact one-sided test cannot go below 0.5^n: with n < 5 it cannot reach 0.05
            e["wilcoxon_vs_P"] = w.to_dict() | {"pairs": len(pairs),
                                                "min_possible_p": 0.5 ** w.n if w.n else 1.0,
                                                "informative": w.n >= MIN_WILCOXON_N}
            if w.n < MIN_WILCOXON_N:
                e.setdefault("notes", []).append(
                    f"Wilcoxon vs P from {w.n} non-zero paired difference(s): the smallest p it can "
                    f"give is {0.5 ** w.n:.3g}, so its p = {_p(w.pvalue)} says nothing "
                    f"(at least {MIN_WILCOXON_N} pairs are needed to reach p < 0.05)")
            if len(e["real"]) != len(base):
                e.setdefault("notes", []).append(
                    f"{len(e['real'])} trials vs {len(base)} of P: paired the first {k} in order")
    else:
        notes.append("no P condition: no Wilcoxon tests")
    # ANOVA synthetic vs real, Bonferroni over the conditions tested
    testable = [c for c, e in conditions.items()
                if len(_finite(e["real"])) >= 1 and len(_finite(e["synthetic"])) >= 1
                and len(_finite(e["real"])) + len(_finite(e["synthetic"])) >= 3]
    for c in testable:
        e = conditions[c]
        a = one_way_anova(_finite(e["real"]), _finite(e["synthetic"]), m_tests=len(testable))
        e["anova_synthetic_vs_real"] = a.to_dict()
    # questionnaire
    quest: dict[str, dict] = {}
    cond_names = {tr.index: tr.condition for tr in session.trials}
    answers_by: OrderedDict[str, list] = OrderedDict()
    for a in session.answers:
        c = a.condition or cond_names.get(a.trial_index) or "?"
        answers_by.setdefault(c, []).append(a)
    for c in _order_conditions(answers_by):
        ans = answers_by[c]
        usable = [a for a in ans if a.correct is not None and a.chance is not None
                  and 0 < a.chance < 1 and not a.timed_out]
        z = z_test_answers([a.correct for a in usable], [a.chance for a in usable])
        quest[c] = z.to_dict() | {"answers": len(ans), "unusable": len(ans) - len(usable)}
    return _clean({
        "group": session.group, "path": session.path, "session_id": session.session_id,
        "input_devices": session.devices,
        "truncated": session.truncated, "truncation_reason": session.truncation_reason,
        "tick_dt": session.dt, "rho_window_s": window_s, "n_trials": len(session.trials),
        "n_incomplete_trials": len(all_trials) - len(session.trials),
        "solo_frequencies": {f"p{p}": w for p, w in sorted(solo.items())},
        "coupling": coupling, "trials": trials_out, "conditions": conditions,
        "questionnaire": quest, "replications_per_trial": n_replications if reps else 0,
        "seed": seed, "notes": notes,
    })


def _finite(xs) -> list[float]:
    return [float(x) for x in xs if x is not None and math.isfinite(float(x))]


def _nanmean(xs) -> float:
    f = _finite(xs)
    return float(np.mean(f)) if f else float("nan")


def _nanstd(xs) -> float:
    f = _finite(xs)
    return float(np.std(f, ddof=1)) if len(f) > 1 else float("nan")


# ----------------------------------------------------------------------------- rendering
def _f(x, nd=3) -> str:
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{nd}f}"


def _g(x, nd=3) -> str:
    """A quantity at ``nd`` significant digits (a window of 0.49999936 s prints as 0.5)."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    return f"{float(x):.{nd}g}"


def _wp(w: dict | None) -> str:
    """A Wilcoxon p-value, marked when too few pairs make it uninformative."""
    if not w:
        return "–"
    if not w.get("informative", True):
        return f"{_p(w['pvalue'])}; n = {w['n']}, uninformative"
    return _p(w["pvalue"])


def _p(x) -> str:
    if x is None:
        return "–"
    return f"{x:.3g}" if x >= 1e-3 else f"{x:.1e}"


def render_markdown(groups: Sequence[dict], figures: Sequence[str] = ()) -> str:
    """The analysis report (markdown) of one or more groups (sessions)."""
    L: list[str] = ["# Session analysis", ""]
    L.append(f"Groups (sessions): {len(groups)}. Metrics: time averages over each trial's ticks in "
             f"state `trial`; ρ with window T_w = {_g(groups[0]['rho_window_s']) if groups else '–'} s. "
             "The paper's metric is ⟨r_net⟩ for conditions that add an avatar (CA, NA) and ⟨r_tot⟩ "
             "otherwise (P, CA-RC, CA-RF). Wilcoxon: one-sided exact signed-rank, condition > P, "
             "trials paired in order of occurrence. ANOVA: synthetic vs real per condition, "
             "Bonferroni over the conditions tested. z-tests: correct answers vs the recorded chance "
             "level (1 / options shown), one-sided (above chance).")
    L.append("")
    for fig in figures:
        if Path(fig).suffix != ".png":
            continue
        stem = Path(fig).stem
        L += [f"![{stem}]({Path(fig).name})", "", f"*{FIGURE_CAPTIONS.get(stem, stem)}* "
              f"(vector version: `{stem}.svg`)", ""]
    conds = _order_conditions([c for g in groups for c in g["conditions"]])
    if groups and conds:
        L += ["## Summary", "", "The paper's metric per condition, real mean (one-sided exact Wilcoxon p "
              "vs P) | synthetic mean:", "",
              "| group | " + " | ".join(conds) + " |", "|---|" + "---|" * len(conds)]
        for g in groups:
            cells = []
            for c in conds:
                e = g["conditions"].get(c)
                if e is None:
                    cells.append("–")
                    continue
                w = e.get("wilcoxon_vs_P")
                cells.append(f"{_f(e['real_mean'])}" + (f" ({_wp(w)})" if w else "")
                             + " \\| " + _f(e["synthetic_mean"]))
            L.append(f"| {g['group']} | " + " | ".join(cells) + " |")
        L.append("")
        qconds = [c for c in _order_conditions([c for g in groups for c in g["questionnaire"]])]
        if qconds:
            L += ["Questionnaire, % correct answers (one-sided z-test p vs the recorded chance level):", "",
                  "| group | " + " | ".join(qconds) + " |", "|---|" + "---|" * len(qconds)]
            for g in groups:
                cells = []
                for c in qconds:
                    q = g["questionnaire"].get(c)
                    cells.append("–" if not q or q.get("proportion") is None else
                                 f"{100 * q['proportion']:.0f} % ({_p(q.get('pvalue'))}; chance "
                                 f"{100 * q['chance']:.0f} %)")
                L.append(f"| {g['group']} | " + " | ".join(cells) + " |")
            L.append("")
    for g in groups:
        L += [f"## Group `{g['group']}`", ""]
        if g.get("truncated"):
            L += [f"**Recording truncated** ({g.get('truncation_reason')}); analysed up to its last "
                  "complete chunk.", ""]
        cp = g.get("coupling", {})
        if "c" in cp:
            L.append(f"Coupling estimate (from {cp.get('source')} phases, stand-in for "
                     f"calabrese2021spontaneous; see docs/analysis.md): c = {_f(cp.get('c'))} ± "
                     f"{_f(cp.get('c_stderr'))} (R² = {_f(cp.get('r_squared'))}, "
                     f"{cp.get('n_windows')} windows of {_g(cp.get('window_s'))} s, normalization "
                     f"`{cp.get('normalization')}`, perception lag {_f(cp.get('lag_s'), 3)} s"
                     + (f"; without a lag c = {_f(cp.get('c_without_lag'))}" if 'c_without_lag' in cp else "")
                     + f"). Replications: frequency jitter σ = "
                     f"{_f(cp.get('jitter_used'))} rad/s per {_g(cp.get('sim_dt'))} s step "
                     f"(from {cp.get('jitter_method')}; {cp.get('solo_cycles')} Solo cycles).")
        else:
            L.append(f"Coupling not estimated: {cp.get('error', '–')}")
        sf = g.get("solo_frequencies", {})
        if sf:
            L.append("Solo frequencies (rad/s): " + ", ".join(f"{k} {_f(v, 2)}" for k, v in sf.items()))
        L.append("")
        L += ["### Conditions", "",
              "| condition | metric | trials | real ⟨r⟩ mean ± sd | real ⟨ρ⟩ | Alg.1 offline | Hilbert | "
              "synthetic ⟨r⟩ mean ± sd | Wilcoxon p (vs P) | ANOVA p (Bonferroni) |",
              "|---|---|---|---|---|---|---|---|---|---|"]
        for c, e in g["conditions"].items():
            w = e.get("wilcoxon_vs_P")
            a = e.get("anova_synthetic_vs_real")
            L.append(f"| {c} | {e['metric']} | {e['n_trials']} | {_f(e['real_mean'])} ± {_f(e['real_std'])} "
                     f"| {_f(e['real_rho_mean'])} | {_f(e['by_source'].get('alg1'))} "
                     f"| {_f(e['by_source'].get('hilbert'))} "
                     f"| {_f(e['synthetic_mean'])} ± {_f(e['synthetic_std'])} "
                     f"| {_wp(w)} "
                     f"| {(_p(a['pvalue']) + ' (' + _p(a['pvalue_bonferroni']) + ')') if a else '–'} |")
        L.append("")
        cnotes = [f"- {c}: {n}" for c, e in g["conditions"].items() for n in e.get("notes", [])]
        if cnotes:
            L += cnotes + [""]
        if g["questionnaire"]:
            L += ["### Questionnaire", "", "| condition | answers | % correct | chance | z | p (one-sided) |",
                  "|---|---|---|---|---|---|"]
            for c, q in g["questionnaire"].items():
                pct = f"{100 * q['proportion']:.0f} %" if q.get("proportion") is not None else "–"
                ch = f"{100 * q['chance']:.0f} %" if q.get("chance") is not None else "–"
                L.append(f"| {c} | {q['n']} (of {q['answers']}) | {pct} | {ch} | {_f(q.get('z'), 2)} "
                         f"| {_p(q.get('pvalue'))} |")
            L.append("")
        L += ["### Trials", "",
              "| # | condition | s | r_net rec / Alg.1 / Hilbert | r_tot rec / Alg.1 / Hilbert | ρ_net | ρ_tot | "
              "online r_net / r_tot | synthetic (paper metric) |",
              "|---|---|---|---|---|---|---|---|---|"]
        for t in g["trials"]:
            m = t["metrics"]
            syn = t.get("synthetic", {}).get("mean", {}).get(t["paper_metric"])
            cond = t["condition"] if t.get("complete", True) else f"{t['condition']} (unfinished)"
            L.append(f"| {t['index']} | {cond} | {_f(t['duration_s'], 1)} "
                     f"| {_f(m['recorded']['r_net'])} / {_f(m['alg1']['r_net'])} / {_f(m['hilbert']['r_net'])} "
                     f"| {_f(m['recorded']['r_tot'])} / {_f(m['alg1']['r_tot'])} / {_f(m['hilbert']['r_tot'])} "
                     f"| {_f(m['recorded']['rho_net'])} | {_f(m['recorded']['rho_tot'])} "
                     f"| {_f(t['online']['r_net'])} / {_f(t['online']['r_tot'])} | {_f(syn)} |")
        L.append("")
        if g.get("notes"):
            L += ["Notes:", ""] + [f"- {n}" for n in g["notes"]] + [""]
    return "\n".join(L)


def make_figures(groups: Sequence[dict], out_dir: str | Path, sessions: Sequence | None = None
                 ) -> list[str]:
    """The figures (PNG and SVG, :mod:`chronos_py.analysis.figures`); returns the paths."""
    from .figures import make_figures as _make

    return _make(groups, out_dir, sessions)


FIGURE_CAPTIONS = {
    "conditions": "The paper's order parameter per condition: every trial of the recorded session "
                  "and every model replication a point, n stated under each condition.",
    "r_of_t": "r_net(t) and r_tot(t) of every trial.",
    "solo_frequencies": "Natural frequency per participant from the Solo trials.",
    "questionnaire": "Detection of the avatar per condition against chance (1 / options shown).",
}


__all__ = ["analyse_session", "render_markdown", "make_figures", "coupling_segments",
           "CONDITION_ORDER"]
