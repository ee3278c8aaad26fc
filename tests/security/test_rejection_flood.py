"""A flood of refused input costs the recording a fixed amount: the first few rejections per
participant and kind in full on /rejected, then at most one /rejected_counts record per second
(chronos_py.server.rejections), with real Zenoh on loopback and the real MCAP file read back."""

from __future__ import annotations

import json
import threading
import time

import pytest
import zenoh

from chronos_py.server.rejections import FULL_PER_KIND, RejectionBook
from chronos_py.wire import keys
from chronos_py.wire.zconfig import free_tcp_port
from deploy_helpers import client_config, start_server, start_synth, stop_all

pytestmark = pytest.mark.integration

SESSION = "flood"
FLOOD_HZ = 1000
FLOOD_S = 3.0


def test_book_records_the_first_in_full_then_one_summary_per_second():
    book = RejectionBook(full_per_kind=3, summary_every_ns=1_000_000_000, max_tracked=2)
    full, summaries = [], []
    for i in range(2500):                                   # 1000/s for 2.5 s on two kinds
        t = i * 1_000_000
        for kind in ("malformed_json", "invalid"):
            f, s = book.add(1, kind, "chronos/s/hand/1", f"bad {i}", t)
            full.append(f)
            summaries += s
    summaries += book.flush(2_500_000_000)
    assert sum(full) == 6                                   # 3 per kind in full
    per_kind = {k: [s for s in summaries if s.kind == k] for k in ("malformed_json", "invalid")}
    for k, recs in per_kind.items():
        assert len(recs) == 3                               # t = 1 s, 2 s, and the end
        assert sum(r.count for r in recs) == 2500 - 3
        assert recs[-1].total == 2500 and recs[-1].detail == "bad 2499"
        assert all(r.participant == 1 for r in recs)
    # participants beyond max_tracked share one entry (None)
    for pid in (2, 3, 4):
        book.add(pid, "invalid", f"chronos/s/hand/{pid}", "x", 3_000_000_000)
    assert set(book.by_participant()) == {1, 2, None}


def _session(tmp_path, name: str, flood: bool) -> tuple[dict, int, float]:
    """One free session with one synthetic participant; with ``flood`` a second sender puts
    1000 refused payloads per second on participant 1's own key for FLOOD_S seconds."""
    rec_dir = tmp_path / name
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    server, _ = start_server(["--session", SESSION, "--participants", "1", "--countdown", "0", "--duration", "7",
                              "--wait-timeout", "20", "--record", str(rec_dir), "--listen", ep])
    procs = [server]
    sent, flood_s = 0, 0.0
    try:
        procs.append(start_synth(1, ep, ["--duration", "30", "--session", SESSION]))
        time.sleep(2.5)                                     # the trial is running
        if flood:
            with zenoh.open(client_config(ep)) as z:
                pub = z.declare_publisher(keys.hand(SESSION, 1))
                time.sleep(0.3)
                t0 = time.monotonic()
                while (el := time.monotonic() - t0) < FLOOD_S:
                    while sent < el * FLOOD_HZ:
                        # alternately not JSON and JSON of the wrong shape: two kinds
                        pub.put(b"{not json" if sent % 2 else json.dumps({"v": 1, "flood": sent}).encode())
                        sent += 1
                    time.sleep(0.001)
                flood_s = time.monotonic() - t0
        out, err = server.communicate(timeout=60)
        assert server.returncode == 0, err
    finally:
        stop_all(procs)
    (path,) = rec_dir.glob("*.mcap")
    from mcap.reader import make_reader

    raw: dict[str, list[bytes]] = {}
    log_ns: dict[str, list[int]] = {}
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            raw.setdefault(channel.topic, []).append(message.data)
            log_ns.setdefault(channel.topic, []).append(message.log_time)
    return {"raw": raw, "log_ns": log_ns, "size": path.stat().st_size, "out": out}, sent, flood_s


def test_flood_grows_the_recording_by_a_few_kb_per_second(tmp_path):
    base, _, _ = _session(tmp_path, "base", flood=False)
    hit, sent, flood_s = _session(tmp_path, "flood", flood=True)
    assert sent >= 0.95 * FLOOD_HZ * FLOOD_S and flood_s < FLOOD_S + 1
    raw = hit["raw"]
    full = [json.loads(d) for d in raw.get("/rejected", [])]
    counts = [json.loads(d) for d in raw.get("/rejected_counts", [])]
    kinds = {r["kind"] for r in full}
    assert kinds == {"malformed_json", "invalid"}
    assert len(full) == FULL_PER_KIND * len(kinds)
    assert 0 < len(counts) <= len(kinds) * (FLOOD_S + 3)    # at most one per kind per second (+ the end)
    refused = len(full) + sum(c["count"] for c in counts)
    assert refused >= 0.9 * sent                            # every refused payload counted (puts may drop)
    for k in kinds:                                         # the running totals add up
        assert max(c["total"] for c in counts if c["kind"] == k) == FULL_PER_KIND + sum(
            c["count"] for c in counts if c["kind"] == k)
    summary_bytes = sum(len(d) for d in raw.get("/rejected_counts", []))
    full_bytes = sum(len(d) for d in raw.get("/rejected", []))
    growth_per_s = (hit["size"] - base["size"]) / flood_s
    print(f"\nflood: {sent} refused puts in {flood_s:.2f} s; /rejected {len(full)} records {full_bytes} B, "
          f"/rejected_counts {len(counts)} records {summary_bytes} B ({summary_bytes / flood_s:.0f} B/s); "
          f"file {base['size']} B without, {hit['size']} B with the flood: {growth_per_s:+.0f} B/s of flood")
    assert summary_bytes / flood_s < 1024                   # uncompressed, per second of flood
    assert growth_per_s < 4096                              # the file, compressed, full records included
    # the session went on: the participant's own samples kept arriving through the flood
    t0, t1 = min(c["first_ns"] for c in counts), max(c["last_ns"] for c in counts)
    during = [t for t in hit["log_ns"]["/hand"] if t0 <= t <= t1]
    assert t1 - t0 > 0.8 * FLOOD_S * 1e9
    assert len(during) >= 0.8 * 40 * (t1 - t0) / 1e9
    assert "ticks=" in hit["out"] and "missed_deadlines=" in hit["out"]
    assert f"rejected inputs: {refused} (" in hit["out"] and f"{len(full)} recorded in full on /rejected" in hit["out"]
