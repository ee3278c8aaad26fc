"""A participant who connects while a trial runs is told so (late join), on screen and console,
and plays from the next trial: an in-process coordinator (real Zenoh router on loopback, free port,
scouting off) driven trial by trial, synthetic neighbours (chronos-synth) in a subprocess, and the
client drawn offscreen."""

from __future__ import annotations

import os
import subprocess
import sys
import time

os.environ["SDL_VIDEODRIVER"] = "dummy"
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import pygame  # noqa: E402
import pytest  # noqa: E402

from chronos_py.clients.gui.app import ParticipantApp  # noqa: E402
from chronos_py.clients.gui.input_devices import RecordedInput, write_input_file  # noqa: E402
from chronos_py.clients.gui.link import ParticipantLink  # noqa: E402
from chronos_py.clients.gui.screen import COLORS, Layout  # noqa: E402
from chronos_py.server import Coordinator, TrialSpec  # noqa: E402
from chronos_py.wire import keys  # noqa: E402
from chronos_py.wire.zconfig import free_tcp_port, make_config  # noqa: E402

pytestmark = pytest.mark.integration

PID = 3


def _footer_colours(surface, lay: Layout) -> set:
    return {tuple(surface.get_at((x, y)))[:3] for x in range(0, lay.width, 2)
            for y in range(lay.height - lay.footer_h, lay.height)}


def test_late_join_is_told_and_plays_from_the_next_trial(tmp_path):
    import numpy as np

    port = free_tcp_port()
    ep = f"tcp/127.0.0.1:{port}"
    t = np.arange(0, 10.0, 0.005)
    sine = write_input_file(tmp_path / "sine.csv", (t * 1e9).astype(np.int64), 4 * np.sin(2 * np.pi * 0.7 * t))
    logs: list[str] = []
    synth = None
    with Coordinator(session=keys.DEFAULT_SESSION, roster={1, 2, 3},
                     zenoh_config=make_config("router", [ep], [], multicast_scouting=False)) as coord:
        try:
            synth = subprocess.Popen([sys.executable, "-m", "chronos_py.cli.synth", "--participants", "1-2",
                                      "--connect", ep, "--no-multicast-scouting"],
                                     stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
            end = time.monotonic() + 20
            while time.monotonic() < end and coord.present() != {1, 2}:
                time.sleep(0.05)
            assert coord.present() == {1, 2}
            coord.apply_trial(TrialSpec(participants=(1, 2), graph="complete", trial_index=0))
            coord.set_state("trial", 0, n_trials=2)

            def link_factory(model):
                return ParticipantLink(model, PID, keys.DEFAULT_SESSION,
                                       lambda: make_config("client", connect=[ep], multicast_scouting=False),
                                       instance=5, device="file", log=logs.append, retry_s=0.25)

            app = ParticipantApp(PID, RecordedInput(sine), link_factory, endpoint=ep, size=(800, 500),
                                 exit_after_end_s=None, log=logs.append, screenshot_dir=tmp_path,
                                 screenshot_delay_s=1e6)
            lay = Layout(800, 500)
            with app:
                def until(pred, timeout):
                    end = time.monotonic() + timeout
                    while time.monotonic() < end:
                        s = app.frame()
                        if pred(s):
                            return s
                        time.sleep(0.03)
                    raise AssertionError(f"timed out; last {app.last}\n" + "\n".join(logs))

                # ---- joined during trial 0: told so, no balls (not part of this trial)
                s = until(lambda s: s.admission == "late_join" and s.screen == "trial", 10)
                for _ in range(10):
                    app.frame()
                    time.sleep(0.03)
                s = app.last
                assert s.screen == "trial" and s.trial_index == 0 and s.balls == ()
                app.save_screenshot("late_join")
                assert COLORS["lost"] in _footer_colours(app.renderer.surface, lay)  # the red notice
                assert any("joined during a trial" in ln for ln in logs)
                # ---- the next trial includes participant 3: balls, no notice
                coord.apply_trial(TrialSpec(participants=(1, 2, 3), graph="complete", trial_index=1))
                coord.set_state("countdown", 1, coord.now_ns() + 1_000_000_000, n_trials=2)
                until(lambda s: s.screen == "countdown" and s.trial_index == 1, 5)
                time.sleep(1.0)
                coord.set_state("trial", 1, n_trials=2)
                s = until(lambda s: s.screen == "trial" and s.trial_index == 1 and len(s.balls) == 2, 10)
                assert s.admission != "late_join"
                app.frame()
                app.save_screenshot("next_trial")
                assert COLORS["lost"] not in _footer_colours(app.renderer.surface, lay)
                img = pygame.image.load(str(tmp_path / "next_trial.png"))
                ys, _ = lay.rows_y(app.last.n_rows)
                row = [tuple(img.get_at((x, ys[0])))[:3] for x in range(lay.width)]
                assert COLORS["other"] in row
                coord.set_state("end")
                until(lambda s: s.screen == "end", 5)
        finally:
            if synth is not None:
                synth.terminate()
                try:
                    synth.wait(10)
                except subprocess.TimeoutExpired:
                    synth.kill()
