"""Multi-host session over Linux network namespaces: one link cut mid-trial and restored.

The server (``chronos-server --protocol``: one 16 s trial of 3 participants with
``participant_loss: continue``; embedded router, recording, ``--secrets``: user/password + ACL)
runs in one namespace; three synthetic humans (``chronos-synth``) run each in their own namespace and
connect over TCP across their veth link. Mid-trial, participant 2's link is taken down for 5 s
(no reset is sent, like a pulled cable) and brought back. Both ends use a 2 s Zenoh lease
(``--cfg transport/link/tx/lease:2000``: the standard flag) so the loss is noticed quickly, and
fast reconnection retries.

Checked from the MCAP recording the server wrote:

* the session goes on: the trial is not interrupted (its /trial "stopped" event marks 2 missing), the server's ticks run on through the cut
  (no stall), and the server exits 0;
* the gap is recorded as such: participant 2's presence goes false within lease + 1 s of the cut
  and true again after the link is back, and its hand samples have exactly one sequence-number
  gap, spanning the cut;
* the participant rejoins: samples from participant 2 are received again during the trial;
* nothing else is lost: participants 1 and 3 have contiguous sequence numbers from their first
  to their last sample, and participant 2 has no other gap.

Traffic stays inside the namespaces (link-local 169.254.77.0/24 on veth pairs).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from netns import NetnsLab, unavailable_reason

pytestmark = [pytest.mark.integration, pytest.mark.slow]  # a network-namespace lab

BIN = Path(sys.executable).parent
LEASE_MS = 2000
FAST = ["--no-multicast-scouting", "--cfg", f"transport/link/tx/lease:{LEASE_MS}"]
RETRY = ["--cfg", "connect/retry:{period_init_ms:250,period_max_ms:500,period_increase_factor:2}",
         "--cfg", "connect/timeout_ms:30000"]   # LISTENING is printed before the router accepts
CUT_AFTER_S = 3.0      # after the trial starts
CUT_FOR_S = 5.0
TRIAL_S = 16.0
PROTOCOL = f"""\
version: 1
name: multihost
description: one P trial of 3 participants on three hosts
participants: 3
seed: 1
timing: {{trial_s: {TRIAL_S}, countdown_s: 1, rest_s: 0.5, wait_timeout_s: 40}}
participant_loss: continue
graphs: {{ring: {{kind: ring}}}}
conditions:
  P: {{graph: ring, questionnaire: false}}
blocks:
  - {{conditions: [P], repeats: 1, order: fixed}}
"""


def _read(path: Path):
    from chronos_py.recording.reader import RecordingReader

    return RecordingReader(path, typed=False).by_topic()   # plain dicts


def _wait_for_trial(rec_dir: Path, server: subprocess.Popen, timeout: float = 60.0) -> int:
    """Wait until the recording shows the trial state; return its server time (ns)."""
    from chronos_py.recording.reader import RecordingReader

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert server.poll() is None, "server exited before the trial"
        for f in rec_dir.glob("*.mcap"):
            try:
                for m in RecordingReader(f, typed=False).messages(["/control"]):
                    if m.message["state"] == "trial":
                        return m.message["server_time_ns"]
            except Exception:  # noqa: BLE001 - a file being written: try again
                pass
        time.sleep(0.25)
    raise AssertionError("the trial did not start")


@pytest.fixture
def lab():
    reason = unavailable_reason()
    if reason:
        pytest.skip(reason)
    with NetnsLab(3) as lab:
        yield lab


def test_link_cut_mid_trial_is_a_recorded_gap_and_the_participant_rejoins(lab, tmp_path):
    rec_dir = tmp_path / "rec"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    # authenticated, as a multi-host lab should run: each host logs in with its own account, and
    # must log in again when it reconnects after the cut
    import yaml

    from chronos_py.security import generate_secrets

    secrets = tmp_path / "secrets.yaml"
    secrets.write_text(yaml.safe_dump(generate_secrets([1, 2, 3], multi_user=None).model_dump(mode="json")))
    secrets.chmod(0o600)
    AUTH = ["--secrets", str(secrets)]
    protocol = tmp_path / "lab.yaml"
    protocol.write_text(PROTOCOL)
    server = lab.popen(lab.server_ns, [
        str(BIN / "chronos-server"), "--protocol", str(protocol), "--session", "lab", "--record", str(rec_dir),
        "--listen", "tcp/0.0.0.0:7447", *FAST, *AUTH], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, env=env)
    line = server.stdout.readline()
    assert line.startswith("LISTENING"), line + server.stderr.read()
    synths = [lab.popen(ns, [
        str(BIN / "chronos-synth"), "--participants", f"{k}-{k}", "--seed", "5", "--session", "lab",
        "--connect", f"tcp/{lab.server_addr(k)}:7447", *FAST, *RETRY, *AUTH],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env)
        for k, ns in enumerate(lab.client_ns, start=1)]

    _wait_for_trial(rec_dir, server)
    time.sleep(CUT_AFTER_S)
    t_cut = time.time_ns()
    lab.cut(2)
    time.sleep(CUT_FOR_S)
    lab.restore(2)
    t_restore = time.time_ns()

    out, err = server.communicate(timeout=TRIAL_S + 30)
    assert server.returncode == 0, err
    assert "access control on" in err
    for s in synths:
        s.wait(timeout=20)
    files = sorted(rec_dir.glob("*.mcap"))
    assert len(files) == 1
    rec = _read(files[0])

    # -- the session went on: one uninterrupted trial, ticks without a gap through the cut
    states = [m.message["state"] for m in rec["/control"]]
    assert "trial" in states and states[-1] == "end"
    trial_ticks = [m.message["tick"] for m in rec["/phases"] if m.message["state"] == "trial"]
    # ticks run on through the cut (a tick whose deadline was missed on this shared 2-core machine is
    # skipped and counted by design, so allow short skips, never a stall)
    assert trial_ticks and all(1 <= b - a <= 8 for a, b in zip(trial_ticks, trial_ticks[1:]))
    first_trial_ns = min(m.log_time_ns for m in rec["/phases"] if m.message["state"] == "trial")
    last_trial_ns = max(m.log_time_ns for m in rec["/phases"] if m.message["state"] == "trial")
    assert first_trial_ns < t_cut and last_trial_ns > t_restore + 1e9

    # -- the protocol runner kept the trial (participant_loss: continue) and marked the loss
    ends = [(m.message["trial_index"], m.message["event"], m.message["missing"]) for m in rec["/trial"]
            if m.message["event"] in ("stopped", "aborted")]
    assert ends == [(0, "stopped", [2])]

    # -- the gap is recorded: presence of 2 lost after the cut, back after the restore
    # (the synthetic humans leave by themselves on the "end" event: presence after the trial is ignored)
    pres2 = [(m.log_time_ns, m.message["present"]) for m in rec["/presence"]
             if m.message["participant"] == 2 and m.log_time_ns <= last_trial_ns]
    flips = [(t, p) for i, (t, p) in enumerate(pres2) if i == 0 or p != pres2[i - 1][1]]
    assert [p for _, p in flips] == [True, False, True], pres2
    t_lost, t_back = flips[1][0], flips[2][0]
    assert t_cut < t_lost <= t_cut + (LEASE_MS + 1500) * 1_000_000, (t_lost - t_cut) / 1e9
    assert t_back > t_restore - 200_000_000
    for pid in (1, 3):    # nobody else flickered
        assert [m.message["present"] for m in rec["/presence"]
                if m.message["participant"] == pid and m.log_time_ns <= last_trial_ns] == [True]
    # ... and the ticks of the gap do not count 2 as present
    in_gap = [m.message for m in rec["/phases"] if t_lost + 1e8 < m.log_time_ns < t_back - 1e8]
    assert in_gap and all(2 not in ph["participants"] or not ph["fresh"][ph["participants"].index(2)]
                          for ph in in_gap)

    # -- hand samples: one gap for 2, spanning the cut; none for the others
    hands: dict[int, list[tuple[int, int]]] = {}
    for m in rec["/hand"]:
        hands.setdefault(m.message["participant"], []).append((m.message["seq"], m.log_time_ns))
    assert sorted(hands) == [1, 2, 3]
    for pid in (1, 3):
        seqs = [s for s, _ in hands[pid]]
        assert seqs == list(range(seqs[0], seqs[0] + len(seqs))), f"participant {pid} lost samples"
    seq2 = hands[2]
    gaps = [(a, b) for a, b in zip(seq2, seq2[1:]) if b[0] - a[0] != 1]
    assert len(gaps) == 1, gaps
    (s_before, t_before), (s_after, t_after) = gaps[0]
    assert t_before <= t_cut + 200_000_000 and t_after >= t_restore - 200_000_000
    missing = s_after - s_before - 1
    print(f"link cut {CUT_FOR_S:g} s: presence lost {(t_lost - t_cut) / 1e9:.2f} s after the cut, back "
          f"{(t_back - t_restore) / 1e9:.2f} s after the restore; {missing} samples of p2 missing "
          f"over {(t_after - t_before) / 1e9:.2f} s; others complete")
    # the synthetic human kept its 40 Hz clock while cut off: the missing seqs match the gap's duration
    assert abs(missing - (t_after - t_before) / 25e6) < 8, (missing, (t_after - t_before) / 1e9)
    # -- rejoined: samples of 2 in the trial after the link came back
    assert any(t > t_restore for _, t in seq2) and t_after < last_trial_ns
