"""The Theorem 1 study (``chronos-sim theorem --out DIR``): the locked theta_12 against (w1 - w2)/(2c).

    chronos-sim theorem --out results/theorem

Two humans and an avatar at omega_a = (omega_1 + omega_2) / 2, complete graph, gain c on every
edge. The curve is the theorem's locked state (sin x + sin(x/2) = (w1 - w2)/(2c), x in
(-chi, chi)); the dots are simulations (Euler, dt = 0.01 s, 60 s, started at the locked state
plus a perturbation of 0.3 rad) whose final theta_12 must sit on the curve; the lower panel gives
the Jacobian's eigenvalues (stability: both < 0).
"""

from __future__ import annotations

import time

import numpy as np

from chronos_py.core import theorem
from chronos_py.core.graphs import complete
from chronos_py.core.kuramoto import GaussianFrequencies
from chronos_py.core.simulation import simulate_group
from chronos_py.core.angles import wrap

from . import common
from .common import md_table

NAME = "theorem"


def run_study(out, quick: bool = False, c: float = 1.0, omega_mean: float = 4.0) -> common.StudyOutput:
    t0 = time.perf_counter()
    out = common.out_dir(out)
    nu, chi = theorem.NU, theorem.CHI
    xs = np.linspace(-0.999 * nu, 0.999 * nu, 201)
    th = np.array([theorem.locked_theta12(2 * c * x, 0.0, c) for x in xs])
    ev = np.array([np.sort(np.linalg.eigvals(theorem.jacobian(t, t / 2, c)).real) for t in th])
    # simulations at a subset of x
    xsim = np.linspace(-0.95 * nu, 0.95 * nu, 9 if quick else 25)
    w1 = omega_mean + c * xsim
    w2 = omega_mean - c * xsim
    wa = (w1 + w2) / 2
    lock = np.array([theorem.locked_theta12(a, b, c) for a, b in zip(w1, w2)])
    # locked state: theta_1 - theta_2 = x*, theta_1 - theta_a = x*/2 (+0.3 rad perturbation)
    B = len(xsim)
    theta0 = np.stack([lock / 2 + 0.3, -lock / 2, np.zeros(B)], axis=1)
    T = 20.0 if quick else 60.0
    K = c * complete(3)
    freqs = np.stack([w1, w2, wa], axis=1)
    res = simulate_group(K, theta0, GaussianFrequencies(freqs), int(T / common.DT), common.DT,
                         store=True, store_every=100)
    final = wrap(res.theta[-1, :, 0] - res.theta[-1, :, 1])
    err = float(np.max(np.abs(final - lock)))
    rows = [{"x": float(x), "theta12_theory": float(a), "theta12_simulated": float(b)}
            for x, a, b in zip(xsim, lock, final)]
    common.write_csv(out / "theorem_lock.csv", rows)
    common.write_json(out / "theorem.json", {"chi": chi, "nu": nu, "c": c, "max_abs_error_rad": err,
                                              "curve": {"x": xs, "theta12": th, "eigenvalues": ev},
                                              "simulated": rows})
    plt = common.figure()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(5.5, 5), sharex=True)
    a1.plot(xs, th, color="C0", label="Theorem 1: locked θ12")
    a1.plot(xsim, final, "o", ms=4, mfc="none", color="C3", label=f"simulation, T = {T:.0f} s")
    a1.axhline(chi, ls=":", color="gray")
    a1.axhline(-chi, ls=":", color="gray")
    a1.set_ylabel("θ12 (rad)")
    a1.legend(fontsize=8)
    a2.plot(xs, ev[:, 0], label="λ (smaller)")
    a2.plot(xs, ev[:, 1], label="λ (larger)")
    a2.axhline(0, color="k", lw=0.5)
    a2.set_xlabel("(ω1 − ω2) / (2c)")
    a2.set_ylabel(f"Jacobian eigenvalues (c = {c:g})")
    a2.legend(fontsize=8)
    for a in (a1, a2):
        a.axvline(nu, ls=":", color="gray")
        a.axvline(-nu, ls=":", color="gray")
    fig.tight_layout()
    common.save_figure(fig, out / "theorem.png")
    md = ["# Theorem 1", "",
          "Two humans + avatar, complete graph, gain c on every edge, ω_a = (ω1 + ω2)/2.", "",
          md_table(["quantity", "paper", "ours", "difference"], [
              ["χ (rad)", "2 acos((−1+√33)/8) (no value given)", f"{chi:.6f}", "—"],
              ["ν", "sin χ + sin(χ/2) (no value given)", f"{nu:.6f}", "—"],
              ["locked θ12 vs simulation (max abs error, rad)", "—", f"{err:.2e}", "—"],
              ["both eigenvalues < 0 on (−χ, χ)", "yes (numerical inspection)",
               "yes" if np.all(ev[:, 1] < 0) else "NO", "—"],
          ]), "", "![theorem](theorem.png)", ""]
    (out / "summary.md").write_text("\n".join(md))
    return common.StudyOutput(NAME, out, {"chi": chi, "nu": nu, "max_abs_error_rad": err},
                              time.perf_counter() - t0)
