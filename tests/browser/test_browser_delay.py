"""A browser participant across an emulated internet, with two synthetic humans and the default CA
avatar: headless Chromium reaches chronos-server --web through a delay of 25-75 ms each way (a
round trip of 50-150 ms with jitter), once through a TCP proxy that delays the byte stream, once
from a network namespace whose link delays every IP packet (real kernel TCP on both ends, as
under netem). The session completes, the samples arrive at 40 Hz without bunching beyond the
network's, and the recording holds the participant's round-trip times."""

from __future__ import annotations

import time

import numpy as np
import pytest
from browser import ARGS
from delay_proxy import DelayProxy
from netns_delay import NetnsDelayLine, unavailable_reason
from test_browser_session import _open, chromium
from web_helpers import answer_if_asked, page_state, start_server, stop, wiggle

from chronos_py.recording.reader import iter_messages
from chronos_py.wire import keys

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.xdist_group("realtime")]


def test_browser_across_50_to_150_ms(tmp_path):
    rec = tmp_path / "rec"
    proc, console, links = start_server(["--participants", "3", "--synthetic", "2-3", "--avatar", "ca",
                                         "--duration", "12", "--countdown", "1", "--questionnaire",
                                         "--record", str(rec)], 3)
    port = int(console.split("/?")[0].rsplit(":", 1)[1])
    try:
        with DelayProxy(("127.0.0.1", port), seed=3) as proxy, chromium() as browser:
            link = links[1].replace(f":{port}/", f":{proxy.port}/")
            final, errors = _play(_open(browser, link), proc)
            delays = list(proxy.delays_ms)
        out, err = stop(proc, timeout=60)
    finally:
        if proc.poll() is None:
            stop(proc)
    _check(proc, err, final, errors, rec)
    assert 25 <= min(delays) and max(delays) <= 75 and np.std(delays) > 10


def test_browser_in_a_namespace_behind_a_delayed_link(tmp_path):
    why = unavailable_reason()
    if why is not None:
        pytest.skip(why)
    from playwright.sync_api import sync_playwright

    rec = tmp_path / "rec"
    with NetnsDelayLine(seed=4) as line:
        proc, _console, links = start_server(["--participants", "3", "--synthetic", "2-3", "--avatar", "ca",
                                              "--duration", "12", "--countdown", "1", "--questionnaire",
                                              "--record", str(rec), "--console", f"{line.host_addr}:0"], 3)
        try:
            assert f"//{line.host_addr}:" in links[1], links[1]  # the page is reached over the link only
            chromium = line.wrapper("/usr/bin/chromium", tmp_path / "chromium-in-netns")
            with sync_playwright() as pw:
                browser = pw.chromium.launch(executable_path=str(chromium), args=ARGS)
                try:
                    final, errors = _play(_open(browser, links[1]), proc)
                finally:
                    browser.close()
            _out, err = stop(proc, timeout=60)
        finally:
            if proc.poll() is None:
                stop(proc)
    _check(proc, err, final, errors, rec)
    d = np.array(line.delays_ms)
    assert line.packets > 1000 and 25 <= d.min() and d.max() <= 75 and d.std() > 10, (line.packets, d[:10])


def _play(page, proc) -> tuple[dict, list]:
    """Move the mouse and answer until the session ends; the page's last state and its errors."""
    t0 = time.monotonic()
    while proc.poll() is None and time.monotonic() - t0 < 90:
        wiggle(page, time.monotonic() - t0, phase=1.0)
        answer_if_asked(page, 0)
        time.sleep(0.05)
    return page_state(page), page.errors


def _check(proc, err, final, errors, rec) -> None:
    """The session completed in the browser; its samples at 40 Hz, unbunched; its round trips and answer recorded."""
    assert proc.returncode == 0, err[-3000:]
    assert final["screen"] == "end" and errors == [], (final, errors)
    samples, rtts, answers = [], [], []
    for f in sorted(rec.rglob("*.mcap")):
        for topic, log_ns, m in iter_messages(f, topics=[keys.TOPIC_HAND, keys.TOPIC_LATENCY, keys.TOPIC_ANSWER]):
            if getattr(m, "participant", None) != 1:
                continue
            if topic == keys.TOPIC_HAND:
                samples.append((m.client_time_ns, log_ns, m.device))
            elif topic == keys.TOPIC_LATENCY:
                rtts.append(m.rtt_ns / 1e6)
            else:
                answers.append(m)
    assert {d for _, _, d in samples} == {"browser-mouse"}
    c = np.array([s[0] for s in samples], float)
    r = np.array([s[1] for s in samples], float)
    n = len(samples)
    client_hz, server_hz = (n - 1) / ((c[-1] - c[0]) * 1e-9), (n - 1) / ((r[-1] - r[0]) * 1e-9)
    assert abs(client_hz - 40) <= 0.8 and abs(server_hz - 40) <= 0.8, (client_hz, server_hz)
    # the latency per participant is recorded: the round trip spans the emulated network
    assert len(rtts) >= 10 and 50 <= float(np.median(rtts)) <= 200, rtts
    # no bunching beyond the network's: an arrival gap exceeds the sender's 25 ms by at most the
    # delay's spread (50 ms) and the tick's scheduling
    gaps = np.diff(r) / 1e6
    assert np.percentile(gaps, 99) < 25 + 50 + 25, np.percentile(gaps, [50, 99, 100])
    assert answers, "the questionnaire's answer crossed the emulated network"
