"""The app without a server: pygame events injected into the loop reach the input device, and the
own ball is drawn where the pointer / keys put it at once (no network in between); the publisher
keeps its 40 Hz cadence while nothing can be sent (counted as dropped)."""

from __future__ import annotations

import os
import time

os.environ["SDL_VIDEODRIVER"] = "dummy"
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import pygame  # noqa: E402
import pytest  # noqa: E402

from chronos_py.clients.gui.app import ParticipantApp  # noqa: E402
from chronos_py.clients.gui.input_devices import KeyboardInput, MouseInput  # noqa: E402
from chronos_py.clients.gui.link import ParticipantLink  # noqa: E402
from chronos_py.clients.gui.screen import COLORS  # noqa: E402
from chronos_py.wire import keys  # noqa: E402
from chronos_py.wire.zconfig import free_tcp_port, make_config  # noqa: E402

pytestmark = pytest.mark.integration  # opens (fails to open) real Zenoh sessions


def _nowhere_factory(logs):
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"  # nothing listens there

    def factory(model):
        return ParticipantLink(model, 4, keys.DEFAULT_SESSION,
                               lambda: make_config("client", connect=[ep], multicast_scouting=False),
                               instance=1, device="mouse", log=logs.append, retry_s=0.2)
    return factory


def _own_row_blue_columns(app):
    lay = app.layout
    y = int(lay.height * 0.72)  # the own ball's row on the connecting screen
    surf = app.renderer.surface
    return [x for x in range(lay.width) if tuple(surf.get_at((x, y)))[:3] == COLORS["own"]]


def test_mouse_events_move_the_own_ball_with_no_network():
    logs: list[str] = []
    dev = MouseInput((0, 10))
    app = ParticipantApp(4, dev, _nowhere_factory(logs), size=(800, 500), exit_after_end_s=None, log=logs.append)
    with app:
        lay = app.layout
        assert dev._track == (lay.track_left, lay.track_right)  # the window's track was given to the mouse
        for px in (lay.track_left + 10, lay.width // 2, lay.track_right - 30):
            pygame.event.post(pygame.event.Event(pygame.MOUSEMOTION, pos=(px, 100), rel=(0, 0), buttons=(0, 0, 0)))
            snap = app.frame()
            assert snap.screen == "connecting" and snap.link == "connecting"
            blue = _own_row_blue_columns(app)
            assert blue and min(blue) <= px <= max(blue)  # centred under the pointer, this very frame
        time.sleep(0.5)
        app.frame()
        pub, link = app.publisher, app.link
        assert link.hand_sent == 0 and pub.sent >= 15 and abs(link.hand_dropped - pub.sent) <= 1
        assert link.connect_attempts >= 2
        assert app.last.connect_attempts >= 2
    assert any("cannot connect yet" in ln for ln in logs)


def test_keys_move_the_own_ball_and_ctrl_q_quits():
    logs: list[str] = []
    dev = KeyboardInput(speed=20.0)
    app = ParticipantApp(4, dev, _nowhere_factory(logs), size=(800, 500), exit_after_end_s=None, log=logs.append)
    with app:
        app.frame()
        x0 = dev.position(time.monotonic_ns())
        pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_RIGHT, mod=0))
        app.frame()
        time.sleep(0.1)
        pygame.event.post(pygame.event.Event(pygame.KEYUP, key=pygame.K_RIGHT, mod=0))
        app.frame()
        x1 = dev.position(time.monotonic_ns())
        assert x1 - x0 == pytest.approx(2.0, abs=0.8)  # 20 units/s for ~0.1 s
        blue = _own_row_blue_columns(app)
        assert blue and min(blue) <= app.layout.x_to_px(x1) <= max(blue)
        assert not app.should_stop()
        pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_q, mod=pygame.KMOD_LCTRL))
        app.frame()
        assert app.should_stop()
        assert app.run() == 0
