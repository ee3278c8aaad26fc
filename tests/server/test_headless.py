"""Headless session: chronos-server (embedded router) + chronos-synth (5 synthetic humans, another
process) over real Zenoh on loopback; ⟨r_net⟩ from the server's own phase estimates agrees with
an offline simulation of the same profile, without and with a CA avatar.

Tolerance. The offline reference (``offline_r_net``) simulates the same humans (same seed: same
mean frequencies and initial phases) over 30 realizations of the per-step frequency jitter and
computes r_net from Algorithm 1 estimates of the positions, as the server does. What it cannot
reproduce exactly is the pipeline's timing: the server samples at its tick (0-25 ms after the
publish), the synthetic humans act at their own 40 Hz steps and jitter their reaction delays. So
the networked value must lie within 3 standard deviations of the jitter realizations plus half the
change that one step (25 ms) of extra perceptual delay makes offline (|μ(0 steps) − μ(2 steps)|/2)
plus 0.02 for Algorithm 1 start-up differences (the server's estimator starts at the first sample,
the offline one at the countdown). With seed 1 the group goes from spread phases to r_net ≈ 0.8, a
range where a broken coupling path (e.g. views without balls: ≈ 0.45) is far outside the band.
"""

import re
import subprocess
import sys
from pathlib import Path

import pytest

from chronos_py.policy.runtime import load_policy
from chronos_py.profiles import load_profile
from chronos_py.resources import find

from server_helpers import offline_r_net

pytestmark = [pytest.mark.integration, pytest.mark.xdist_group("realtime")]

PROFILE = Path(__file__).parent / "data" / "headless5.yaml"
SEED = 1
COUNTDOWN, TRIAL = 1.0, 5.0


def _server(avatar: str, policy: Path | None) -> tuple[float, str]:
    cmd = [sys.executable, "-m", "chronos_py.cli.server", "--listen", "tcp/127.0.0.1:0",
           "--no-multicast-scouting", "--session", "headless", "--participants", "5", "--synthetic", "5",
           "--synthetic-profile", str(PROFILE), "--synthetic-seed", str(SEED), "--countdown", str(COUNTDOWN),
           "--duration", str(TRIAL), "--avatar", avatar, "--avatar-integration", "tick",
           # the tick SCHED_FIFO (where allowed; else a warning and normal scheduling), so that the
           # other test workers' load does not take its deadlines: this compares the coupling path
           "--realtime"]
    if policy is not None:
        cmd += ["--policy", str(policy)]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=90)
    assert out.returncode == 0, out.stderr
    m = re.search(r"<r_net>=([0-9.]+)", out.stdout)
    assert m, out.stdout
    return float(m.group(1)), out.stdout


@pytest.mark.parametrize("avatar", ["none", pytest.param("ca", marks=pytest.mark.slow), "ca_paper"])
def test_headless_r_net_matches_offline_simulation(avatar, tmp_path, tracking_policy):
    """``ca``: a hand-written tracking policy (dt = 25 ms); ``ca_paper``: the shipped paper-faithful
    DQN (trained at dt = 10 ms; here stepped at the tick, ``--avatar-integration tick``, on both
    sides, so the offline reference integrates it the same way)."""
    profile = load_profile(PROFILE)
    policy = None
    if avatar == "ca":
        policy = tracking_policy(tmp_path / "tracking.pt", dt=0.025)
    elif avatar == "ca_paper":
        policy = find("policies", "ca_dqn_paper.pt")

    def ctrl():
        return load_policy(policy).make_controller() if policy is not None else None

    ref = {ps: offline_r_net(profile, SEED, COUNTDOWN, TRIAL, batch=30, controller=ctrl(), pipeline_steps=ps)
           for ps in (0, 1, 2)}
    mu, sd = float(ref[1].mean()), float(ref[1].std())
    tol = 3 * sd + abs(float(ref[0].mean()) - float(ref[2].mean())) / 2 + 0.02
    net, stdout = _server("none" if avatar == "none" else "ca", policy)
    assert abs(net - mu) <= tol, f"networked <r_net>={net:.3f}, offline {mu:.3f} ± {tol:.3f}\n{stdout}"
    # the band is narrow enough to mean something: uncoupled humans would be far outside it
    uncoupled = offline_r_net(profile.model_copy(update={"coupling": profile.coupling.model_copy(
        update={"c": 0.0})}), SEED, COUNTDOWN, TRIAL, batch=30, controller=ctrl(), pipeline_steps=1)
    assert abs(float(uncoupled.mean()) - mu) > 2 * tol
