"""A browser participant across an emulated internet: headless Chromium in its own network
namespace, 50 ms +- 20 ms each way (tc netem) to the server's namespace, two synthetic humans
and the CA avatar on the server; the session completes, the samples arrive at 40 Hz and the
recording holds the participant's round-trip times."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent.parent / "deploy"))

from browser import ARGS, CHROMIUM, HOW  # noqa: E402
from netns import NetnsLab, unavailable_reason  # noqa: E402
from web_helpers import SERVER, answer_if_asked, page_state, wiggle  # noqa: E402

from chronos_py.recording.reader import iter_messages  # noqa: E402
from chronos_py.wire import keys  # noqa: E402

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.xdist_group("realtime")]

DELAY = ["delay", "50ms", "20ms", "distribution", "normal"]


def test_browser_behind_netem_delay(tmp_path):
    why = unavailable_reason()
    if why:
        pytest.fail(f"this test needs network namespaces: {why}")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.fail(f"the browser tests need Python Playwright: {HOW}")
    rec = tmp_path / "rec"
    with NetnsLab(1) as lab:
        srv, cli = lab.server_ns, lab.client_ns[0]
        for ns, dev in ((srv, lab.server_if(1)), (cli, "vc1")):
            lab.run(ns, ["tc", "qdisc", "add", "dev", dev, "root", "netem", *DELAY], check=True)
        addr = lab.server_addr(1)
        cmd = [*SERVER, "--console", f"{addr}:8080", "--participants", "3", "--synthetic", "2-3",
               "--avatar", "ca", "--duration", "12", "--countdown", "1", "--questionnaire",
               "--record", str(rec)]
        proc = lab.popen(srv, cmd, stdout=__import__("subprocess").PIPE, stderr=__import__("subprocess").PIPE,
                         text=True, env={**os.environ})
        link = None
        t_end = time.monotonic() + 60
        while link is None and time.monotonic() < t_end:
            line = proc.stdout.readline()
            if not line:
                break
            if line.startswith("PARTICIPANT 1 "):
                link = line.split()[2]
        assert link is not None, proc.stderr.read()[-2000:] if proc.poll() is not None else "no link"
        wrapper = tmp_path / "chromium-in-netns"
        wrapper.write_text(f"#!/bin/sh\nexec ip netns exec {cli} {CHROMIUM} \"$@\"\n")
        wrapper.chmod(0o755)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=str(wrapper), args=ARGS)
            try:
                page = browser.new_page(viewport={"width": 1280, "height": 900})
                page.goto(link)
                t0 = time.monotonic()
                while proc.poll() is None and time.monotonic() - t0 < 90:
                    wiggle(page, time.monotonic() - t0, phase=1.0)
                    answer_if_asked(page, 0)
                    time.sleep(0.05)
                final = page_state(page)
            finally:
                browser.close()
        out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err[-3000:]
    assert final["screen"] == "end", final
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
    # the round trip spans the emulated network: about 2 x 50 ms, with the jitter's spread
    assert len(rtts) >= 10 and 70 < float(np.median(rtts)) < 200, rtts
    assert np.std(rtts) > 5.0
    # no bunching beyond the network's: the arrival gaps' spread stays within the jitter's
    gaps = np.diff(r) / 1e6
    assert np.percentile(gaps, 50) > 10 and np.percentile(gaps, 99) < 25 + 6 * 20, np.percentile(gaps, [50, 99])
    assert answers, "the questionnaire's answer crossed the emulated network"
