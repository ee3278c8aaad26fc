"""chronos-sim netdelay --delays 0.2 --out results/netdelay --policy auto

Networked proof of the delay-compensating avatar: real headless sessions (``chronos-server --protocol delay_proof.yaml
--synthetic 5``, embedded Zenoh router on loopback, MCAP recording) in which the synthetic humans
(``chronos-synth``, profile ``synthetic_delayed.yaml``) perceive the balls with a reaction delay
τ; one session per τ of ``--delays``. Each session runs the protocol's conditions P (no avatar),
CA (the policy under test, added and seen by everyone) and NA (the naive avatar), 10 trials each
in a seeded random order. The recordings are read back with :mod:`chronos_py.analysis` and per
trial ⟨r_net⟩ (time mean of the order parameter over the humans only, from the phases the server
estimated online with Algorithm 1; also from the offline Hilbert phase as a check) is compared
between conditions.

Statistics: the trials of two conditions are independent samples (different trials of a seeded
shuffle, nothing pairs trial k of CA with trial k of P), so the primary test is the exact one-sided
Wilcoxon-Mann-Whitney rank-sum test (``scipy.stats.mannwhitneyu(method="exact")``; no assumption of
normality, exact for 10 vs 10 without ties); Welch's one-sided t-test is reported beside it. The
signed-rank test of :mod:`chronos_py.analysis.stats` (which ``chronos-analyze`` applies to the
paper's paired design) is not used because there is no pairing. Hypotheses: CA > P, CA > NA
(the target is CA ≥ NA), NA > CA (evidence the CA is worse), NA > P.

Outputs in ``--out``: ``summary.md``, ``summary.json`` (every per-trial value, the tests, the
policy's name/kind/SHA-256, the wall time), and per τ the derived protocol/profile and the
recording (``tau_<τ>/rec/*.mcap``) with the server's log. ``--quick`` = 1 trial of 3 s per
condition (the test suite's smoke run); ``--reanalyse`` re-reads the recordings of an earlier
``--out`` and rewrites its summaries without running sessions. Exit status 0 (whatever the outcome of the tests), 1 if
a session failed, 2 on bad arguments.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Sequence

import numpy as np
import yaml

from chronos_py import resources
from chronos_py.policy import DEFAULT_CA_POLICY

NAME = "netdelay"
DEFAULT_PROTOCOL = "delay_proof.yaml"
DEFAULT_PROFILE = "synthetic_delayed.yaml"
CONDITIONS: tuple[str, ...] = ("P", "CA", "NA")
#: (condition, baseline) pairs tested one-sided "condition > baseline"
COMPARISONS: tuple[tuple[str, str], ...] = (("CA", "P"), ("CA", "NA"), ("NA", "CA"), ("NA", "P"))
SOURCES: tuple[str, ...] = ("recorded", "hilbert")
#: ``--policy auto`` tries these bundled policies first: the default CA (the learned lead-choosing
#: DQN), then the model-predictive opt-in (docs/policies.md)
AUTO_PREFERRED: tuple[str, ...] = (DEFAULT_CA_POLICY, "ca_plan_obs.pt")
#: bundled policies tried by ``--policy auto`` after any policy of the delay-robust kind
AUTO_FALLBACK: tuple[str, ...] = ("ca_dqn.pt", "ca_dqn_paper.pt")


class SessionFailed(RuntimeError):
    """A headless session did not finish (exit status, timeout or no recording)."""


# ---- inputs ----------------------------------------------------------------------------------
def pick_policy(choice: str = "auto") -> tuple[Path, str]:
    """The policy file to test and why. ``auto``: :data:`AUTO_PREFERRED` if bundled, else the
    first bundled policy (by name) of a delay-robust kind, ``ca_dqn_lead_v1`` before ``ca_plan_v1``,
    else ``ca_dqn.pt``, else ``ca_dqn_paper.pt``."""
    from chronos_py.policy.kinds import KIND_DQN_LEAD, KIND_PLAN
    from chronos_py.policy import load_policy

    if choice != "auto":
        return resources.find("policies", choice), "given"
    folder = resources.data_dir("policies")
    for name in AUTO_PREFERRED:
        if (folder / name).exists():
            load_policy(folder / name)  # must load (metadata checked against the module)
            return folder / name, f"auto: {name}, the delay-robust policy for the server"
    kinds = {}
    for pt in sorted(folder.glob("*.pt")):
        try:
            kinds.setdefault(json.loads(pt.with_suffix(".json").read_text()).get("kind"), pt)
        except (OSError, ValueError):
            continue
    for kind in (KIND_DQN_LEAD, KIND_PLAN):
        if kind in kinds:
            load_policy(kinds[kind])  # must load (metadata checked against the module)
            return kinds[kind], f"auto: bundled policy of the delay-robust kind {kind}"
    for name in AUTO_FALLBACK:
        if (folder / name).exists():
            return folder / name, f"auto: no bundled delay-robust policy, fell back to {name}"
    raise FileNotFoundError(f"no CA policy bundled in policies/ (looked for kinds {KIND_DQN_LEAD}, {KIND_PLAN}, "
                            f"{', '.join(AUTO_FALLBACK)})")


def policy_info(path: Path) -> dict:
    """Name, kind, dt and SHA-256 of a policy file (its metadata loaded and checked)."""
    from chronos_py.policy import load_policy

    pol = load_policy(path)
    return {"file": path.name, "name": pol.name, "kind": pol.kind, "dt": pol.dt,
            "sha256": hashlib.sha256(Path(path).read_bytes()).hexdigest()}


def derived_protocol(base: str | Path, policy: Path, out: Path, quick: bool = False,
                     trials: int | None = None, trial_s: float | None = None) -> Path:
    """Write ``out``: the protocol ``base`` with its CA policy set to ``policy`` (absolute path);
    ``quick``: one trial of 3 s per condition, 0.5 s countdown; ``trials``/``trial_s`` override."""
    src = resources.find("protocols", base)
    data = yaml.safe_load(src.read_text(encoding="utf-8"))
    data["policies"] = {k: {"file": str(Path(policy).resolve())} for k in data.get("policies", {})}
    if quick:
        trials, trial_s = trials or 1, trial_s or 3.0
        data["timing"]["countdown_s"] = 0.5
        data["timing"]["rest_s"] = 0.2
    if trials is not None:
        for b in data["blocks"]:
            b["repeats"] = int(trials)
    if trial_s is not None:
        data["timing"]["trial_s"] = float(trial_s)
    data["name"] = f"{data['name']}_derived"
    out.write_text(f"# derived from {src.name} by chronos-sim {NAME}\n"
                   + yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return out


def derived_profile(base: str | Path, delay_s: float, out: Path) -> Path:
    """Write ``out``: the participant profile ``base`` with every human's reaction delay = ``delay_s``."""
    from chronos_py.profiles import load_profile

    prof = load_profile(base)
    data = prof.model_dump(mode="json")
    n = prof.n_humans
    humans = data.get("humans") or [data["default_human"]] * n
    data["humans"] = [dict(h, reaction_delay_s=float(delay_s)) for h in humans]
    data["name"] = f"{prof.name}_tau{delay_s:g}"
    out.write_text(f"# derived from {prof.name} by chronos-sim {NAME}: reaction delay {delay_s:g} s\n"
                   + yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    load_profile(out)  # still valid
    return out


# ---- one session -----------------------------------------------------------------------------
def run_session(protocol: Path, profile: Path, record_dir: Path, seed: int, timeout_s: float,
                log_path: Path, nice: int = 0) -> Path:
    """Run one headless session (server + 5 synthetic humans in its process group) to its end;
    the recording's path. Raises :class:`SessionFailed` (the log's tail in the message)."""
    exe = Path(sys.executable).parent / "chronos-server"
    cmd = [str(exe) if exe.exists() else "chronos-server", "--protocol", str(protocol),
           "--synthetic", "5", "--synthetic-profile", str(profile), "--synthetic-seed", str(seed),
           "--record", str(record_dir), "--listen", "tcp/127.0.0.1:0", "--no-multicast-scouting"]
    if nice:
        cmd = ["nice", "-n", str(int(nice)), *cmd]
    record_dir.mkdir(parents=True, exist_ok=True)
    with open(log_path, "w", encoding="utf-8") as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, text=True,
                                start_new_session=True)  # own group: the synths end with it
        try:
            rc = proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            rc = None
        except BaseException:
            os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
            raise
        finally:
            try:  # nothing of the group outlives the session
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    text = log_path.read_text(encoding="utf-8", errors="replace")
    found = re.findall(r"^recording: (.+\.mcap)$", text, re.M)
    if rc != 0 or not found:
        why = "timed out" if rc is None else f"exit status {rc}"
        raise SessionFailed(f"session {protocol.name} ({why}); log {log_path}:\n{text[-2000:]}")
    return Path(found[-1])


# ---- statistics ------------------------------------------------------------------------------
def compare(x: Sequence[float], y: Sequence[float]) -> dict:
    """One-sided tests of "x > y" for two independent samples: exact Mann-Whitney U (p, U) and
    Welch's t (p, t, df); NaN p-values when a sample has fewer than 2 finite values."""
    from scipy import stats

    a = np.asarray([v for v in x if v is not None and math.isfinite(v)], float)
    b = np.asarray([v for v in y if v is not None and math.isfinite(v)], float)
    out = {"n_x": int(a.size), "n_y": int(b.size), "mean_diff": float(a.mean() - b.mean())
           if a.size and b.size else float("nan")}
    if a.size < 2 or b.size < 2:
        out.update(mannwhitney_u=float("nan"), mannwhitney_p=float("nan"), mannwhitney_method="none",
                   welch_t=float("nan"), welch_df=float("nan"), welch_p=float("nan"))
        return out
    ties = np.unique(np.concatenate([a, b])).size < a.size + b.size
    method = "asymptotic" if ties else "exact"
    mw = stats.mannwhitneyu(a, b, alternative="greater", method=method)
    va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
    if va + vb > 0:
        t = (a.mean() - b.mean()) / math.sqrt(va + vb)
        df = (va + vb) ** 2 / (va ** 2 / (a.size - 1) + vb ** 2 / (b.size - 1))
        p_t = float(stats.t.sf(t, df))
    else:
        t, df, p_t = float("nan"), float("nan"), float("nan")
    out.update(mannwhitney_u=float(mw.statistic), mannwhitney_p=float(mw.pvalue),
               mannwhitney_method=method, welch_t=float(t), welch_df=float(df), welch_p=p_t)
    return out


def analyse_recording(path: Path, window_s: float = 5.0) -> dict:
    """Per-trial ⟨r_net⟩ per condition from one recording (complete trials only), both sources,
    plus the CA avatar's final ω_a per trial; and the tests of :data:`COMPARISONS`."""
    from chronos_py.analysis.metrics import trial_metrics
    from chronos_py.analysis.session import load_session

    sess = load_session(path)
    per: dict[str, dict[str, list[float]]] = {c: {s: [] for s in SOURCES} for c in CONDITIONS}
    trials, skipped = [], 0
    fresh = []  # per trial: fraction of (tick, human) with a new hand sample
    omega_end: dict[str, list[float]] = {c: [] for c in CONDITIONS}
    for tr in sess.trials:
        if not tr.complete or tr.condition not in per:
            skipped += 1
            continue
        m = trial_metrics(tr, window_s)
        row = {"index": tr.index, "condition": tr.condition, "avatar": tr.avatar, "policy": tr.policy,
               "duration_s": tr.duration_s, "r_net": {s: m[s].r_net for s in SOURCES}}
        if tr.omega_a is not None and len(tr.omega_a):
            w = np.asarray(tr.omega_a, float)
            w = w[np.isfinite(w)]
            if w.size:
                row["omega_a_end"] = float(w[-1])
                row["omega_a_mean"] = float(w[len(w) // 2:].mean())
                omega_end[tr.condition].append(float(w[len(w) // 2:].mean()))
        row["fresh_fraction"] = float(np.mean(tr.fresh[:, :tr.n_humans])) if len(tr.tick) else float("nan")
        fresh.append(row["fresh_fraction"])
        trials.append(row)
        for s in SOURCES:
            per[tr.condition][s].append(float(m[s].r_net))
    conds = {}
    for c in CONDITIONS:
        vals = per[c]
        conds[c] = {"n": len(vals["recorded"]),
                    **{f"{s}_mean": _mean(vals[s]) for s in SOURCES},
                    **{f"{s}_std": _std(vals[s]) for s in SOURCES},
                    "values": vals,
                    "omega_a_second_half_mean": _mean(omega_end[c]) if omega_end[c] else None}
    tests = {f"{a}>{b}": {s: compare(per[a][s], per[b][s]) for s in SOURCES} for a, b in COMPARISONS}
    return {"recording": str(path), "session_id": sess.session_id, "truncated": sess.truncated,
            "skipped_trials": skipped, "fresh_fraction": _mean(fresh), "trials": trials,
            "conditions": conds, "tests": tests,
            "notes": list(sess.notes)}


def _mean(xs) -> float:
    xs = [x for x in xs if math.isfinite(x)]
    return float(np.mean(xs)) if xs else float("nan")


def _std(xs) -> float:
    xs = [x for x in xs if math.isfinite(x)]
    return float(np.std(xs, ddof=1)) if len(xs) > 1 else float("nan")


# ---- the study -------------------------------------------------------------------------------
def run_study(out: str | Path, delays: Sequence[float] = (0.2,), policy: str = "auto",
              protocol: str = DEFAULT_PROTOCOL, profile: str = DEFAULT_PROFILE, quick: bool = False,
              trials: int | None = None, trial_s: float | None = None, seed: int = 0,
              nice: int = 0, timeout_s: float | None = None, progress: bool = True) -> dict:
    """Run one session per τ in ``delays`` and write ``summary.md`` / ``summary.json`` in ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    pol_path, why = pick_policy(policy)
    info = policy_info(pol_path) | {"chosen": why}
    t_all = time.perf_counter()
    result = {"policy": info, "protocol": protocol, "profile": profile, "quick": quick, "seed": seed,
              "delays": {}, "failures": []}
    for i, tau in enumerate(delays):
        d = out / f"tau_{tau:g}"
        d.mkdir(parents=True, exist_ok=True)
        proto = derived_protocol(protocol, pol_path, d / "protocol.yaml", quick, trials, trial_s)
        prof = derived_profile(profile, tau, d / "profile.yaml")
        from chronos_py.protocol.spec import load_protocol

        spec = load_protocol(proto)
        budget = timeout_s or (120.0 + 2.0 * _nominal_seconds(spec))
        if progress:
            print(f"[{i + 1}/{len(delays)}] tau = {tau:g} s: session {proto} (budget {budget:.0f} s)",
                  flush=True)
        t0 = time.perf_counter()
        try:
            rec = run_session(proto, prof, d / "rec", seed + i, budget, d / "server.log", nice)
        except SessionFailed as exc:
            result["failures"].append(str(exc))
            print(f"chronos-sim {NAME}: {exc}", file=sys.stderr)
            continue
        wall = time.perf_counter() - t0
        res = analyse_recording(rec)
        res["wall_s"] = wall
        res["recording"] = str(rec.relative_to(out)) if rec.is_relative_to(out) else rec.name
        result["delays"][f"{tau:g}"] = res
        if progress:
            c = res["conditions"]
            print("   " + "  ".join(f"{k}: {c[k]['recorded_mean']:.3f} (n={c[k]['n']})" for k in CONDITIONS)
                  + f"  [{wall:.0f} s]", flush=True)
    result["wall_s"] = time.perf_counter() - t_all
    (out / "summary.json").write_text(json.dumps(_clean(result), indent=2), encoding="utf-8")
    (out / "summary.md").write_text(render_markdown(result), encoding="utf-8")
    return result


def reanalyse(out: str | Path) -> dict:
    """Re-read the recordings of an earlier :func:`run_study` output ``out`` and rewrite its
    ``summary.json`` / ``summary.md`` (the sessions' wall times kept)."""
    out = Path(out)
    try:
        result = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise FileNotFoundError(f"{out}: no readable summary.json of an earlier run: {exc}") from None
    for tau, old in result["delays"].items():
        res = analyse_recording(out / old["recording"])
        res["wall_s"], res["recording"] = old.get("wall_s"), old["recording"]
        result["delays"][tau] = res
    (out / "summary.json").write_text(json.dumps(_clean(result), indent=2), encoding="utf-8")
    (out / "summary.md").write_text(render_markdown(result), encoding="utf-8")
    return result


def _nominal_seconds(spec) -> float:
    from chronos_py.protocol.schedule import make_schedule

    sched = make_schedule(spec, spec.seed)
    t = spec.timing
    return sum(spec.trial_seconds(tr.condition) + (t.countdown_s or 0) + (t.rest_s or 0)
               for tr in sched.trials)


def _clean(x):
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _f(x, nd=3) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.{nd}f}"


def _p(x) -> str:
    if x is None or not math.isfinite(x):
        return "n/a"
    return f"{x:.2g}" if x < 0.001 else f"{x:.4f}"


def render_markdown(result: dict) -> str:
    pol = result["policy"]
    lines = [f"# Networked delay proof (chronos-sim {NAME})", "",
             f"CA policy: `{pol['file']}` (name {pol['name']}, kind `{pol['kind']}`, dt {pol['dt']} s, "
             f"SHA-256 {pol['sha256'][:12]}…; {pol['chosen']}). Protocol `{result['protocol']}`, "
             f"synthetic humans `{result['profile']}` with every human's reaction delay set to τ"
             + (" (QUICK smoke run: not a result)" if result["quick"] else "") + ".", "",
             "⟨r_net⟩ per trial: time mean over the trial of the order parameter of the five humans "
             "(avatar excluded), from the phases the server estimated online (Algorithm 1); "
             "Hilbert = offline Hilbert phase of the recorded hand positions. One-sided tests, "
             "independent samples: exact Mann-Whitney U (primary) and Welch t.", ""]
    lines += ["| τ (s) | P ⟨r_net⟩ | CA ⟨r_net⟩ | NA ⟨r_net⟩ | CA>P p (MW / Welch) | "
              "CA>NA p (MW / Welch) | NA>CA p (MW / Welch) | NA>P p (MW / Welch) | CA ω_a (2nd half) | wall (s) |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for tau, r in result["delays"].items():
        c, t = r["conditions"], r["tests"]
        cell = lambda k: f"{_f(c[k]['recorded_mean'])} ± {_f(c[k]['recorded_std'])} (n={c[k]['n']})"
        pt = lambda k: f"{_p(t[k]['recorded']['mannwhitney_p'])} / {_p(t[k]['recorded']['welch_p'])}"
        lines.append(f"| {tau} | {cell('P')} | {cell('CA')} | {cell('NA')} | {pt('CA>P')} | "
                     f"{pt('CA>NA')} | {pt('NA>CA')} | {pt('NA>P')} | {_f(c['CA']['omega_a_second_half_mean'], 2)} | "
                     f"{_f(r['wall_s'], 0)} |")
    lines += ["", "Hand samples arrived fresh at " + ", ".join(
        f"{_f(100 * r['fresh_fraction'], 1)} % (τ = {tau})" for tau, r in result["delays"].items())
        + " of the (tick, human) slots of the trials.", ""]
    lines += ["Check with the offline Hilbert phase:", "",
              "| τ (s) | P | CA | NA | CA>P p (MW) | CA>NA p (MW) | NA>CA p (MW) | NA>P p (MW) |",
              "|---|---|---|---|---|---|---|---|"]
    for tau, r in result["delays"].items():
        c, t = r["conditions"], r["tests"]
        lines.append(f"| {tau} | " + " | ".join(f"{_f(c[k]['hilbert_mean'])} ± {_f(c[k]['hilbert_std'])}"
                                               for k in CONDITIONS)
                     + " | " + " | ".join(_p(t[k]["hilbert"]["mannwhitney_p"]) for k in ("CA>P", "CA>NA", "NA>CA", "NA>P"))
                     + " |")
    if result["failures"]:
        lines += ["", f"**{len(result['failures'])} session(s) failed**; see summary.json."]
    lines += ["", f"Total wall time {result['wall_s']:.0f} s.", ""]
    return "\n".join(lines)


# ---- CLI -------------------------------------------------------------------------------------
def _delays(s: str) -> list[float]:
    try:
        vals = [float(v) for v in s.split(",") if v.strip()]
    except ValueError:
        raise ValueError(f"--delays: expected comma-separated seconds like 0.1,0.2, got {s!r}") from None
    if not vals or any(v < 0 or v > 2 or not math.isfinite(v) for v in vals):
        raise ValueError(f"--delays: each delay must be in [0, 2] s, got {s!r}")
    return vals


def add_parser(sub) -> None:
    p = sub.add_parser(NAME, help="headless networked sessions, synthetic humans with a "
                                  "reaction delay, CA vs naive vs none, rank-sum tests")
    p.add_argument("--out", required=True, help="output folder (summary.md, summary.json, recordings)")
    p.add_argument("--delays", default="0.2", help="reaction delays tau (s), comma-separated; one "
                                                   "session each (default 0.2)")
    p.add_argument("--policy", default="auto", help="CA policy (bundled name or path; auto: "
                                                    f"{' or '.join(AUTO_PREFERRED)} if bundled, else a "
                                                    "bundled delay-robust policy, else "
                                                    f"{', else '.join(AUTO_FALLBACK)})")
    p.add_argument("--protocol", default=DEFAULT_PROTOCOL, help="protocol (default %(default)s)")
    p.add_argument("--profile", default=DEFAULT_PROFILE, help="synthetic humans (default %(default)s)")
    p.add_argument("--trials", type=int, default=None, help="trials per condition (default: the protocol's)")
    p.add_argument("--trial-s", type=float, default=None, help="trial length, s (default: the protocol's)")
    p.add_argument("--quick", action="store_true", help="smoke run: 1 trial of 3 s per condition")
    p.add_argument("--seed", type=int, default=0, help="synthetic humans' seed (session i uses seed + i)")
    p.add_argument("--nice", type=int, default=0, help="run the sessions with nice -n N")
    p.add_argument("--timeout", type=float, default=None, help="per-session budget, s (default: 2x nominal + 120)")
    p.add_argument("--reanalyse", action="store_true", help="re-read the recordings in --out, rewrite "
                                                            "the summaries (no sessions)")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(run=run)


def run(args) -> int:
    if args.reanalyse:
        res = reanalyse(args.out)
        print((Path(args.out) / "summary.md").read_text())
        return 1 if res["failures"] else 0
    res = run_study(args.out, _delays(args.delays), policy=args.policy, protocol=args.protocol,
                    profile=args.profile, quick=args.quick, trials=args.trials, trial_s=args.trial_s,
                    seed=args.seed, nice=args.nice, timeout_s=args.timeout, progress=not args.no_progress)
    print((Path(args.out) / "summary.md").read_text())
    return 1 if res["failures"] else 0
