"""The lead CA's 24 target cells from the card's four commands' outputs, CA - naive at full precision.

    chronos-sim evaluate-policy FILE --json > ev0.json
    chronos-sim delay --policy FILE --compare-policy none --out DELAY_DIR
    chronos-sim evaluate-policy FILE --seconds 30 --random-phases --reps 20 --json > rp0.json
    chronos-sim evaluate-policy FILE --seconds 30 --random-phases --reps 20 --delay 0.2 --json > rp2.json
    python research/lead_cells.py ev0.json DELAY_DIR/delay.json rp0.json rp2.json

Prints one row per cell: the cell, its value (CA - naive; group 1 at tau = 0.2 s: the CA's
<r_net>, target >= 0.70; at tau = 0: CA / best fixed, target >= 0.99) and whether it is met.
"""

from __future__ import annotations

import argparse
import json

EV = (("alderisio_g1", "group 1"), ("alderisio_g2", "group 2"), ("calabrese", "Calabrese"))
DELAY = (("alderisio2017_group1", "group 1"), ("alderisio2017_group2", "group 2"),
         ("calabrese2022", "Calabrese"))


def cells(ev0: dict, delay: dict, rp0: dict, rp2: dict):
    """[(label, value, met)] in the notes' order."""
    out = []
    for k, name in EV:
        g = ev0["groups"][k]
        d = g["policy"]["r_net"] - g["naive"]["r_net"]
        out.append((f"`evaluate-policy`, τ = 0, {name}", f"{d:+.6f}", d >= 0))
    for k, name in EV:
        g = ev0["groups"][k]
        ratio = g["policy"]["r_net"] / g["best_fixed"]["r_net"]
        out.append((f"τ = 0, CA / best fixed (≥ 0.99), {name}", f"{ratio:.4f}", ratio >= 0.99))
    res = delay["results"]
    ca = [a for a in delay["avatars"] if a not in ("none", "naive", "best fixed")]
    if len(ca) != 1:
        raise ValueError(f"the delay run must have one CA besides naive, got {ca}")
    for tau in ("0.0", "0.1", "0.2", "0.3"):
        for k, name in DELAY:
            keys = [t for t in res[k] if abs(float(t) - float(tau)) < 1e-9]
            cell = res[k][keys[0]]
            if tau == "0.2" and name == "group 1":
                v = cell[ca[0]]["mean"]
                out.append(("`delay`, τ = 0.2 s, group 1 (⟨r_net⟩, ≥ 0.70)", f"{v:.4f}", v >= 0.70))
                continue
            d = cell[ca[0]]["mean"] - cell["naive"]["mean"]
            out.append((f"`delay`, τ = {tau} s, {name}", f"{d:+.6f}", d >= 0))
    for rep, tau in ((rp0, "0.0"), (rp2, "0.2")):
        for k, name in EV:
            g = rep["groups"][k]
            d = g["policy"]["r_net"] - g["naive"]["r_net"]
            out.append((f"30 s, random phases, τ = {tau} s, {name}", f"{d:+.6f}", d >= 0))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for name in ("ev0", "delay", "rp0", "rp2"):
        ap.add_argument(name)
    a = ap.parse_args(argv)
    docs = []
    for p in (a.ev0, a.delay, a.rp0, a.rp2):
        with open(p) as fh:
            docs.append(json.load(fh))
    rows = cells(*docs)
    for label, v, met in rows:
        print(f"| {label} | {v}{'' if met else ' ✗'} |")
    print(f"| cells missed | {sum(not m for _, _, m in rows)} of {len(rows)} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
