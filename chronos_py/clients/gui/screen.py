"""Drawing the participant's screen with pygame-ce (display and font modules only).

Geometry (:class:`Layout`, pure arithmetic, shared by drawing, the mouse mapping and the
questionnaire's hit test): a status bar on top (participant, trial state, connection), a footer
with the instruction, and between them one horizontal row per ball — the view's orange balls in
slot order (slot s on row s, from the top), then the participant's own blue ball on the bottom
row. x in [-5, 5] maps linearly onto the track ``[track_left, track_right]`` pixels.

:class:`Renderer` draws a :class:`~chronos_py.clients.gui.state.Snapshot`; ``draw`` returns the
clickable targets of the questionnaire (``[(option value, pygame.Rect)]``) for :func:`hit_test`.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
import pygame  # noqa: E402

from chronos_py.wire.messages import X_LIMIT  # noqa: E402

from .state import Snapshot  # noqa: E402

__all__ = ["Layout", "Renderer", "hit_test", "COLORS", "init_pygame"]

COLORS = {
    "background": (244, 244, 240),
    "bar": (40, 44, 52),
    "bar_text": (235, 235, 235),
    "text": (30, 30, 30),
    "muted": (110, 110, 110),
    "track": (200, 200, 196),
    "countdown": (222, 222, 216),
    "own": (30, 100, 230),        # the participant's own ball: blue
    "other": (245, 140, 20),      # the view's balls: orange
    "connected": (60, 180, 75),
    "connecting": (230, 170, 0),
    "lost": (220, 50, 40),
    "ended": (150, 150, 150),
    "button": (225, 225, 220),
    "button_border": (90, 90, 90),
    "selected": (20, 20, 20),
    "error_bg": (120, 20, 20),
}


def init_pygame() -> None:
    """Initialise only the display and font modules (``pygame.init()`` would also open audio)."""
    pygame.display.init()
    pygame.font.init()


@dataclass(frozen=True)
class Layout:
    """Pixel geometry of a ``width`` × ``height`` window (see the module docstring)."""

    width: int
    height: int

    @property
    def bar_h(self) -> int:
        return max(36, self.height // 14)

    @property
    def footer_h(self) -> int:
        return max(40, self.height // 10)

    @property
    def track_left(self) -> int:
        return max(30, self.width // 16)

    @property
    def track_right(self) -> int:
        return self.width - self.track_left

    @property
    def track_px(self) -> tuple[int, int]:
        return self.track_left, self.track_right

    def x_to_px(self, x: float) -> int:
        """Screen units (clipped to [-5, 5]) -> pixel column."""
        x = min(X_LIMIT, max(-X_LIMIT, float(x)))
        return int(round(self.track_left + (x + X_LIMIT) / (2 * X_LIMIT) * (self.track_right - self.track_left)))

    def rows_y(self, n_orange: int) -> tuple[list[int], int]:
        """(pixel rows of the orange slots 1..n_orange, pixel row of the own ball)."""
        top = self.bar_h + 16
        bottom = self.height - self.footer_h - 16
        n = n_orange + 1
        step = (bottom - top) / n
        ys = [int(round(top + step * (i + 0.5))) for i in range(n)]
        return ys[:-1], ys[-1]

    def radius(self, n_orange: int) -> int:
        step = (self.height - self.bar_h - self.footer_h - 32) / (n_orange + 1)
        return int(max(8, min(28, step * 0.3)))

    def none_button(self, n_orange: int) -> pygame.Rect:
        """The questionnaire's "none" button, on the own ball's row (below the slot rows)."""
        w = max(160, self.width // 6)
        h = max(36, min(self.footer_h, 2 * self.radius(n_orange) + 12))
        rect = pygame.Rect(0, 0, w, h)
        rect.center = (self.width // 2, self.rows_y(n_orange)[1])
        return rect


def hit_test(targets: list[tuple[int, pygame.Rect]], pos: tuple[int, int]) -> int | None:
    """The option value whose target contains ``pos`` (pixels), or None."""
    for value, rect in targets:
        if rect.collidepoint(pos):
            return value
    return None


_TITLES = {
    "connecting": "Connecting",
    "rejected": "Cannot take part",
    "waiting": "Waiting for the others",
    "countdown": "Get ready",
    "trial": "Trial",
    "rest": "Rest",
    "questionnaire": "Question",
    "end": "Finished",
}


class Renderer:
    """Draws snapshots onto ``surface`` (the display surface, or any Surface for tests)."""

    def __init__(self, surface: pygame.Surface):
        self.surface = surface
        self._fonts: dict[int, pygame.font.Font] = {}

    def font(self, size: int) -> pygame.font.Font:
        f = self._fonts.get(size)
        if f is None:
            f = self._fonts[size] = pygame.font.Font(None, size)
        return f

    @property
    def layout(self) -> Layout:
        w, h = self.surface.get_size()
        return Layout(w, h)

    # ------------------------------------------------------------------ pieces
    def _text(self, text: str, size: int, color, center=None, topleft=None, midleft=None, midright=None):
        img = self.font(size).render(text, True, color)
        rect = img.get_rect()
        if center is not None:
            rect.center = center
        elif topleft is not None:
            rect.topleft = topleft
        elif midleft is not None:
            rect.midleft = midleft
        elif midright is not None:
            rect.midright = midright
        self.surface.blit(img, rect)
        return rect

    def _wrapped(self, text: str, size: int, color, center_x: int, top: int, max_w: int) -> int:
        """Draw ``text`` word-wrapped to ``max_w`` pixels, centred; returns the bottom y."""
        font = self.font(size)
        lines, line = [], ""
        for word in text.split():
            trial = f"{line} {word}".strip()
            if font.size(trial)[0] > max_w and line:
                lines.append(line)
                line = word
            else:
                line = trial
        if line:
            lines.append(line)
        y = top
        for ln in lines:
            r = self._text(ln, size, color, center=(center_x, y + font.get_linesize() // 2))
            y = r.bottom + 2
        return y

    def _bar(self, snap: Snapshot) -> None:
        lay = self.layout
        pygame.draw.rect(self.surface, COLORS["bar"], (0, 0, lay.width, lay.bar_h))
        size = int(lay.bar_h * 0.55)
        title = _TITLES.get(snap.screen, snap.screen)
        if snap.screen in ("countdown", "trial", "rest", "questionnaire") and snap.trial_index is not None:
            n = f" of {snap.n_trials}" if snap.n_trials else ""
            title = f"{title} — trial {snap.trial_index + 1}{n}"
        self._text(f"Participant {snap.participant}   ·   {title}", size, COLORS["bar_text"],
                   midleft=(12, lay.bar_h // 2))
        label = {"connected": "connected", "connecting": "connecting…",
                 "lost": "server lost — reconnecting…", "ended": "session closed"}[snap.link]
        r = self._text(label, size, COLORS["bar_text"], midright=(lay.width - 12, lay.bar_h // 2))
        pygame.draw.circle(self.surface, COLORS[snap.link], (r.left - 14, lay.bar_h // 2), max(5, lay.bar_h // 5))

    def _footer(self, text: str, color=None) -> None:
        """Set the footer line (drawn once at the end of ``draw``; the last call wins)."""
        self._footer_line = (text, color)

    def _draw_footer(self, text: str, color=None) -> None:
        lay = self.layout
        self._text(text, max(18, lay.footer_h // 2), color or COLORS["muted"],
                   center=(lay.width // 2, lay.height - lay.footer_h // 2))

    def _tracks_and_balls(self, n_orange: int, balls, own_x: float | None, own_y: int | None = None) -> None:
        lay = self.layout
        ys, row_y = lay.rows_y(n_orange)
        own_y = row_y if own_y is None else own_y
        rad = lay.radius(n_orange)
        for y in ys + [own_y]:
            pygame.draw.line(self.surface, COLORS["track"], (lay.track_left, y), (lay.track_right, y), 2)
        for slot, x in balls:
            if 1 <= slot <= n_orange:
                pygame.draw.circle(self.surface, COLORS["other"], (lay.x_to_px(x), ys[slot - 1]), rad)
        if own_x is not None:
            pygame.draw.circle(self.surface, COLORS["own"], (lay.x_to_px(own_x), own_y), rad)

    def _big(self, text: str, y_frac: float = 0.42, size_frac: float = 0.09, color=None) -> None:
        lay = self.layout
        return self._wrapped(text, max(24, int(lay.height * size_frac)), color or COLORS["text"],
                             lay.width // 2, int(lay.height * y_frac), lay.width - 2 * lay.track_left)

    # ------------------------------------------------------------------ screens
    def draw(self, snap: Snapshot, own_x: float) -> list[tuple[int, pygame.Rect]]:
        """Draw ``snap`` with the own ball at ``own_x`` (screen units); returns click targets."""
        lay = self.layout
        self.surface.fill(COLORS["background"])
        targets: list[tuple[int, pygame.Rect]] = []
        self._footer_line = None
        n_orange = max(snap.n_rows, max((s for s, _ in snap.balls), default=0))
        sc = snap.screen
        if sc == "connecting":
            self._big(f"Connecting to the server{' at ' + snap.endpoint if snap.endpoint else ''}…", 0.35, 0.06)
            detail = "Please wait: the experiment starts when everyone is connected."
            if snap.connect_attempts > 1:
                detail = f"No server yet (attempt {snap.connect_attempts}); retrying every second."
            self._big(detail, 0.50, 0.04, COLORS["muted"])
            self._tracks_and_balls(0, (), own_x, int(lay.height * 0.72))
        elif sc == "rejected":
            self.surface.fill(COLORS["error_bg"])
            head = {"unknown_participant": f"Participant number {snap.participant} is not part of this session.",
                    "taken": f"Participant number {snap.participant} is already in use on another computer.",
                    "several_sessions": "Several sessions are running on this server."
                    }.get(snap.admission or "", "This computer cannot take part.")
            bottom = self._big(head, 0.30, 0.06, (255, 255, 255))
            if snap.admission_message:
                self._wrapped(snap.admission_message, max(18, lay.height // 26), (255, 230, 230),
                              lay.width // 2, bottom + 20, lay.width - 2 * lay.track_left)
            self._footer("Please call the experimenter.", (255, 255, 255))
        elif sc == "waiting":
            n = ""
            if snap.present is not None and snap.expected:
                n = f" ({snap.present} of {snap.expected} here)"
            self._big(f"Waiting for the other participants{n}…", 0.32, 0.06)
            self._tracks_and_balls(0, (), own_x, int(lay.height * 0.68))
            self._footer("You can try your hand: the blue ball follows it.")
        elif sc in ("countdown", "trial"):
            if snap.admission == "late_join" and not snap.balls:
                self._big("You joined during a trial.", 0.30, 0.06)
                self._big("Please wait: you take part from the next one.", 0.45, 0.045, COLORS["muted"])
                self._tracks_and_balls(0, (), own_x, int(lay.height * 0.68))
            elif snap.instruction == "rest":
                self._big("Please rest your hand during this trial.", 0.38, 0.07)
                self._footer("Keep your hand still; the next trial will tell you when to move.")
            else:
                if sc == "countdown":
                    # A large light count behind the rows: readable around the balls, hiding none.
                    secs = math.ceil(snap.remaining_s) if snap.remaining_s is not None else None
                    play_h = lay.height - lay.bar_h - lay.footer_h
                    img = self.font(max(60, int(play_h * 1.0))).render(str(secs) if secs else "Get ready",
                                                                      True, COLORS["countdown"])
                    centre = (lay.width // 2, lay.bar_h + play_h // 2 + play_h // 20)
                    self.surface.blit(img, img.get_rect(center=centre))
                    self._footer("Get ready to move your hand left and right.")
                else:
                    self._footer("Move smoothly left and right, in time with the others.")
                self._tracks_and_balls(n_orange, snap.balls, own_x)
            if snap.admission == "late_join":
                self._footer("Late join: you play from the next trial.", COLORS["lost"])
        elif sc == "rest":
            self._big("Rest.", 0.30, 0.09)
            nxt = "The next trial starts soon."
            if snap.remaining_s is not None and snap.remaining_s > 0:
                nxt = f"The next trial starts in {math.ceil(snap.remaining_s)} s."
            self._big(nxt, 0.50, 0.05, COLORS["muted"])
        elif sc == "questionnaire" and snap.prompt is not None:
            targets = self._questionnaire(snap)
        elif sc == "end":
            self._big("The session is over.", 0.33, 0.08)
            self._big("Thank you for taking part!", 0.52, 0.06, COLORS["muted"])
        if not snap.tracking and sc in ("waiting", "countdown", "trial"):
            self._footer("No hand detected: hold your hand above the sensor.", COLORS["lost"])
        if self._footer_line is not None:
            self._draw_footer(*self._footer_line)
        if snap.link == "lost" and sc not in ("connecting", "rejected", "end"):
            self._lost_panel()
        self._bar(snap)
        return targets

    def _lost_panel(self) -> None:
        """A notice over the (frozen) screen while the server is away."""
        lay = self.layout
        size = max(20, lay.height // 22)
        lines = ["Connection to the server lost.", "Reconnecting by itself — please wait."]
        imgs = [self.font(size).render(t, True, (255, 255, 255)) for t in lines]
        w = max(i.get_width() for i in imgs) + 48
        h = sum(i.get_height() for i in imgs) + 32
        panel = pygame.Rect(0, 0, w, h)
        panel.center = (lay.width // 2, (lay.bar_h + lay.height - lay.footer_h) // 2)
        pygame.draw.rect(self.surface, COLORS["lost"], panel, border_radius=10)
        y = panel.top + 16
        for img in imgs:
            self.surface.blit(img, img.get_rect(midtop=(panel.centerx, y)))
            y += img.get_height()

    def _questionnaire(self, snap: Snapshot) -> list[tuple[int, pygame.Rect]]:
        lay = self.layout
        prompt, answer = snap.prompt, snap.answer
        assert prompt is not None
        slot_opts = [o for o in prompt.options if o.value > 0]
        none_opts = [o for o in prompt.options if o.value == 0]
        n_orange = max([snap.n_rows] + [o.value for o in slot_opts])
        ys, _ = lay.rows_y(n_orange)
        rad = lay.radius(n_orange)
        self._text(prompt.text, max(20, lay.height // 24), COLORS["text"],
                   center=(lay.width // 2, lay.bar_h + 14 + lay.height // 48))
        chosen = answer.choice if answer is not None else None
        targets: list[tuple[int, pygame.Rect]] = []
        cx = lay.width // 2
        for o in slot_opts:
            y = ys[o.value - 1]
            pygame.draw.line(self.surface, COLORS["track"], (lay.track_left, y), (lay.track_right, y), 2)
            pygame.draw.circle(self.surface, COLORS["other"], (cx, y), rad)
            if chosen == o.value:
                pygame.draw.circle(self.surface, COLORS["selected"], (cx, y), rad + 6, 4)
            self._text(o.label, max(18, rad), COLORS["text"], midleft=(cx + rad + 16, y))
            # The whole row around the ball is clickable (a generous target).
            rect = pygame.Rect(0, 0, max(4 * rad, lay.width // 5), max(2 * rad + 8, 24))
            rect.center = (cx, y)
            targets.append((o.value, rect))
        for o in none_opts:
            btn = lay.none_button(n_orange)
            pygame.draw.rect(self.surface, COLORS["button"], btn, border_radius=8)
            pygame.draw.rect(self.surface, COLORS["selected"] if chosen == 0 else COLORS["button_border"],
                             btn, 4 if chosen == 0 else 2, border_radius=8)
            self._text(o.label, max(20, btn.height // 2), COLORS["text"], center=btn.center)
            targets.append((0, btn))
        status = "Click the ball you think was the virtual player, or the button if there was none."
        color = COLORS["muted"]
        if answer is not None:
            if not answer.acked:
                status, color = "Sending your answer…", COLORS["connecting"]
            elif answer.accepted:
                status, color = "Thank you — your answer was received.", COLORS["connected"]
            else:
                why = answer.reason or "no reason given"
                status, color = f"Answer not accepted ({why}): please choose again.", COLORS["lost"]
        self._text(status, max(16, lay.footer_h // 2 - 4), color,
                   center=(lay.width // 2, lay.height - lay.footer_h // 2 + 8))
        return targets
