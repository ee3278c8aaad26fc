"""chronos-analyze on what a lab hands it by mistake, and the report's small-sample honesty."""

from __future__ import annotations

import json
import re
import subprocess
import sys

from chronos_py.cli import analyze


def test_empty_or_non_mcap_file_exits_2_with_one_line(tmp_path):
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    text = tmp_path / "notes.mcap"
    text.write_text("trial 1: fine\n")
    for path, words in ((empty, "empty"), (text, "not an MCAP recording")):
        res = subprocess.run([sys.executable, "-m", "chronos_py.cli.analyze", str(path),
                              "--out", str(tmp_path / "out")], capture_output=True, text=True,
                             timeout=120)
        lines = res.stderr.strip().splitlines()
        assert res.returncode == 2 and len(lines) == 1, res.stderr
        assert words in lines[0] and str(path) in lines[0] and "truncated" not in lines[0]
        assert "Warning" not in res.stderr and res.stdout == ""
        assert not (tmp_path / "out").exists()  # no empty report


def test_a_recording_without_trials_exits_2(tmp_path, capsys):
    from chronos_py.recording import Recorder
    from chronos_py.wire.messages import ControlEvent

    path = tmp_path / "stub.mcap"
    with Recorder(path, session_id="stub", flush_interval_s=0) as rec:  # a failed start's stub
        rec.write("/control", ControlEvent(state="waiting", server_time_ns=1), 1)
    assert analyze.main([str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no trial recorded" in err[0]


def test_a_stub_next_to_a_real_session_is_left_out(short_recording, tmp_path, capsys):
    from chronos_py.recording import Recorder

    folder = tmp_path / "rec"
    folder.mkdir()
    (folder / "a.mcap").write_bytes(short_recording.read_bytes())
    with Recorder(folder / "stub.mcap", session_id="stub", flush_interval_s=0):
        pass
    assert analyze.main([str(folder), "--json", "--replications", "0", "--no-figures"]) == 0
    cap = capsys.readouterr()
    assert [g["group"] for g in json.loads(cap.out)["groups"]] == ["simulated"]
    assert "stub.mcap: no trial recorded" in cap.err and "left out" in cap.err


def test_wilcoxon_of_too_few_pairs_is_marked_uninformative(short_recording, tmp_path, capsys):
    """One P and one CA trial: the exact one-sided test cannot go below p = 0.5."""
    assert analyze.main([str(short_recording), "--json", "--out", str(tmp_path), "--replications", "1",
                         "--rho-window", "1", "--no-figures"]) == 0
    g = json.loads(capsys.readouterr().out)["groups"][0]
    w = g["conditions"]["CA"]["wilcoxon_vs_P"]
    assert w["n"] == 1 and w["min_possible_p"] == 0.5 and w["informative"] is False
    report = (tmp_path / "report.md").read_text()
    assert "n = 1, uninformative" in report
    assert re.search(r"CA: Wilcoxon vs P from 1 non-zero paired difference\(s\): the smallest p it "
                     r"can give is 0\.5, so its p = \S+ says nothing", report)


def test_report_numbers_at_a_sensible_precision(short_recording, tmp_path, capsys):
    assert analyze.main([str(short_recording), "--out", str(tmp_path), "--replications", "1",
                         "--rho-window", "0.49999936", "--no-figures"]) == 0
    report = (tmp_path / "report.md").read_text()
    assert "T_w = 0.5 s" in report
    long = re.findall(r"\d+\.\d{5,}", report)
    assert not long, long[:5]
