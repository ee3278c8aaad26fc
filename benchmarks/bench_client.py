"""Participant client: 40 Hz publishing accuracy while the GUI draws, and the cost of a frame.

    python benchmarks/bench_client.py              # 20 s of publishing, 600 frames

1. Publisher: the client's :class:`FixedRatePublisher` (absolute deadlines on the monotonic clock)
   against the naive loop one writes first (``send(); time.sleep(period)``), both running at once
   for ``--seconds`` while the main thread draws trial frames at 60 fps (offscreen). Reported: the
   long-run rate (its error in ppm), interval p50/p99, and the ratio of the naive loop's rate error
   to ours.
2. Frame cost: drawing one trial screen (6 orange balls + the own ball, 1024×640, SDL dummy
   driver) against the baseline of filling and flipping the same surface, ms per frame.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import threading
import time

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import numpy as np  # noqa: E402
import pygame  # noqa: E402

from chronos_py.clients.gui.publisher import FixedRatePublisher  # noqa: E402
from chronos_py.clients.gui.screen import Renderer, init_pygame  # noqa: E402
from chronos_py.clients.gui.state import Snapshot  # noqa: E402

PERIOD_S = 0.025


def naive_loop(stamps: list[int], stop: threading.Event) -> None:
    while not stop.is_set():
        stamps.append(time.monotonic_ns())
        time.sleep(PERIOD_S)


def stats(stamps: list[int]) -> dict:
    t = np.asarray(stamps, dtype=np.int64)
    rate = (len(t) - 1) / ((t[-1] - t[0]) * 1e-9)
    iv = np.diff(t) * 1e-6
    return {"n": int(len(t)), "rate_hz": rate, "rate_error_ppm": (rate / 40.0 - 1) * 1e6,
            "interval_p50_ms": float(np.percentile(iv, 50)), "interval_p99_ms": float(np.percentile(iv, 99)),
            "interval_max_ms": float(iv.max())}


def snapshot(k: int) -> Snapshot:
    balls = tuple((s, 4.5 * np.sin(0.07 * k + s)) for s in range(1, 7))
    return Snapshot(screen="trial", link="connected", participant=3, balls=balls, n_rows=6,
                    trial_index=2, n_trials=26)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--frames", type=int, default=600)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    init_pygame()
    surf = pygame.display.set_mode((1024, 640))
    r = Renderer(surf)

    # ---- 1. publishing while drawing at 60 fps
    ours: list[int] = []
    naive: list[int] = []
    stop = threading.Event()
    th = threading.Thread(target=naive_loop, args=(naive, stop), daemon=True)
    clock = pygame.time.Clock()
    with FixedRatePublisher(lambda t: 0.0, lambda s, t, x: ours.append(t), rate_hz=40.0) as pub:
        th.start()
        t_end = time.monotonic() + args.seconds
        k = 0
        while time.monotonic() < t_end:
            r.draw(snapshot(k), 0.0)
            pygame.display.flip()
            k += 1
            clock.tick(60)
    stop.set()
    th.join()
    s_ours, s_naive = stats(ours), stats(naive)
    s_ours["missed"] = pub.missed

    # ---- 2. frame cost
    t0 = time.perf_counter()
    for i in range(args.frames):
        surf.fill((244, 244, 240))
        pygame.display.flip()
    base_ms = (time.perf_counter() - t0) / args.frames * 1e3
    t0 = time.perf_counter()
    for i in range(args.frames):
        r.draw(snapshot(i), 0.0)
        pygame.display.flip()
    draw_ms = (time.perf_counter() - t0) / args.frames * 1e3

    ratio = abs(s_naive["rate_error_ppm"]) / max(abs(s_ours["rate_error_ppm"]), 1e-9)
    result = {"machine": f"{platform.machine()} {os.cpu_count()} cores, Python {platform.python_version()}",
              "seconds": args.seconds, "frames_drawn_meanwhile": k, "fixed_rate": s_ours, "naive_sleep": s_naive,
              "rate_error_ratio_naive_over_ours": ratio, "frame_ms": draw_ms, "fill_flip_ms": base_ms}
    pygame.display.quit()
    if args.json:
        print(json.dumps(result, indent=1))
        return
    print(f"publisher over {args.seconds:g} s while drawing {k} frames:")
    for name, s in (("fixed-rate (ours)", s_ours), ("naive sleep", s_naive)):
        print(f"  {name:18s} {s['rate_hz']:.4f} Hz ({s['rate_error_ppm']:+.0f} ppm), interval p50 "
              f"{s['interval_p50_ms']:.2f} ms, p99 {s['interval_p99_ms']:.2f} ms, max {s['interval_max_ms']:.2f} ms")
    print(f"  rate error ratio naive/ours: {ratio:.0f}x   (missed deadlines: {pub.missed})")
    print(f"frame: {draw_ms:.3f} ms per trial frame vs {base_ms:.3f} ms fill+flip "
          f"(ratio {draw_ms / base_ms:.1f}x; budget at 60 Hz: 16.7 ms)")


if __name__ == "__main__":
    main()
