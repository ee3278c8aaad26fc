"""Two participants in headless Chromium (Debian's, via Playwright) and three synthetic humans
play demo.yaml to the end on a real chronos-server --web; the recording is read back."""

from __future__ import annotations

import time
from collections import defaultdict

import pytest
from browser import chromium_browser as chromium
from console_helpers import http
from web_helpers import answer_if_asked, page_state, start_server, stop, wiggle

from chronos_py.recording.reader import iter_messages
from chronos_py.wire import keys

# a real session at 40 Hz: the real-time group; in ./run.sh test-all (a minute of demo.yaml)
pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.xdist_group("realtime")]


def _open(browser, url):
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    page.errors = []
    page.on("pageerror", lambda e: page.errors.append(str(e)))
    page.goto(url)
    return page


def _state(console: str) -> dict | None:
    """The console's /api/state (None once the server has gone)."""
    base, token = console.split("/?token=")
    try:
        status, st = http(base + "/api/state", token=token)
    except OSError:
        return None
    return st if status == 200 else None


def _present(console: str, pid: int) -> bool | None:
    st = _state(console)
    if st is None:
        return None
    row = next((p for p in st["participants"] if p["id"] == pid), None)
    return None if row is None else bool(row["present"])


def _rates(samples):
    """Samples per second of one sender, on its own clock and on the server's receive clock."""
    samples.sort(key=lambda s: s[0])
    n = len(samples)
    client = (n - 1) / ((samples[-1][0] - samples[0][0]) * 1e-9)
    server = (n - 1) / ((samples[-1][1] - samples[0][1]) * 1e-9)
    return client, server


def test_two_browsers_and_three_synthetic_humans_play_demo(tmp_path):
    rec = tmp_path / "rec"
    proc, console, links = start_server(["--protocol", "demo", "--record", str(rec), "--synthetic", "3-5"], 5)
    closed_at = rejoined_at = lost_after = None
    try:
        with chromium() as browser:
            pages = {1: _open(browser, links[1]), 2: _open(browser, links[2])}
            cpage = _open(browser, console)  # the console shows each participant's link
            cpage.wait_for_selector("#participants a.plink >> nth=4", timeout=20000)
            console_links = [a.get_attribute("href") for a in cpage.locator("#participants a.plink").all()]
            cpage.close()
            t0 = time.monotonic()
            seen_rtt = {}
            while proc.poll() is None and time.monotonic() - t0 < 150:
                t = time.monotonic() - t0
                for pid, page in pages.items():
                    wiggle(page, t, phase=pid)
                    answer_if_asked(page, 0 if pid == 1 else 1)
                st = _state(console) if int(t * 20) % 10 == 0 else None
                if st is not None:
                    for row in st["participants"]:
                        if row["id"] in (1, 2) and row["rtt_ms"] is not None:
                            seen_rtt[row["id"]] = (row["rtt_ms"], row["device"], row.get("link"))
                    trial = st.get("trial") or {}
                    if closed_at is None and st["state"] == "trial" and (trial.get("index") or 0) >= 2 \
                            and (trial.get("elapsed_s") or 0) > 1.0:
                        # a tab closed mid-trial: presence goes at once, the same link rejoins
                        pages.pop(2).close()
                        closed_at = time.monotonic()
                        while _present(console, 2) and time.monotonic() - closed_at < 5:
                            time.sleep(0.02)
                        lost_after = time.monotonic() - closed_at
                        pages[2] = _open(browser, links[2])
                        rejoined_at = time.monotonic()
                time.sleep(0.05)
            states = {pid: page_state(p) for pid, p in pages.items()}
            errors = {pid: p.errors for pid, p in pages.items()}
        out, err = stop(proc, timeout=60)
    finally:
        if proc.poll() is None:
            stop(proc)
    assert proc.returncode == 0, err[-3000:]
    assert errors == {1: [], 2: []}
    assert states[1]["screen"] == "end" and states[2]["screen"] == "end", states
    assert console_links == [links[p][links[p].index("/p/"):] for p in range(1, 6)]
    assert closed_at is not None and rejoined_at is not None
    assert lost_after < 1.0, f"presence lost {lost_after:.2f} s after the tab closed"
    for pid in (1, 2):
        rtt, device, link = seen_rtt[pid]
        assert 0 < rtt < 200 and device == "browser-mouse" and link.startswith(f"/p/{pid}?token=")
    # the recording: every browser sample on the wire as from a native client, device aside
    files = sorted(rec.rglob("*.mcap"))
    assert files, list(rec.rglob("*"))
    hands, devices = defaultdict(lambda: defaultdict(list)), defaultdict(set)
    answers, prompts, presence = defaultdict(list), defaultdict(set), []
    for f in files:
        for topic, log_ns, m in iter_messages(f, topics=[keys.TOPIC_HAND, keys.TOPIC_ANSWER, keys.TOPIC_PRESENCE,
                                                                keys.TOPIC_PROMPT]):
            if topic == keys.TOPIC_HAND:
                devices[m.participant].add(m.device)
                hands[m.participant][m.instance].append((m.client_time_ns, log_ns))
            elif topic == keys.TOPIC_ANSWER:
                answers[m.participant].append(m)
            elif topic == keys.TOPIC_PROMPT:
                prompts[m.participant].add(m.question_id)
            elif m.participant == 2:
                presence.append(m.present)
    assert devices[1] == {"browser-mouse"} and devices[2] == {"browser-mouse"}
    assert devices[3] == {"synthetic"}
    assert len(hands[1]) == 1 and len(hands[2]) == 2  # participant 2 rejoined: a new instance
    for pid in (1, 2):
        for inst, samples in hands[pid].items():
            if len(samples) < 400:
                continue  # the short stretch before the tab closed is checked below
            client, server = _rates(samples)
            assert abs(client - 40.0) <= 0.8, (pid, client, states)  # +-2 %
            assert abs(server - 40.0) <= 0.8, (pid, server, states)
    assert max(len(s) for s in hands[2].values()) > 400
    # every question put to a browser was answered (a participant replaced by the avatar in
    # CA-RC / CA-RF rests and is not asked; participant 2 may miss the question of the trial it
    # rejoined during, which it plays as a late joiner)
    assert len(prompts[1]) >= 4 and {a.question_id for a in answers[1]} == prompts[1]
    assert len(prompts[2] - {a.question_id for a in answers[2]}) <= 1 and len(answers[2]) >= 3
    assert all(a.choice == 0 for a in answers[1]) and all(a.choice == 1 for a in answers[2])
    assert presence[-3:] in ([True, False, True], [False, True, False])
