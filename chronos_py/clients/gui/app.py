"""The participant client's main loop: events -> input device, questionnaire clicks -> answers,
the model -> the screen, at the display rate; the 40 Hz hand publisher runs on its own thread.

:class:`ParticipantApp` is a context manager owning the window, the device, the link and the
publisher. ``run()`` loops until the window is closed, Ctrl+Q, the session ended (after
``exit_after_end_s``) or ``max_seconds``; tests drive it frame by frame with :meth:`frame`.
F11 toggles fullscreen.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from pathlib import Path

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
import pygame  # noqa: E402

from chronos_py.clients.synth import VIEW_DELAY_NS, align_correction  # noqa: E402

from .input_devices import InputRecorder, MouseInput  # noqa: E402
from .link import ParticipantLink  # noqa: E402
from .publisher import PUBLISH_RATE_HZ, FixedRatePublisher  # noqa: E402
from .screen import Layout, Renderer, hit_test, init_pygame  # noqa: E402
from .state import ClientModel, Snapshot  # noqa: E402

__all__ = ["ParticipantApp"]


class ParticipantApp:
    """One participant's window (see the module docstring).

    ``fps=None`` draws at the display's refresh rate (60 when unknown). ``align_lead_ms``: publish
    that long before the server's tick (phase-locked to the views' arrival); None: free-running.
    ``device`` is an :class:`~chronos_py.clients.gui.input_devices.InputDevice` (a
    :class:`MouseInput` gets the window's track); ``link_factory(model) -> ParticipantLink``.
    ``screenshot_dir``: save ``<screen>.png`` (+ ``<screen>.json``: the snapshot drawn) the first
    time each screen has been shown for ``screenshot_delay_s``.
    """

    def __init__(self, participant: int, device, link_factory: Callable[[ClientModel], ParticipantLink],
                 endpoint: str = "", size: tuple[int, int] = (1024, 640), fullscreen: bool = False,
                 fps: float | None = None, rate_hz: float = PUBLISH_RATE_HZ, exit_after_end_s: float | None = 5.0,
                 max_seconds: float | None = None, screenshot_dir: str | Path | None = None,
                 screenshot_delay_s: float = 0.3, save_input: str | Path | None = None,
                 align_lead_ms: float | None = 3.0,
                 log: Callable[[str], None] = print, clock_ns: Callable[[], int] = time.monotonic_ns):
        self.participant = participant
        self.device = device
        self.model = ClientModel(participant, endpoint)
        self._link_factory = link_factory
        self.size, self.fullscreen, self.fps = size, fullscreen, fps
        self.rate_hz = rate_hz
        self.exit_after_end_s, self.max_seconds = exit_after_end_s, max_seconds
        self.screenshot_dir = Path(screenshot_dir) if screenshot_dir else None
        self.screenshot_delay_ns = int(screenshot_delay_s * 1e9)
        self._save_input = save_input
        self.align_lead_ns = None if align_lead_ms is None else int(align_lead_ms * 1e6)
        self.log, self._clock = log, clock_ns
        self.link: ParticipantLink | None = None
        self.publisher: FixedRatePublisher | None = None
        self.recorder: InputRecorder | None = None
        self.renderer: Renderer | None = None
        self.targets: list = []
        self.last: Snapshot | None = None
        self.last_own_x = 0.0
        self.frames = 0
        self.screens_seen: dict[str, int] = {}
        self.screenshots: dict[str, Path] = {}
        self._screen_since: tuple[str, int] | None = None
        self._end_since: int | None = None
        self._t0 = 0
        self._quit = False
        self._pygame_clock = None

    # ------------------------------------------------------------------ lifecycle
    def __enter__(self) -> ParticipantApp:
        init_pygame()
        self._open_window()
        pygame.display.set_caption(f"Chronos — participant {self.participant}")
        if self._save_input:
            self.recorder = InputRecorder(self._save_input)
        self.link = self._link_factory(self.model).start()
        self.publisher = FixedRatePublisher(self._sample, self.link.send_hand, rate_hz=self.rate_hz,
                                            clock_ns=self._clock,
                                            align=self._align if self.align_lead_ns is not None else None).start()
        if self.fps is None:
            try:
                rates = [r for r in pygame.display.get_desktop_refresh_rates() if r > 0]
            except (pygame.error, AttributeError):
                rates = []
            self.fps = float(rates[0]) if rates else 60.0
        self._pygame_clock = pygame.time.Clock()
        self._t0 = self._clock()
        return self

    def __exit__(self, *exc) -> None:
        try:
            if self.publisher is not None:
                self.publisher.stop()
        finally:
            try:
                if self.link is not None:
                    self.link.close()
            finally:
                try:
                    self.device.close()
                finally:
                    if self.recorder is not None:
                        self.recorder.close()
                    pygame.display.quit()

    def _open_window(self) -> None:
        flags = pygame.FULLSCREEN if self.fullscreen else 0
        surface = pygame.display.set_mode((0, 0) if self.fullscreen else self.size, flags)
        self.renderer = Renderer(surface)
        if isinstance(self.device, MouseInput):
            self.device.set_track(self.renderer.layout.track_px)

    @property
    def layout(self) -> Layout:
        assert self.renderer is not None
        return self.renderer.layout

    def _align(self, deadline_ns: int) -> int:
        """Shift of the publishing grid towards ``align_lead_ns`` before the server's tick."""
        tick = self.link.tick_phase_ns() if self.link is not None else 0
        if not tick:
            return 0  # no recent view: nothing to lock on
        return align_correction(deadline_ns, tick + VIEW_DELAY_NS, int(round(1e9 / self.rate_hz)),
                                self.align_lead_ns, gain=0.1)

    def _sample(self, now_ns: int) -> float:
        x = self.device.position(now_ns)
        if self.recorder is not None:
            self.recorder.write(now_ns, x)
        return x

    # ------------------------------------------------------------------ the loop
    def handle_event(self, event) -> None:
        if event.type == pygame.QUIT:
            self._quit = True
            return
        if event.type == pygame.KEYDOWN:
            if event.key == pygame.K_q and (event.mod & pygame.KMOD_CTRL):
                self._quit = True
                return
            if event.key == pygame.K_F11:
                self.fullscreen = not self.fullscreen
                self._open_window()
                return
        self.device.handle_event(event)
        if event.type == pygame.MOUSEBUTTONDOWN and getattr(event, "button", 1) == 1 \
                and self.last is not None and self.last.screen == "questionnaire":
            value = hit_test(self.targets, event.pos)
            if value is not None:
                self.choose(value)

    def choose(self, value: int) -> None:
        """The participant picked option ``value`` (slot number, 0 = none): send it."""
        status = self.model.begin_answer(value, self._clock())
        if status is not None and self.link is not None:
            self.link.send_answer(status.question_id, status.choice)
            self.log(f"chronos-client: answered {'none' if value == 0 else f'ball {value}'}")

    def frame(self) -> Snapshot:
        """Process events, draw one frame and flip; returns the snapshot drawn."""
        assert self.renderer is not None
        for event in pygame.event.get():
            self.handle_event(event)
        now = self._clock()
        snap = self.model.snapshot(now, tracking=self.device.tracking)
        own_x = self.device.position(now)
        self.targets = self.renderer.draw(snap, own_x)
        pygame.display.flip()
        self.frames += 1
        if self.last is None or snap.screen != self.last.screen or snap.link != self.last.link:
            self._announce(snap)
            # The pointer would cover the ball it moves: hidden while moving, shown to answer.
            pygame.mouse.set_visible(snap.screen not in ("countdown", "trial"))
        self.last, self.last_own_x = snap, own_x
        self.screens_seen[snap.screen] = self.screens_seen.get(snap.screen, 0) + 1
        self._maybe_screenshot(snap, own_x, now)
        if snap.screen == "end":
            self._end_since = self._end_since or now
        else:
            self._end_since = None
        return snap

    def _announce(self, snap: Snapshot) -> None:
        prev = self.last
        if prev is None or snap.link != prev.link:
            self.log(f"chronos-client: link {snap.link}")
        if prev is None or snap.screen != prev.screen:
            extra = ""
            if snap.screen == "rejected":
                extra = f": {snap.admission} — {snap.admission_message or ''}"
            elif snap.trial_index is not None and snap.screen in ("countdown", "trial"):
                extra = f" (trial {snap.trial_index + 1}{'/' + str(snap.n_trials) if snap.n_trials else ''})"
            self.log(f"chronos-client: screen {snap.screen}{extra}")

    def _maybe_screenshot(self, snap: Snapshot, own_x: float, now: int) -> None:
        if self.screenshot_dir is None:
            return
        if self._screen_since is None or self._screen_since[0] != snap.screen:
            self._screen_since = (snap.screen, now)
        if snap.screen in self.screenshots or now - self._screen_since[1] < self.screenshot_delay_ns:
            return
        self.save_screenshot(snap.screen, snap, own_x)

    def save_screenshot(self, name: str, snap: Snapshot | None = None, own_x: float | None = None) -> Path:
        """Save the current window as ``<name>.png`` and the snapshot drawn as ``<name>.json``."""
        assert self.renderer is not None and self.screenshot_dir is not None
        snap = snap or self.last
        self.screenshot_dir.mkdir(parents=True, exist_ok=True)
        path = self.screenshot_dir / f"{name}.png"
        pygame.image.save(self.renderer.surface, str(path))
        lay = self.layout
        meta = {"screen": snap.screen if snap else None, "link": snap.link if snap else None,
                "tick": snap.tick if snap else None,
                "balls": [list(b) for b in snap.balls] if snap else [], "n_rows": snap.n_rows if snap else 0,
                "own_x": own_x if own_x is not None else self.last_own_x,
                "width": lay.width, "height": lay.height,
                "targets": [[v, list(r)] for v, r in self.targets]}
        (self.screenshot_dir / f"{name}.json").write_text(json.dumps(meta, indent=1))
        self.screenshots[name] = path
        return path

    def should_stop(self) -> bool:
        now = self._clock()
        if self._quit:
            return True
        if self.max_seconds is not None and now - self._t0 > self.max_seconds * 1e9:
            return True
        if self.exit_after_end_s is not None and self._end_since is not None \
                and now - self._end_since > self.exit_after_end_s * 1e9:
            return True
        return False

    def run(self) -> int:
        """Loop at the display rate until :meth:`should_stop`; returns the exit code
        (0 = the session ended or the window was closed, 3 = rejected by the server)."""
        assert self._pygame_clock is not None
        while not self.should_stop():
            self.frame()
            self._pygame_clock.tick(self.fps)
        return 3 if self.last is not None and self.last.screen == "rejected" else 0
