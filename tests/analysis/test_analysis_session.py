"""Analysis of a recorded (simulated) session: loader, metrics, report, CLI, truncated files."""

import json

import numpy as np
import pytest

from chronos_py.analysis.metrics import order_metrics, trial_metrics
from chronos_py.analysis.session import load_session
from chronos_py.cli import analyze
from chronos_py.core.order import r_net, r_tot


def test_trials_conditions_and_nodes(simulated_session):
    s = simulated_session
    assert [t.condition for t in s.trials] == ["Solo", "Solo", "P", "CA", "NA", "CA-RC", "CA-RF",
                                               "P", "CA", "NA", "CA-RC", "CA-RF"]
    assert all(len(t.tick) == 240 for t in s.trials)  # 6 s at 40 Hz, state "trial" only
    assert s.dt == pytest.approx(0.025)
    rc = next(t for t in s.trials if t.condition == "CA-RC")
    assert rc.replaced is not None and rc.replaced not in rc.humans and rc.n_humans == 4
    assert rc.theta.shape == (240, 5) and rc.replaced_theta.shape == (240,)
    assert rc.adjacency[-1].sum() == 2 and rc.adjacency[:, -1].sum() == 2  # the replaced one's ring edges
    ca = next(t for t in s.trials if t.condition == "CA")
    assert ca.adds_avatar and ca.adjacency[-1, :-1].all() and ca.adjacency[:-1, -1].all()
    assert ca.omega_a.shape == (240,) and np.isfinite(ca.omega_a).all()
    assert s.trials[0].is_solo and not s.trials[2].is_solo


def test_recorded_r_equals_server_online_r(simulated_session):
    for t in simulated_session.trials:
        th = t.theta
        np.testing.assert_allclose(r_net(th, t.has_avatar), t.online_r_net, atol=1e-12)
        np.testing.assert_allclose(r_tot(th), t.online_r_tot, atol=1e-12)
        m = order_metrics(th, t.has_avatar, t.dt, 2.0)
        assert m.r_net == pytest.approx(np.mean(t.online_r_net), abs=1e-12)


def test_a_stale_participant_leaves_r_like_on_the_server():
    from chronos_py.analysis.metrics import order_series

    th = np.array([[0.1, 0.2, 0.3, 1.0], [0.1, np.nan, 0.3, 1.0], [np.nan, np.nan, np.nan, 1.0]])
    rn, rt = order_series(th, has_avatar=True)
    assert rn[0] == pytest.approx(r_net(th[0], True)) and rt[0] == pytest.approx(r_tot(th[0]))
    assert rn[1] == pytest.approx(r_net(th[1, [0, 2, 3]], True))  # p2 left out
    assert rt[1] == pytest.approx(r_tot(th[1, [0, 2, 3]]))
    assert np.isnan(rn[2]) and np.isnan(rt[2])  # no human known: no r (the avatar alone is not a group)
    m = order_metrics(th, True, 0.025, 0.025)
    assert m.r_net == pytest.approx(np.mean(rn[:2]))


def test_offline_phase_sources_side_by_side(simulated_session):
    for t in simulated_session.trials:
        m = trial_metrics(t, 2.0)
        # the fixture's online estimator saw exactly the raw samples: Algorithm 1 re-run is identical
        assert m["alg1"].r_net == pytest.approx(m["recorded"].r_net, abs=1e-9)
        assert abs(m["hilbert"].r_net - m["recorded"].r_net) < 0.06
        assert 0 <= m["recorded"].rho_net <= 1


def test_solo_frequencies_close_to_the_simulated_ones(simulated_session):
    w = simulated_session.solo_frequencies()
    true = np.linspace(3.4, 4.6, 5)
    assert [w[p] for p in range(1, 6)] == pytest.approx(true.tolist(), abs=0.25)


def test_analysis_numbers(simulated_analysis):
    a = simulated_analysis
    assert list(a["conditions"]) == ["P", "CA", "NA", "CA-RC", "CA-RF"]
    assert a["conditions"]["CA"]["metric"] == "r_net" and a["conditions"]["P"]["metric"] == "r_tot"
    for c, e in a["conditions"].items():
        assert e["n_trials"] == 2 and len(e["synthetic"]) == 6
        if c != "P":
            w = e["wilcoxon_vs_P"]
            assert w["n"] + w["n_zero"] == 2 and w["pvalue"] in (0.25, 0.5, 0.75, 1.0)
        assert 0 <= e["anova_synthetic_vs_real"]["pvalue"] <= e["anova_synthetic_vs_real"]["pvalue_bonferroni"] <= 1
    assert a["coupling"]["source"] == "recorded"  # 6 s trials: auto picks Algorithm 1
    assert a["coupling"]["c"] == pytest.approx(1.0, rel=0.2)  # the simulated group's c
    q = a["questionnaire"]
    assert sum(v["answers"] for v in q.values()) == 50
    assert all(0 <= v["pvalue"] <= 1 for v in q.values())
    json.dumps(a, allow_nan=False)


def test_cli_json_and_report(simulated_recording, tmp_path, capsys):
    assert analyze.main([str(simulated_recording), "--json", "--out", str(tmp_path), "--replications", "1",
                         "--rho-window", "2"]) == 0
    out = json.loads(capsys.readouterr().out)
    g = out["groups"][0]
    assert g["n_trials"] == 12 and g["conditions"]["NA"]["n_trials"] == 2
    assert (tmp_path / "conditions.png").stat().st_size > 10_000
    report = (tmp_path / "report.md").read_text()
    assert "| CA-RF | r_tot | 2 |" in report and "### Questionnaire" in report
    assert json.loads((tmp_path / "analysis.json").read_text()) == out


def test_cli_bad_arguments(tmp_path, capsys):
    assert analyze.main([str(tmp_path / "missing.mcap")]) == 2
    assert "no such recording" in capsys.readouterr().err
    assert analyze.main([str(tmp_path)]) == 2
    assert "no .mcap" in capsys.readouterr().err


def _mid_trial_cut(path) -> int:
    """A byte offset in the middle of the first chunk past 45 % of the file whose messages all lie
    inside one trial: a recording cut there was killed in the middle of that trial."""
    from mcap.reader import make_reader

    trials = load_session(path).trials
    with open(path, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    size = path.stat().st_size
    for c in chunks:
        if c.chunk_start_offset >= 0.45 * size and any(
                t.time_ns[0] < c.message_start_time and c.message_end_time < t.time_ns[-1] for t in trials):
            return c.chunk_start_offset + c.chunk_length // 2
    raise AssertionError("no chunk lies inside a trial")


def test_truncated_and_recovered_recording_still_analyses(simulated_recording, tmp_path):
    from chronos_py.analysis.report import analyse_session
    from chronos_py.recording import recover

    data = simulated_recording.read_bytes()
    broken = tmp_path / "broken.mcap"
    broken.write_bytes(data[: _mid_trial_cut(simulated_recording)])  # as if killed mid-trial
    s = load_session(broken)
    assert s.truncated and 3 <= len(s.trials) < 12
    fixed = tmp_path / "fixed.mcap"
    recover(broken, fixed)
    s2 = load_session(fixed)
    assert not s2.truncated
    assert [t.index for t in s2.trials] == [t.index for t in s.trials]
    last_ok = s2.trials[-2]
    ref = next(t for t in load_session(simulated_recording).trials if t.index == last_ok.index)
    np.testing.assert_array_equal(last_ok.theta, ref.theta)
    assert not s2.trials[-1].complete and all(t.complete for t in s2.trials[:-1])  # cut by the "kill"
    a = analyse_session(s2, window_s=2.0, n_replications=1)
    assert a["n_trials"] == len(s2.trials) - 1 and a["n_incomplete_trials"] == 1
    assert "P" in a["conditions"]


def test_cli_folder_of_sessions_is_groups(simulated_recording, tmp_path, capsys):
    from chronos_py.analysis.simulated_session import write_simulated_session

    folder = tmp_path / "groups"
    folder.mkdir()
    (folder / "a.mcap").write_bytes(simulated_recording.read_bytes())
    write_simulated_session(folder / "b.mcap", seed=5, session_id="second", trial_s=3.0,
                            conditions=("Solo", "Solo", "P", "CA", "P", "CA"))
    assert analyze.main([str(folder), "--json", "--replications", "0", "--rho-window", "1",
                         "--out", str(tmp_path / "out")]) == 0
    groups = json.loads(capsys.readouterr().out)["groups"]
    assert [g["group"] for g in groups] == ["simulated", "second"]
    assert list(groups[1]["conditions"]) == ["P", "CA"] and groups[1]["replications_per_trial"] == 0
    report = (tmp_path / "out" / "report.md").read_text()
    assert "## Group `simulated`" in report and "## Group `second`" in report
    assert "| second |" in report  # the summary row of the second group


def test_malformed_records_are_skipped_counted_and_named(short_recording, tmp_path):
    """A recording whose /phases carries a few broken records (as a buggy writer might leave):
    they are skipped and reported, everything else is analysed."""
    import json as _json

    from mcap.writer import Writer

    from chronos_py.recording import RecordingReader

    src = RecordingReader(short_recording, typed=False)
    out = tmp_path / "with_bad.mcap"
    with open(out, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("lab.Any", "jsonschema", b"{}")
        chans: dict[str, int] = {}
        w.add_metadata("session", {"session_id": "bad"})
        n_phases = 0
        for k, m in enumerate(src.messages()):
            if m.topic not in chans:
                chans[m.topic] = w.register_channel(m.topic, "json", sid)
            data = m.message
            if m.topic == "/phases":
                n_phases += 1
                if n_phases % 37 == 0:
                    data = {"tick": "not a number", "participants": [1]}  # broken
            payload = b"{not json" if k > 50 and k % 211 == 0 else _json.dumps(data).encode()
            w.add_message(chans[m.topic], m.log_time_ns, payload, m.log_time_ns)
        w.finish()
    s = load_session(out)
    assert any("malformed /phases" in n for n in s.notes)
    assert [t.condition for t in s.trials] == ["Solo", "P", "CA"]  # nothing else lost
    ref = load_session(short_recording)
    assert sum(len(t.tick) for t in s.trials) > 0.95 * sum(len(t.tick) for t in ref.trials)
    # the replay of the same file skips and says so too
    from chronos_py.cli import replay

    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert replay.main([str(out), "--save", str(tmp_path / "bad.rrd")]) == 0
    assert "malformed records skipped" in buf.getvalue() and "/phases" in buf.getvalue()
