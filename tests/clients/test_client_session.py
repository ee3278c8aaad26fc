"""The participant client against a real server with synthetic neighbours (real Zenoh on loopback,
free ports, multicast scouting off), drawn offscreen (SDL dummy driver) and driven frame by frame.

* a whole short session: every screen (waiting, countdown, trial, questionnaire, end) saved as a
  PNG and checked — the balls are where the view of that tick (received by an independent raw
  Zenoh subscriber) puts them, the own ball is where the input device is; a click injected as a
  pygame event on a questionnaire ball sends that ball's slot and is acknowledged; the hand
  samples arrive at 40 Hz within 1 % (counted by the raw subscriber) while the GUI draws at 25 fps;
  a second client with the same number and one with a number outside the roster are refused;
* faults: joining while a trial runs (late join), the server killed (shown as lost) and started
  again on the same port (the client reconnects by itself).
"""

from __future__ import annotations

import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

os.environ["SDL_VIDEODRIVER"] = "dummy"
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import numpy as np  # noqa: E402
import pygame  # noqa: E402
import pytest  # noqa: E402
import zenoh  # noqa: E402

from chronos_py.clients.gui.app import ParticipantApp  # noqa: E402
from chronos_py.clients.gui.input_devices import RecordedInput, read_input_file, write_input_file  # noqa: E402
from chronos_py.clients.gui.link import ParticipantLink  # noqa: E402
from chronos_py.clients.gui.screen import COLORS, Layout, Renderer  # noqa: E402
from chronos_py.clients.gui.state import ClientModel  # noqa: E402
from chronos_py.wire import keys  # noqa: E402
from chronos_py.wire.codec import decode  # noqa: E402
from chronos_py.wire.messages import AnswerAck, ControlEvent, HandSample, QuestionnaireAnswer, View  # noqa: E402
from chronos_py.wire.zconfig import free_tcp_port, make_config  # noqa: E402

pytestmark = [pytest.mark.integration, pytest.mark.xdist_group("realtime")]

SESSION = None   # the links find the server's session on the router
PID = 3
SHOTS = Path(os.environ.get("CHRONOS_TEST_SCREENSHOTS", "")) if os.environ.get("CHRONOS_TEST_SCREENSHOTS") else None


# --------------------------------------------------------------------------- helpers
class Server:
    """chronos-server in its own process group (so its synthetic humans die with it)."""

    def __init__(self, port: int, *args: str):
        self.port = port
        cmd = [sys.executable, "-m", "chronos_py.cli.server", "--listen", f"tcp/127.0.0.1:{port}",
               "--no-multicast-scouting", *args]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                     stdin=subprocess.DEVNULL, start_new_session=True)
        self.lines: queue.Queue[str] = queue.Queue()
        self.output: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()
        self.endpoint = self._wait_listening()

    def _read(self):
        for line in self.proc.stdout:
            self.output.append(line)
            self.lines.put(line)

    def _wait_listening(self, timeout=30.0) -> str:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                line = self.lines.get(timeout=0.2)
            except queue.Empty:
                assert self.proc.poll() is None, "".join(self.output)
                continue
            if line.startswith("LISTENING "):
                self.session = self.lines.get(timeout=timeout).split()[1]   # "SESSION <id>" follows
                return line.split()[1]
        raise AssertionError("server did not print LISTENING:\n" + "".join(self.output))

    def kill(self):
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait(10)

    def stop(self):
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.kill()


class Spy:
    """An independent raw Zenoh subscriber on one participant's keys (client mode)."""

    def __init__(self, endpoint: str, session: str, pid: int = PID):
        # The server prints LISTENING as it starts its router: retry until the router answers.
        end = time.monotonic() + 15
        while True:
            try:
                self.z = zenoh.open(make_config("client", connect=[endpoint], multicast_scouting=False))
                break
            except Exception:
                if time.monotonic() > end:
                    raise
                time.sleep(0.1)
        self.views: dict[int, View] = {}
        self.hands: list[tuple[int, HandSample]] = []
        self.answers: list[QuestionnaireAnswer] = []
        self.acks: list[AnswerAck] = []
        self.controls: list[ControlEvent] = []
        self._subs = [
            self.z.declare_subscriber(keys.view(session, pid), self._view),
            self.z.declare_subscriber(keys.hand(session, pid), self._hand),
            self.z.declare_subscriber(keys.answer(session, pid), self._answer),
            self.z.declare_subscriber(keys.ack(session, pid), self._ack),
            self.z.declare_subscriber(keys.control(session), self._control),
        ]

    def _view(self, s):
        v = decode(s.payload.to_bytes(), View)
        self.views[v.tick] = v

    def _hand(self, s):
        self.hands.append((time.monotonic_ns(), decode(s.payload.to_bytes(), HandSample)))

    def _answer(self, s):
        self.answers.append(decode(s.payload.to_bytes(), QuestionnaireAnswer))

    def _ack(self, s):
        self.acks.append(decode(s.payload.to_bytes(), AnswerAck))

    def _control(self, s):
        self.controls.append(decode(s.payload.to_bytes(), ControlEvent))

    def close(self):
        for sub in self._subs:
            sub.undeclare()
        self.z.close()


def _sine_file(path: Path, freq_hz=0.7, amp=4.0) -> Path:
    t = np.arange(0, 10.0, 0.005)
    return write_input_file(path, (t * 1e9).astype(np.int64), amp * np.sin(2 * np.pi * freq_hz * t))


def _link_factory(endpoint, pid=PID, instance=11, device="file", logs=None):
    def factory(model):
        return ParticipantLink(model, pid, SESSION,
                               lambda: make_config("client", connect=[endpoint], multicast_scouting=False),
                               instance=instance, device=device, log=(logs.append if logs is not None else print),
                               retry_s=0.25)
    return factory


def _color(surf, xy):
    return tuple(surf.get_at(xy))[:3]


def _check_balls_drawn(png: Path, meta: dict, spy_views: dict[int, View]):
    """The screenshot shows the balls of the view of the tick drawn, where that view puts them."""
    img = pygame.image.load(str(png))
    lay = Layout(meta["width"], meta["height"])
    view = spy_views.get(meta["tick"])
    assert view is not None, f"the spy never received tick {meta['tick']}"
    expected = sorted((b.slot, b.x) for b in view.balls)
    assert [tuple(b) for b in meta["balls"]] == expected  # JSON round-trips floats exactly
    assert expected, "a trial view with no ball"
    ys, own_y = lay.rows_y(meta["n_rows"])
    for slot, x in expected:
        assert _color(img, (lay.x_to_px(x), ys[slot - 1])) == COLORS["other"], (slot, x)
    assert _color(img, (lay.x_to_px(meta["own_x"]), own_y)) == COLORS["own"]


# --------------------------------------------------------------------------- the session
@pytest.fixture(scope="module")
def shots_dir(tmp_path_factory):
    d = SHOTS or tmp_path_factory.mktemp("client_screens")
    d.mkdir(parents=True, exist_ok=True)
    return d


def test_a_whole_session_on_screen(tmp_path, shots_dir):
    server = Server(free_tcp_port(), "--participants", "3", "--synthetic", "1-2", "--countdown", "2",
                    "--duration", "5", "--questionnaire", "--questionnaire-timeout", "8",
                    "--avatar", "naive", "--wait-timeout", "20")
    spy = Spy(server.endpoint, server.session)
    logs: list[str] = []
    others: list[ParticipantLink] = []
    try:
        device = RecordedInput(_sine_file(tmp_path / "sine.csv"))
        app = ParticipantApp(PID, device, _link_factory(server.endpoint, logs=logs), endpoint=server.endpoint,
                             size=(800, 500), screenshot_dir=shots_dir, screenshot_delay_s=0.15,
                             exit_after_end_s=None, log=logs.append)
        clicked = None
        rate_window = None
        phases_ms: list[float] = []
        with app:
            clock = pygame.time.Clock()
            deadline = time.monotonic() + 45
            while time.monotonic() < deadline:
                snap = app.frame()
                if snap.screen == "trial":
                    tick = app.link.tick_phase_ns()
                    if tick and time.monotonic_ns() - (rate_window or [time.monotonic_ns()])[0] > 2e9:
                        phases_ms.append(((app.publisher.next_deadline_ns - tick) % 25_000_000) * 1e-6)
                if snap.screen == "trial" and rate_window is None:
                    rate_window = [time.monotonic_ns(), None]
                if snap.screen != "trial" and rate_window is not None and rate_window[1] is None:
                    rate_window[1] = time.monotonic_ns()
                if snap.screen == "trial" and not others:
                    # Two refused clients: the same number again, and one outside the roster.
                    for pid, inst in ((PID, 99), (7, 98)):
                        m = ClientModel(pid)
                        others.append(_link_factory(server.endpoint, pid=pid, instance=inst)(m).start())
                if snap.screen == "questionnaire" and clicked is None and "questionnaire" in app.screenshots:
                    values = [v for v, _ in app.targets]
                    clicked = 2 if 2 in values else max(values)
                    rect = dict(app.targets)[clicked]
                    pygame.event.post(pygame.event.Event(pygame.MOUSEBUTTONDOWN, pos=rect.center, button=1))
                if clicked is not None and snap.answer is not None and snap.answer.acked \
                        and "questionnaire_answered" not in app.screenshots:
                    app.save_screenshot("questionnaire_answered")
                if snap.screen == "end" and "end" in app.screenshots:
                    break
                clock.tick(25)  # the GUI at 25 fps; hands must still go out at 40 Hz
            pub = app.publisher
        # ---- every screen was shown and saved
        for screen in ("waiting", "countdown", "trial", "questionnaire", "questionnaire_answered", "end"):
            assert screen in app.screenshots, (screen, sorted(app.screenshots), "\n".join(logs))
            img = pygame.image.load(str(app.screenshots[screen]))
            assert img.get_size() == (800, 500)
        # ---- the balls are where the views put them
        for screen in ("countdown", "trial"):
            meta = json.loads((shots_dir / f"{screen}.json").read_text())
            _check_balls_drawn(shots_dir / f"{screen}.png", meta, spy.views)
        # ---- the questionnaire click sent that ball's slot, and the server acknowledged it
        assert clicked is not None
        assert [a.choice for a in spy.answers][:1] == [clicked]
        assert any(a.accepted and a.question_id == spy.answers[0].question_id for a in spy.acks)
        meta = json.loads((shots_dir / "questionnaire_answered.json").read_text())
        img = pygame.image.load(str(shots_dir / "questionnaire_answered.png"))
        (rect,) = [r for v, r in meta["targets"] if v == clicked]
        cx, cy = rect[0] + rect[2] // 2, rect[1] + rect[3] // 2
        assert _color(img, (cx, cy)) == COLORS["other"]  # the clicked target is an orange ball
        # ---- the refused clients
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and not all(o.model.rejected for o in others):
            time.sleep(0.05)
        snaps = [o.model.snapshot(time.monotonic_ns()) for o in others]
        assert [s.screen for s in snaps] == ["rejected", "rejected"]
        assert [s.admission for s in snaps] == ["taken", "unknown_participant"]
        r = Renderer(pygame.Surface((800, 500)))
        for s, name in zip(snaps, ("rejected_taken", "rejected_unknown")):
            r.draw(s, 0.0)
            pygame.image.save(r.surface, str(shots_dir / f"{name}.png"))
            assert _color(r.surface, (5, r.layout.height // 2)) == COLORS["error_bg"]
        # ---- 40 Hz within 1 %, from what the raw subscriber received during the trial: the samples'
        # own sampling instants and sequence numbers (immune to the subscriber's own scheduling
        # delays on a loaded machine), every sample present (no gap), and the arrival count.
        assert rate_window is not None and rate_window[1] is not None
        t0, t1 = rate_window[0] + 500_000_000, rate_window[1] - 500_000_000
        assert t1 - t0 > 3e9
        mine = [(rt, h) for rt, h in spy.hands if h.instance == 11]
        window = [h for rt, h in mine if t0 <= rt < t1]
        seqs = np.array([h.seq for h in window])
        stamps = np.array([h.client_time_ns for h in window], dtype=np.int64)
        rate_tx = (seqs[-1] - seqs[0]) / ((stamps[-1] - stamps[0]) * 1e-9)
        rate_rx = len(window) / ((t1 - t0) * 1e-9)
        diag = (f"published {rate_tx:.3f} Hz, arrivals {rate_rx:.2f} Hz, missed {pub.missed}, max lateness "
                f"{pub.max_lateness_ns / 1e6:.1f} ms, load {os.getloadavg()}")
        print(diag)
        assert rate_tx == pytest.approx(40.0, rel=0.01), diag
        assert np.all(np.diff(seqs) == 1), diag  # nothing lost in transport while connected (BLOCK)
        assert rate_rx == pytest.approx(40.0, rel=0.05), diag
        all_seqs = [h.seq for _, h in mine]
        assert len(set(all_seqs)) == len(all_seqs)
        assert pub.sent >= len(mine) and app.frames < 0.8 * pub.sent  # drawn slower than published
        assert all(h.device == "file" and h.participant == PID for _, h in mine)
        # ---- tick alignment: the publishing grid locked 3 ms before the server's tick
        phases = np.array(phases_ms)
        assert len(phases) > 20
        lead = 25.0 - np.median(phases)
        assert 1.0 < lead < 5.0, np.percentile(phases, [5, 50, 95])
        assert np.percentile(phases, 90) - np.percentile(phases, 10) < 4.0
        for o in others:
            o.close()
        others.clear()
        server.proc.wait(timeout=20)  # the session is over: the server exits by itself
    finally:
        for o in others:
            o.close()
        spy.close()
        server.stop()
    assert server.proc.returncode == 0, "".join(server.output)


class _Driver:
    """Runs an app's frames until a condition holds (or fails with the client's log)."""

    def __init__(self, app, logs):
        self.app, self.logs = app, logs

    def until(self, pred, timeout):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            s = self.app.frame()
            if pred(s):
                return s
            time.sleep(0.03)
        raise AssertionError(f"timed out; last {self.app.last}\n" + "\n".join(self.logs))


def _wait_for_state(spy, state, timeout=20):
    end = time.monotonic() + timeout
    while time.monotonic() < end and not any(c.state == state for c in spy.controls):
        time.sleep(0.05)
    assert any(c.state == state for c in spy.controls), f"the server never entered {state!r}"


def test_server_loss_shown_and_reconnect_by_itself(tmp_path, shots_dir):
    shots_dir = shots_dir / "faults"
    port = free_tcp_port()
    # the restarted server keeps the session's id (as --resume does): a server under another id
    # is another session, which a client never joins by itself
    args = ("--participants", "3", "--synthetic", "1-2", "--countdown", "1", "--duration", "30",
            "--avatar", "none", "--wait-timeout", "20", "--session", "comeback")
    server = Server(port, *args)
    logs: list[str] = []
    try:
        device = RecordedInput(_sine_file(tmp_path / "sine.csv"))
        app = ParticipantApp(PID, device, _link_factory(server.endpoint, logs=logs), endpoint=server.endpoint,
                             size=(800, 500), exit_after_end_s=None, log=logs.append, screenshot_dir=shots_dir)
        with app:
            drive = _Driver(app, logs)
            drive.until(lambda s: s.screen == "trial" and s.balls, 25)
            # ---- the server dies: shown at once (its liveliness token goes), the client keeps running
            server.kill()
            t_kill = time.monotonic()
            drive.until(lambda s: s.link == "lost", 8)
            lost_after = time.monotonic() - t_kill
            app.save_screenshot("server_lost")
            img = pygame.image.load(str(shots_dir / "server_lost.png"))
            bar = [_color(img, (x, Layout(800, 500).bar_h // 2)) for x in range(400, 800)]
            assert COLORS["lost"] in bar
            sent_before = app.link.hand_sent
            # ---- the server comes back on the same port: the client reconnects by itself and plays on
            server = Server(port, *args)
            t_back = time.monotonic()
            drive.until(lambda s: s.link == "connected", 20)
            back_after = time.monotonic() - t_back
            drive.until(lambda s: s.screen == "trial" and s.balls and app.link.hand_sent > sent_before + 20, 25)
            app.save_screenshot("reconnected")
            assert app.publisher.send_errors == 0
            assert any("server gone" in ln for ln in logs) and any("server present" in ln for ln in logs)
        print(f"lost shown {lost_after:.2f} s after the kill; reconnected {back_after:.2f} s after the restart")
        assert lost_after < 4.0
    finally:
        server.stop()


def test_cli_end_to_end(tmp_path):
    """chronos-client as a subprocess: a participant plays a tiny session to its end (exit 0,
    screenshots of its screens), and one with a number outside the roster is refused (exit 3)."""
    server = Server(free_tcp_port(), "--participants", "2", "--synthetic", "1", "--countdown", "1",
                    "--duration", "2", "--avatar", "none", "--wait-timeout", "20")
    env = dict(os.environ, SDL_VIDEODRIVER="dummy")
    sine = _sine_file(tmp_path / "sine.csv")
    common = ["--connect", server.endpoint, "--no-multicast-scouting", "--input", f"file:{sine}",
              "--size", "640x400", "--linger", "1"]
    try:
        good = subprocess.Popen([sys.executable, "-m", "chronos_py.cli.client", "-p", "2", *common,
                                 "--screenshots", str(tmp_path / "shots"), "--max-seconds", "40",
                                 "--save-input", str(tmp_path / "saved.csv")],
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
        bad = subprocess.Popen([sys.executable, "-m", "chronos_py.cli.client", "-p", "9", *common,
                                "--max-seconds", "8"],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
        out_good, _ = good.communicate(timeout=60)
        out_bad, _ = bad.communicate(timeout=60)
    finally:
        server.stop()
    assert good.returncode == 0, out_good
    for line in ("connected as participant 2", "screen countdown", "screen trial", "screen end"):
        assert line in out_good, out_good
    assert "published" in out_good and "0 bad messages" in out_good
    assert {p.stem for p in (tmp_path / "shots").glob("*.png")} >= {"countdown", "trial", "end"}
    # --save-input wrote the published samples as a recorded input file, at 40 Hz, playing the sine
    t_ns, x = read_input_file(tmp_path / "saved.csv")
    assert np.median(np.diff(t_ns)) == pytest.approx(25e6, rel=0.02)
    assert x.max() > 3.5 and x.min() < -3.5
    assert bad.returncode == 3, out_bad
    assert "REJECTED" in out_bad and "not in this session" in out_bad
