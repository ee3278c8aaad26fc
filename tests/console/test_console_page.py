"""The console page in a real headless Chromium, over a real uvicorn server fed by hand-built
snapshots and a small desk: rendering, live updates, the confirmation dialog, the information form."""

from __future__ import annotations

import os
import time
from pathlib import Path

from browser import chromium_page, wait_text
from console_helpers import T0, Desk, snapshot

from chronos_py.console import ConsoleServer


def test_page_renders_updates_and_steers(tmp_path):
    desk = Desk()
    holder = [snapshot(samples_hz=39.5)]
    with ConsoleServer(snapshot=lambda: holder[0], desk=desk, now_ns=lambda: T0 + 12 * 10**9, port=0) as c, \
            chromium_page() as page:
        page.goto(c.url)
        page.wait_for_selector("#participants tbody tr >> nth=4")
        rows = page.locator("#participants tbody tr")
        assert rows.count() == 5
        assert [float(x) for x in page.locator("#participants td.samples").all_inner_texts()] == [39.5] * 5
        assert page.inner_text("#state") == "TRIAL" and page.inner_text("#trial") == "3 of 4"
        assert page.inner_text("#condition") == "CA" and page.inner_text("#conn") == "live"
        assert page.locator("#schedule li.done").count() == 2
        # live: a new snapshot reaches the page over the WebSocket
        holder[0] = snapshot(samples_hz=12.0, amplitude=0.1)
        wait_text(page, "#participants td.samples", "12.0")
        assert "no" in rows.nth(0).inner_text()  # not moving
        # a control: confirmation with a reason
        page.click("button[data-action=pause]")
        assert page.is_visible("#confirm")
        page.fill("#confirm-reason", "participant 3 needs a break")
        page.click("#confirm-ok")
        wait_text(page, "#control-result", "accepted")
        assert desk.requests == [("pause", "participant 3 needs a break")]
        wait_text(page, "#paused-flag", "pauses")
        # cancelled: nothing sent
        page.click("button[data-action=end]")
        page.click("#confirm button[value=cancel]")
        time.sleep(0.3)
        assert desk.requests == [("pause", "participant 3 needs a break")] and not desk.ended
        # refused: the page says why
        page.click("button[data-action=resume]")
        page.click("#confirm-ok")
        page.click("button[data-action=resume]")
        page.click("#confirm-ok")
        wait_text(page, "#control-result", "not paused")
        # participant information with the protocol's declared fields
        page.select_option("#info-pid", "2")
        page.fill("#info-code", "S02")
        page.fill("#info-fields input[data-field=age]", "31")
        page.fill("#info-fields input[data-field=handedness]", "left")
        page.click("#info-form button[type=submit]")
        wait_text(page, "#info-result", "saved")
        assert desk.info[2] == {"subject_code": "S02", "age": "31", "handedness": "left"}
        wait_text(page, "#participants tbody tr", "subject_code=S02", nth=1)
        page.fill("#info-fields input[data-field=age]", "old")
        page.click("#info-form button[type=submit]")
        wait_text(page, "#info-result", "whole number")
        assert desk.info[2]["age"] == "31"
        wait_text(page, "#log", "participant 3 needs a break")
        assert page.errors == []
        shot = Path(os.environ.get("CHRONOS_SCREENSHOT_DIR", tmp_path)) / "console-fixture.png"
        page.screenshot(path=str(shot), full_page=True)
        assert shot.stat().st_size > 10_000
