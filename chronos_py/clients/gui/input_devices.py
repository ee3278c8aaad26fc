"""Input devices of the participant client, behind one small interface.

Every device turns a hand (or a mouse, keys, a file) into one horizontal position ``x`` in screen
units, ``[-X_LIMIT, X_LIMIT]`` = [-5, 5] as the original Chronos mapped the hand: the device's own
range is normalized to [-1, 1] and scaled by ``X_LIMIT``.

Interface (:class:`InputDevice`):

* ``handle_event(event)`` — called on the GUI thread with every pygame event (mouse and keyboard
  devices read their input from events; the others ignore them);
* ``position(now_ns) -> float`` — the current position, in [-5, 5]; **thread-safe**, called by the
  40 Hz publisher thread and by the renderer; ``now_ns`` is the monotonic clock
  (``time.monotonic_ns()``) of the caller;
* ``tracking`` — False while the device sees no hand (Leap Motion), for the status line;
* ``close()`` — release the device; every device is a context manager.

Devices: :class:`MouseInput` (default), :class:`KeyboardInput`, :class:`RecordedInput` (a CSV file
``time_ns,x``, written by :class:`InputRecorder` or :func:`write_input_file`), :class:`LeapInput`
(Ultraleap's Python bindings, module ``leap``; :class:`InputDeviceUnavailable` with a clear message
when they are not installed). :func:`make_device` builds one from a ``--input`` spec.
"""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from chronos_py.wire.messages import X_LIMIT

__all__ = [
    "InputDevice", "InputDeviceUnavailable", "MouseInput", "KeyboardInput", "RecordedInput",
    "LeapInput", "InputRecorder", "normalize", "write_input_file", "read_input_file", "make_device",
    "DEVICE_KINDS",
]

DEVICE_KINDS = ("mouse", "keyboard", "file", "leap")


class InputDeviceUnavailable(RuntimeError):
    """The requested device cannot be used here (missing bindings, no device, bad file)."""


def normalize(value: float, lo: float, hi: float) -> float:
    """Map ``value`` in the device range ``[lo, hi]`` linearly to ``[-X_LIMIT, X_LIMIT]``, clipped."""
    if not hi > lo:
        raise ValueError(f"device range must have hi > lo, got [{lo}, {hi}]")
    if not math.isfinite(value):
        return 0.0
    u = 2.0 * (value - lo) / (hi - lo) - 1.0
    return float(X_LIMIT * min(1.0, max(-1.0, u)))


@runtime_checkable
class InputDevice(Protocol):
    """What the client needs of an input device (see the module docstring)."""

    kind: str

    def handle_event(self, event: Any) -> None: ...

    def position(self, now_ns: int) -> float: ...

    @property
    def tracking(self) -> bool: ...

    def close(self) -> None: ...


class _DeviceBase:
    kind = "other"

    def handle_event(self, event: Any) -> None:  # noqa: D401 - default: ignore events
        return None

    @property
    def tracking(self) -> bool:
        return True

    def close(self) -> None:
        return None

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class MouseInput(_DeviceBase):
    """The mouse's horizontal position over the ball track (the default device).

    ``track_px = (left, right)``: the pixel columns of x = -5 and x = +5 (the renderer's track, so
    the blue ball sits under the pointer). Positions come from ``MOUSEMOTION`` / button events;
    the pointer's last position is held between events.
    """

    kind = "mouse"

    def __init__(self, track_px: tuple[int, int]):
        self.set_track(track_px)
        self._x = 0.0

    def set_track(self, track_px: tuple[int, int]) -> None:
        """Update the pixel extent of the track (after a resize / fullscreen switch)."""
        left, right = track_px
        if not right > left:
            raise ValueError(f"track must have right > left, got {track_px}")
        self._track = (float(left), float(right))

    def handle_event(self, event: Any) -> None:
        pos = getattr(event, "pos", None)
        if pos is not None and event.type in _mouse_event_types():
            self._x = normalize(float(pos[0]), *self._track)

    def position(self, now_ns: int) -> float:
        return self._x


def _mouse_event_types() -> tuple[int, ...]:
    import pygame

    return (pygame.MOUSEMOTION, pygame.MOUSEBUTTONDOWN, pygame.MOUSEBUTTONUP)


class KeyboardInput(_DeviceBase):
    """Left / right arrow keys (or A / D) move the ball at ``speed`` screen units per second.

    The position integrates the held direction over time (monotonic clock, ns), clipped to the
    track; the default 15 units/s lets a participant sweep the whole track (10 units) at about
    0.7 Hz, the natural hand frequencies of the literature (≈ 4.3 rad/s).
    """

    kind = "keyboard"

    def __init__(self, speed: float = 15.0, clock_ns=None):
        if not speed > 0:
            raise ValueError(f"keyboard speed must be > 0 units/s, got {speed}")
        self.speed = float(speed)
        self._clock = clock_ns or time.monotonic_ns
        self._lock = threading.Lock()
        self._x0 = 0.0
        self._t0_ns = self._clock()
        self._left = False
        self._right = False

    def _direction(self) -> int:
        return int(self._right) - int(self._left)

    def _x_at(self, now_ns: int) -> float:
        dt = max(0, now_ns - self._t0_ns) * 1e-9
        return float(min(X_LIMIT, max(-X_LIMIT, self._x0 + self._direction() * self.speed * dt)))

    def handle_event(self, event: Any) -> None:
        import pygame

        if event.type not in (pygame.KEYDOWN, pygame.KEYUP):
            return
        down = event.type == pygame.KEYDOWN
        with self._lock:
            now = self._clock()
            self._x0, self._t0_ns = self._x_at(now), now
            if event.key in (pygame.K_LEFT, pygame.K_a):
                self._left = down
            elif event.key in (pygame.K_RIGHT, pygame.K_d):
                self._right = down

    def position(self, now_ns: int) -> float:
        with self._lock:
            return self._x_at(now_ns)


# --------------------------------------------------------------------------- recorded input files
_HEADER = "time_ns,x"


def write_input_file(path: str | Path, time_ns: np.ndarray, x: np.ndarray) -> Path:
    """Write a recorded input file: CSV ``time_ns,x`` (time from any origin, x in [-5, 5])."""
    t = np.asarray(time_ns, dtype=np.int64)
    xs = np.asarray(x, dtype=float)
    if t.shape != xs.shape or t.ndim != 1 or t.size < 2:
        raise ValueError(f"need two 1-D arrays of equal length >= 2, got {t.shape} and {xs.shape}")
    path = Path(path)
    with path.open("w", encoding="utf-8") as f:
        f.write(_HEADER + "\n")
        for ti, xi in zip(t.tolist(), xs.tolist()):
            f.write(f"{ti},{xi:.6f}\n")
    return path


def read_input_file(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a recorded input file -> ``(time_ns, x)``, int64 and float arrays of shape (n,).

    Raises :class:`InputDeviceUnavailable` naming the file and line for any bad content: missing
    header, unparsable or non-finite numbers, x outside [-5, 5], times not increasing, < 2 rows.
    """
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError as err:
        raise InputDeviceUnavailable(f"input file {path}: cannot read ({err.strerror or err})") from None
    rows = [(i + 1, ln.strip()) for i, ln in enumerate(lines) if ln.strip() and not ln.lstrip().startswith("#")]
    if not rows or rows[0][1].replace(" ", "") != _HEADER:
        raise InputDeviceUnavailable(f"input file {path}: first line must be the header {_HEADER!r}")
    ts: list[int] = []
    xs: list[float] = []
    for lineno, ln in rows[1:]:
        parts = ln.split(",")
        try:
            if len(parts) != 2:
                raise ValueError(f"expected 2 columns, got {len(parts)}")
            t, x = int(parts[0]), float(parts[1])
        except ValueError as err:
            raise InputDeviceUnavailable(f"input file {path}, line {lineno}: {err}") from None
        if not math.isfinite(x) or abs(x) > X_LIMIT:
            raise InputDeviceUnavailable(
                f"input file {path}, line {lineno}: x={parts[1]} outside [-{X_LIMIT}, {X_LIMIT}]")
        if ts and t <= ts[-1]:
            raise InputDeviceUnavailable(f"input file {path}, line {lineno}: time_ns {t} not after {ts[-1]}")
        ts.append(t)
        xs.append(x)
    if len(ts) < 2:
        raise InputDeviceUnavailable(f"input file {path}: needs at least 2 samples, has {len(ts)}")
    return np.asarray(ts, dtype=np.int64), np.asarray(xs, dtype=float)


class RecordedInput(_DeviceBase):
    """Plays a recorded input file back, linearly interpolated, from the first call to ``position``.

    With ``loop=True`` (default) the recording repeats (period = its duration + one mean sample
    interval); otherwise the last position is held.
    """

    kind = "file"

    def __init__(self, path: str | Path, loop: bool = True):
        self.path = Path(path)
        t, self._x = read_input_file(self.path)
        self._t = (t - t[0]).astype(np.int64)
        self._period_ns = int(self._t[-1] + (self._t[-1] // max(1, len(self._t) - 1)))
        self.loop = loop
        self._start_ns: int | None = None
        self._lock = threading.Lock()

    def position(self, now_ns: int) -> float:
        with self._lock:
            if self._start_ns is None:
                self._start_ns = now_ns
            dt = now_ns - self._start_ns
        if self.loop:
            dt %= self._period_ns
        return float(np.interp(dt, self._t, self._x))


class InputRecorder:
    """Writes the published samples to a recorded input file (``--save-input``), flushing ~1/s."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._f = self.path.open("w", encoding="utf-8")
        self._f.write(_HEADER + "\n")
        self._last_flush = 0
        self._lock = threading.Lock()

    def write(self, time_ns: int, x: float) -> None:
        with self._lock:
            if self._f.closed:
                return
            self._f.write(f"{int(time_ns)},{float(x):.6f}\n")
            if time_ns - self._last_flush > 1_000_000_000:
                self._f.flush()
                self._last_flush = time_ns

    def close(self) -> None:
        with self._lock:
            if not self._f.closed:
                self._f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# --------------------------------------------------------------------------- Leap Motion
LEAP_HELP = (
    "Leap Motion input needs Ultraleap's Python bindings (module 'leap', "
    "https://github.com/ultraleap/leapc-python-bindings) and the Ultraleap tracking service "
    "(Gemini) running with a device plugged in. Install them on this computer, or use "
    "--input mouse / keyboard / file:PATH."
)


class LeapInput(_DeviceBase):
    """The index fingertip's x (mm, Ultraleap's tracking frame) of one hand, normalized.

    ``x_range_mm = (lo, hi)``: the fingertip x mapped to the track's ends (the original used the
    device's interaction box; Ultraleap's current SDK has none, so the range is explicit; the
    default ±150 mm is a comfortable forearm swing above the device). ``hand``: "right", "left"
    or "any" (the first hand seen). While no hand is tracked the last position is held and
    ``tracking`` is False.
    """

    kind = "leap"

    def __init__(self, x_range_mm: tuple[float, float] = (-150.0, 150.0), hand: str = "any"):
        try:
            import leap  # Ultraleap's bindings: optional, only on a lab PC with a device
        except ImportError as err:
            raise InputDeviceUnavailable(f"{LEAP_HELP} (import failed: {err})") from None
        if hand not in ("any", "left", "right"):
            raise ValueError(f"hand must be any/left/right, got {hand!r}")
        lo, hi = x_range_mm
        normalize(0.0, lo, hi)  # validates the range
        self.x_range_mm = (float(lo), float(hi))
        self.hand = hand
        self._x = 0.0
        self._tracking = False
        self.frames = 0
        self.errors = 0
        self.last_error: str | None = None
        device = self

        class _Listener(leap.Listener):
            def on_tracking_event(self, event):
                device._on_frame(event)

            def on_device_lost_event(self, event):
                device._tracking = False

            def on_connection_lost_event(self, event):
                device._tracking = False

            def on_error(self, error):
                device.errors += 1
                device.last_error = str(error)

        self._leap = leap
        self._connection = leap.Connection()
        self._connection.add_listener(_Listener())
        try:
            self._opened = self._connection.open()
            self._opened.__enter__()
            self._connection.set_tracking_mode(leap.TrackingMode.Desktop)
        except Exception as err:  # the service is not running, no device...
            raise InputDeviceUnavailable(f"{LEAP_HELP} (opening the connection failed: {err})") from None

    def _pick_hand(self, hands):
        for h in hands:
            kind = str(getattr(h, "type", "")).rsplit(".", 1)[-1].lower()
            if self.hand == "any" or kind == self.hand:
                return h
        return None

    def _on_frame(self, event) -> None:
        self.frames += 1
        h = self._pick_hand(list(getattr(event, "hands", []) or []))
        if h is None:
            self._tracking = False
            return
        x_mm = float(h.index.distal.next_joint.x)
        if not math.isfinite(x_mm):
            self.errors += 1
            return
        self._x = normalize(x_mm, *self.x_range_mm)
        self._tracking = True

    @property
    def tracking(self) -> bool:
        return self._tracking

    def position(self, now_ns: int) -> float:
        return self._x

    def close(self) -> None:
        opened, self._opened = getattr(self, "_opened", None), None
        if opened is not None:
            opened.__exit__(None, None, None)


# --------------------------------------------------------------------------- factory
def make_device(spec: str, track_px: tuple[int, int] = (40, 984), keyboard_speed: float = 15.0,
                leap_range_mm: tuple[float, float] = (-150.0, 150.0), leap_hand: str = "any"):
    """Build a device from a ``--input`` spec: ``mouse``, ``keyboard``, ``file:PATH``, ``leap``."""
    kind, _, arg = spec.partition(":")
    if kind == "mouse":
        return MouseInput(track_px)
    if kind == "keyboard":
        return KeyboardInput(speed=keyboard_speed)
    if kind == "file":
        if not arg:
            raise InputDeviceUnavailable("--input file:PATH needs a path (a CSV 'time_ns,x')")
        return RecordedInput(arg)
    if kind == "leap":
        return LeapInput(x_range_mm=leap_range_mm, hand=leap_hand)
    raise InputDeviceUnavailable(f"unknown input {spec!r}: use mouse, keyboard, file:PATH or leap")
