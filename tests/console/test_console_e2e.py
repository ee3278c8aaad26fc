"""The console in headless Chromium against a real chronos-server: a protocol session with 5
synthetic humans over real Zenoh on loopback, recorded to MCAP. The page shows 5 present rows at
about 40 samples/s; *pause after this trial* pauses after that trial, *resume* continues, *end*
finishes the session (exit 0); the recording holds the operator events."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from browser import chromium_page, wait_text

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.xdist_group("realtime")]  # a real session at 40 Hz

PROTOCOL = """\
version: 1
name: console_e2e
description: three short trials for the console's browser test
participants: 5
seed: 3
participant_fields: [age, handedness]
timing: {trial_s: 6, countdown_s: 1, rest_s: 1, wait_timeout_s: 60}
questionnaire: {text: "Was there a virtual player?", timeout_s: 3}
replaced_behaviour: rest
participant_loss: continue
graphs: {ring: {kind: ring}}
avatars: {naive: {kind: naive, coefficient: 0.25, coupling: 1.25, coupling_normalization: degree}}
conditions:
  P:  {graph: ring, questionnaire: false}
  NA: {graph: ring, avatar: naive, attach: all, questionnaire: false}
blocks:
  - {conditions: [P, NA, P], repeats: 1, order: fixed}
"""


def _state(page) -> str:
    return page.inner_text("#state").strip().lower()


def _wait_state(page, want: str, timeout: float) -> None:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if _state(page) == want:
            return
        time.sleep(0.05)
    raise AssertionError(f"the page's state did not become {want!r} within {timeout} s (is {_state(page)!r})")


def _confirm(page, action: str, reason: str = "") -> str:
    """Click a control, confirm it with ``reason``; its answer (asserted accepted)."""
    page.click(f"button[data-action={action}]")
    page.fill("#confirm-reason", reason)
    page.click("#confirm-ok")
    t_end = time.monotonic() + 5
    while time.monotonic() < t_end and not page.inner_text("#control-result").strip():
        time.sleep(0.05)
    text = page.inner_text("#control-result")
    assert "ok" in (page.get_attribute("#control-result", "class") or ""), f"{action}: {text}"
    return text


def test_console_steers_a_real_session(tmp_path):
    proto = tmp_path / "console_e2e.yaml"
    proto.write_text(PROTOCOL)
    rec = tmp_path / "rec"
    cmd = [sys.executable, "-m", "chronos_py.cli.server", "--listen", "tcp/127.0.0.1:0", "--no-multicast-scouting",
           "--protocol", str(proto), "--record", str(rec), "--synthetic", "5", "--console", "127.0.0.1:0"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        url = None
        t_end = time.monotonic() + 90
        while url is None and time.monotonic() < t_end:
            line = proc.stdout.readline()
            if not line:
                break
            if line.startswith("CONSOLE "):
                url = line.split()[1]
        assert url, f"no CONSOLE line: {proc.stderr.read() if proc.poll() is not None else ''}"
        with chromium_page() as page:
            page.goto(url)
            # participant information before the first trial (if the session is still waiting)
            page.wait_for_selector("#participants tbody tr >> nth=4", timeout=30_000)
            _wait_state(page, "trial", 60)
            wait_text(page, "#trial", "1 of 3")
            # 5 present rows, samples/s near 40 (over the last 2 s, after the trial's first 2 s)
            time.sleep(2.5)
            rows = page.locator("#participants tbody tr")
            assert rows.count() == 5
            assert [t.strip().split()[0] for t in page.locator("#participants tbody td:nth-child(2)").all_inner_texts()] \
                == ["present"] * 5
            rates = [float(x) for x in page.locator("#participants td.samples").all_inner_texts()]
            assert all(34.0 <= r <= 46.0 for r in rates), rates
            shot = Path(os.environ.get("CHRONOS_SCREENSHOT_DIR", tmp_path)) / "console.png"
            page.screenshot(path=str(shot), full_page=True)
            # pause after this trial: still trial 1 now, paused after it, trial 2 not started
            assert page.inner_text("#trial").startswith("1 of 3")
            _confirm(page, "pause", "browser test: a break")
            _wait_state(page, "paused", 30)
            assert page.locator("#schedule li").nth(0).get_attribute("class") == "done"
            assert page.locator("#schedule li").nth(1).get_attribute("class") == "pending"
            time.sleep(1.5)
            assert _state(page) == "paused"  # stays paused
            _confirm(page, "resume", "break over")
            t_end = time.monotonic() + 30
            while time.monotonic() < t_end and not page.inner_text("#trial").startswith("2 of 3"):
                time.sleep(0.1)
            assert page.inner_text("#trial").startswith("2 of 3")
            _wait_state(page, "trial", 30)
            _confirm(page, "end", "browser test: enough")
            _wait_state(page, "finished", 40)
            assert page.errors == []
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    from chronos_py.recording import RecordingReader
    files = sorted(rec.glob("*.mcap"))
    assert files, list(rec.iterdir())
    r = RecordingReader(files[0])
    ops = [m.message for m in r.messages(topics=["/operator"])]
    actions = [getattr(o, "action", None) or (o.get("action") if isinstance(o, dict) else None) for o in ops]
    assert [a for a in actions if a in ("pause", "resume", "end")] == ["pause", "resume", "end"], ops
    reasons = [getattr(o, "reason", None) if not isinstance(o, dict) else o.get("reason") for o in ops]
    assert "browser test: a break" in reasons
