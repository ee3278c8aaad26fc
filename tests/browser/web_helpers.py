"""A real chronos-server with --web for the browser-participant tests, and the page's state."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time

SERVER = [sys.executable, "-m", "chronos_py.cli.server", "--listen", "tcp/127.0.0.1:0",
          "--no-multicast-scouting", "--console", "127.0.0.1:0", "--web"]


def start_server(args: list[str], n_links: int, timeout: float = 60.0):
    """(process, console url, {pid: link}) once the server printed its links."""
    proc = subprocess.Popen(SERVER + args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    console, links, lines = None, {}, []
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end and len(links) < n_links:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if line.startswith("CONSOLE "):
            console = line.split()[1]
        elif line.startswith("PARTICIPANT "):
            _, pid, url = line.split()
            links[int(pid)] = url
    if len(links) < n_links:
        proc.kill()
        out, err = proc.communicate()
        raise AssertionError(f"no links printed: {lines} {err[-2000:]}")
    return proc, console, links


def stop(proc, timeout: float = 30.0) -> tuple[str, str]:
    if proc.poll() is None:
        proc.terminate()
    try:
        return proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.communicate()


def page_state(page) -> dict:
    st = json.loads(page.locator("#stats").text_content() or "{}")
    st["screen"] = page.get_attribute("body", "data-screen")
    st["link"] = page.get_attribute("body", "data-link")
    return st


def targets(page) -> list[dict]:
    return json.loads(page.locator("#targets").text_content() or "[]")


def wiggle(page, t: float, phase: float, width: int = 1280, height: int = 900) -> None:
    """Move the page's mouse to a point of a 0.6 Hz sine across the track."""
    x = width / 2 + 0.35 * width * math.sin(2 * math.pi * 0.6 * t + phase)
    page.mouse.move(x, height * 0.8)


def answer_if_asked(page, value: int) -> bool:
    """Click option ``value`` (or the first one) when the page asks and has no answer yet."""
    st = page_state(page)
    if st["screen"] != "questionnaire" or (st.get("answer") and st["answer"]["qid"]):
        return False
    ts = targets(page)
    if not ts:
        return False
    t = next((t for t in ts if t["value"] == value), ts[0])
    page.mouse.click(t["x"] + t["w"] / 2, t["y"] + t["h"] / 2)
    return True
