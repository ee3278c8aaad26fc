"""Wall time of the full-size robustness study (batched) vs one simulate_group call per pixel.

    python benchmarks/bench_studies.py --policy policies/ca_dqn_paper.pt   # ~2 min on 2 cores
    python benchmarks/bench_studies.py --policy P --all                  # also `chronos-sim all`

Both in this process. The baseline runs the same study the way one would write it pixel by
pixel (one batch of 15 simulations per pixel, with and without the CA) on ``--baseline-pixels``
pixels, extrapolated linearly to the full grid; the batched study is
:func:`chronos_py.studies.robustness.run_study` at full size (20 x 20 pixels x 15 sims, T = 100 s).
``--all`` also times ``chronos-sim all`` at full size in a subprocess.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time

import numpy as np

from chronos_py.core.graphs import with_avatar
from chronos_py.core.kuramoto import GaussianFrequencies
from chronos_py.core.simulation import simulate_group
from chronos_py.profiles import load_profile
from chronos_py.studies import common, robustness


def per_pixel(avatar, pixels: int, reps: int = 15, T: float = 100.0, seed: int = 0) -> float:
    """Seconds for ``pixels`` pixels, each its own simulate_group calls (none + CA)."""
    prof = load_profile(robustness.PROFILE)
    A = prof.adjacency()
    rng = np.random.default_rng(seed)
    obs = np.r_[np.ones(5, bool), False]
    steps = int(T / common.DT)
    t0 = time.perf_counter()
    for p in range(pixels):
        c, d = rng.uniform(0.1, 2.0, 2)
        means = 4.0 + d * rng.uniform(-1, 1, (reps, 5))
        th = np.full((reps, 5), np.pi / 2)
        simulate_group(c * A, th, GaussianFrequencies(means), steps, common.DT)
        simulate_group(c * with_avatar(A), np.c_[th, np.full(reps, np.pi / 2)], GaussianFrequencies(means),
                       steps, common.DT, avatar.make(), avatar_observes=obs)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--policy", default=common.DEFAULT_POLICY)
    ap.add_argument("--baseline-pixels", type=int, default=3)
    ap.add_argument("--all", action="store_true", help="also time `chronos-sim all` (full size)")
    args = ap.parse_args()
    av = common.policy_avatar(args.policy)
    base = per_pixel(av, args.baseline_pixels) * 400 / args.baseline_pixels
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        robustness.run_study(d, [av], progress=False)
        fast = time.perf_counter() - t0
    out = {"robustness_batched_s": fast, "robustness_per_pixel_extrapolated_s": base, "ratio": base / fast,
           "policy": args.policy, "cpus": os.cpu_count(),
           "machine": f"{platform.machine()} python {platform.python_version()} numpy {np.__version__}"}
    print(f"robustness 20x20x15, T=100 s, batched: {fast:.1f} s (target <= 180 s)")
    print(f"per-pixel calls ({args.baseline_pixels} pixels, extrapolated to 400): {base:.1f} s")
    print(f"ratio: {base / fast:.1f}x")
    if args.all:
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "chronos_py.cli.sim", "all", "--out", d, "--policy",
                            args.policy, "--no-progress"], check=True, stdout=subprocess.DEVNULL)
            out["all_s"] = time.perf_counter() - t0
            out["all_studies_s"] = json.loads(open(os.path.join(d, "timings.json")).read())["studies"]
        print(f"chronos-sim all (full size): {out['all_s']:.1f} s (target <= 600 s)")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
