"""The participant page's refusals in headless Chromium: a wrong, a used or an expired link shows
the red screen with its reason (in-process console server; the bridge has no Zenoh session)."""

from __future__ import annotations

import time

from browser import chromium_page
from console_helpers import http

from chronos_py.console import ConsoleServer
from chronos_py.console.bridge import Bridge
from chronos_py.console.participant import Links, ParticipantWeb


def _wait_screen(page, screen: str, timeout: float = 5.0) -> None:
    t_end = time.monotonic() + timeout
    while page.get_attribute("body", "data-screen") != screen:
        assert time.monotonic() < t_end, page.get_attribute("body", "data-screen")
        time.sleep(0.05)


def test_bad_links_get_the_red_screen():
    expired = [False]
    links = Links([1, 2], "s1")
    web = ParticipantWeb(links, Bridge("s1", lambda: None, time.time_ns), expired=lambda: expired[0])
    with ConsoleServer(snapshot=lambda: None, now_ns=time.time_ns, port=0, routes=web.routes()) as c, \
            chromium_page(viewport=(800, 600)) as page:
        base = f"http://127.0.0.1:{c.port}"
        status, html = http(base + "/p/1")
        assert status == 200 and "participant.js" in html
        status, js = http(base + "/p/static/participant.js")
        assert status == 200 and "setInterval" in js
        assert http(base + "/p/static/nope.js")[0] == 404
        for path in ("/p/1?token=wrong", f"/p/7?token={links.tokens[1]}"):
            page.goto(base + path)
            _wait_screen(page, "rejected")
        expired[0] = True
        page.goto(base + links.path(2))
        _wait_screen(page, "rejected")
        assert web.counts.refused == {"wrong_token": 1, "unknown_participant": 1, "expired": 1}
        # the red screen: below the bar, the canvas is the error colour around the text
        from io import BytesIO

        from PIL import Image
        img = Image.open(BytesIO(page.screenshot())).convert("RGB")
        assert img.getpixel((10, 300)) == (0x78, 0x14, 0x14)
        assert img.getpixel((10, 590)) == (0x78, 0x14, 0x14)
        assert len(img.crop((0, 100, 800, 400)).getcolors(maxcolors=100000)) > 2  # and the reason written on it
        assert page.errors == []
