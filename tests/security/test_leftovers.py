"""No secret left behind: the router's password folder, the embedded router's accounts, the
all-participants account of ``generate``, and the permission bits of recordings."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest
import yaml
import zenoh

from chronos_py.security import RouterSecurity, apply_client_auth, generate_secrets
from chronos_py.security.files import (create_data_file, data_file_mode, make_auth_dir, parse_mode,
                                       remove_stale_auth_dirs)
from chronos_py.wire.zconfig import free_tcp_port
from deploy_helpers import BIN, cli_env, client_config, read_recording, router_config, stop_all


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_router_reads_the_dictionary_once_and_the_folder_goes_at_open(tmp_path):
    """Zenoh reads the dictionary when the router opens: the folder is deleted then, and logins
    (right and wrong passwords) still behave."""
    secrets = generate_secrets([1, 2])
    sec = RouterSecurity(secrets, "default", tmp_root=tmp_path)
    cfg, ep = router_config()
    sec.apply(cfg)
    folder = sec.auth_dir
    assert folder is not None and folder.name.startswith(f"chronos-auth-{os.getpid()}-")
    assert oct(folder.stat().st_mode & 0o777) == oct(0o700)
    assert oct((folder / "usrpwd.txt").stat().st_mode & 0o777) == oct(0o600)
    with zenoh.open(cfg):
        sec.router_opened()
        assert not folder.exists() and list(tmp_path.iterdir()) == []
        with zenoh.open(apply_client_auth(client_config(ep), secrets.participants[2])) as c:
            assert str(c.info.zid())
        wrong = secrets.participants[1].model_copy(update={"password": "not-the-password"})
        with pytest.raises(zenoh.ZError):
            zenoh.open(apply_client_auth(client_config(ep), wrong))
    sec.close()  # idempotent


def test_embedded_router_gets_the_server_account_only_when_it_connects_out(tmp_path):
    secrets = generate_secrets([1, 2])
    for connects_out in (False, True):
        sec = RouterSecurity(secrets, "default", tmp_root=tmp_path)
        cfg = sec.apply(zenoh.Config(), connects_out=connects_out)
        text = (sec.auth_dir / "usrpwd.txt").read_text()
        cfg_text = cfg.get_json("transport/auth/usrpwd")
        acl_users = [u for s in sec.acl()["subjects"] for u in s["usernames"]]
        has_server = [secrets.server.password in text, secrets.server.password in cfg_text,
                      secrets.server.user in acl_users]
        assert has_server == [connects_out] * 3, (connects_out, has_server)
        assert secrets.participants[1].password in text
        sec.close()
        assert list(tmp_path.iterdir()) == []


def test_stale_folders_of_dead_servers_are_removed_live_ones_kept(tmp_path):
    dead = tmp_path / f"chronos-auth-{_dead_pid()}-abc123"
    live = tmp_path / f"chronos-auth-{os.getppid()}-def456"
    legacy_old, legacy_new = tmp_path / "chronos-auth-k2j4h5", tmp_path / "chronos-auth-q9w8e7"
    other = tmp_path / "unrelated-folder"
    for d in (dead, live, legacy_old, legacy_new, other):
        d.mkdir()
        (d / "usrpwd.txt").write_text("p1:secret-password\n")
    os.utime(legacy_old, (time.time() - 2 * 86400,) * 2)
    removed = remove_stale_auth_dirs(tmp_path)
    assert sorted(removed) == sorted([dead, legacy_old])
    assert {p.name for p in tmp_path.iterdir()} == {live.name, legacy_new.name, other.name}
    mine = make_auth_dir(tmp_path)
    assert mine.exists() and mine not in remove_stale_auth_dirs(tmp_path)  # this process is alive


def _wait_listening(proc: subprocess.Popen) -> None:
    for _ in range(50):                       # notes (e.g. on the policy) may come first
        line = proc.stdout.readline()
        if line.startswith("LISTENING") or not line:
            break
    assert line.startswith("LISTENING"), (line, proc.stderr.read() if proc.poll() is not None else "")


def _auth_dirs(tmp: os.PathLike, pid: int):
    return sorted(p for p in os.scandir(tmp) if p.name.startswith(f"chronos-auth-{pid}-"))


def test_kill_9_leaves_a_folder_the_next_start_removes(tmp_path):
    """A real server killed with SIGKILL while it starts (its dictionary written, the policy still
    loading) leaves its folder behind; the next server removes it before it listens and removes
    its own once its router is open."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    secrets_file = tmp_path / "secrets.yaml"
    secrets_file.write_text(yaml.safe_dump(generate_secrets([1, 2]).model_dump(mode="json")))
    secrets_file.chmod(0o600)
    env = dict(cli_env(), TMPDIR=str(tmp))
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    args = [str(BIN / "chronos-server"), "--participants", "2", "--avatar", "ca", "--duration", "1",
            "--wait-timeout", "1", "--countdown", "0", "--secrets", str(secrets_file), "--listen", ep]
    first = subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             start_new_session=True)
    procs = [first]
    try:
        deadline = time.monotonic() + 60
        while not _auth_dirs(tmp, first.pid) and time.monotonic() < deadline and first.poll() is None:
            time.sleep(0.005)
        left = _auth_dirs(tmp, first.pid)
        assert left, "the first server never wrote its password folder"
        os.killpg(first.pid, signal.SIGKILL)
        first.wait(10)
        assert first.returncode == -signal.SIGKILL
        assert _auth_dirs(tmp, first.pid), "kill -9 ran no cleanup, so the folder must still be there"
        second = subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                  start_new_session=True)
        procs.append(second)
        _wait_listening(second)
        assert _auth_dirs(tmp, first.pid) == []               # the stale one, removed at start
        assert _auth_dirs(tmp, second.pid) == []              # its own, removed once the router opened
        out, err = second.communicate(timeout=60)
        assert "that a stopped server left behind" in err
        assert list(os.scandir(tmp)) == []
    finally:
        stop_all(procs)


@pytest.mark.parametrize("how", ["ends", "sigterm"])
def test_no_folder_after_a_normal_end_or_sigterm(tmp_path, how):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    secrets_file = tmp_path / "secrets.yaml"
    secrets_file.write_text(yaml.safe_dump(generate_secrets([1]).model_dump(mode="json")))
    secrets_file.chmod(0o600)
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    p = subprocess.Popen([str(BIN / "chronos-server"), "--participants", "1", "--duration", "0.5",
                          "--wait-timeout", "30" if how == "sigterm" else "0.5", "--countdown", "0",
                          "--secrets", str(secrets_file), "--listen", ep],
                         env=dict(cli_env(), TMPDIR=str(tmp)), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, start_new_session=True)
    try:
        _wait_listening(p)
        if how == "sigterm":
            p.send_signal(signal.SIGTERM)
        p.communicate(timeout=60)
        assert list(os.scandir(tmp)) == []
    finally:
        stop_all([p])


def test_generate_makes_the_all_participants_account_only_when_asked(tmp_path):
    from chronos_py.security import load_secrets

    for extra, multi in (([], []), (["--with-synth"], ["synth"]), (["--with-synth", "bots"], ["bots"])):
        out = tmp_path / f"s{len(extra)}.yaml"
        r = subprocess.run([sys.executable, "-m", "chronos_py.security", "generate", "--participants", "1-3",
                            *extra, "--out", str(out)], capture_output=True, text=True, timeout=60)
        assert r.returncode == 0, r.stderr
        s = load_secrets(out)
        assert [m.user for m in s.multi] == multi
        assert all(m.participants == [1, 2, 3] for m in s.multi)
        assert sorted(s.participants) == [1, 2, 3]
    assert generate_secrets([1, 2]).multi == []


def test_data_file_mode_default_env_and_explicit(tmp_path, monkeypatch):
    monkeypatch.delenv("CHRONOS_FILE_MODE", raising=False)
    old = os.umask(0o002)  # a permissive umask does not widen the mode
    try:
        with create_data_file(tmp_path / "a.bin") as f:
            f.write(b"x")
        assert oct((tmp_path / "a.bin").stat().st_mode & 0o777) == oct(0o640)
        monkeypatch.setenv("CHRONOS_FILE_MODE", "0600")
        assert data_file_mode() == 0o600
        with create_data_file(tmp_path / "b.bin"):
            pass
        assert oct((tmp_path / "b.bin").stat().st_mode & 0o777) == oct(0o600)
        assert data_file_mode(0o644) == 0o644
        with pytest.raises(FileExistsError):
            create_data_file(tmp_path / "b.bin")
    finally:
        os.umask(old)
    for bad in ("rw-r-----", "01640", "0040"):
        with pytest.raises(ValueError, match="CHRONOS_FILE_MODE"):
            parse_mode(bad)


def test_a_real_recording_is_0640_and_recover_keeps_it(tmp_path, monkeypatch):
    """The real server records a short session; the file is 0640 under a umask that would make it
    0664; chronos-recover's output and the exported tables too; CHRONOS_FILE_MODE=0600 makes them
    0600."""
    for mode_env, want in ((None, 0o640), ("0600", 0o600)):
        rec_dir = tmp_path / f"rec{want:o}"
        env = dict(cli_env())
        env.pop("CHRONOS_FILE_MODE", None)
        if mode_env:
            env["CHRONOS_FILE_MODE"] = mode_env
        ep = f"tcp/127.0.0.1:{free_tcp_port()}"
        r = subprocess.run(["sh", "-c", 'umask 002 && exec "$@"', "sh", str(BIN / "chronos-server"),
                            "--participants", "1", "--duration", "0.3", "--wait-timeout", "0.3",
                            "--countdown", "0", "--record", str(rec_dir), "--listen", ep],
                           env=env, capture_output=True, text=True, timeout=90)
        assert r.returncode == 0, r.stderr
        (rec,) = rec_dir.glob("*.mcap")
        assert oct(rec.stat().st_mode & 0o777) == oct(want)
        assert "/state" in read_recording(rec)
        fixed = tmp_path / f"fixed{want:o}.mcap"
        r = subprocess.run(["sh", "-c", 'umask 002 && exec "$@"', "sh", str(BIN / "chronos-recover"),
                            str(rec), str(fixed)], env=env, capture_output=True, text=True, timeout=90)
        assert r.returncode == 0, r.stderr
        assert oct(fixed.stat().st_mode & 0o777) == oct(want)
        from chronos_py.export import export_session
        out = tmp_path / f"export{want:o}"
        monkeypatch.delenv("CHRONOS_FILE_MODE", raising=False)
        if mode_env:
            monkeypatch.setenv("CHRONOS_FILE_MODE", mode_env)
        old = os.umask(0o002)
        try:
            for fmt in ("csv", "parquet"):
                export_session([rec], out / fmt, fmt=fmt)
        finally:
            os.umask(old)
        exported = [p for p in out.rglob("*") if p.is_file()]
        assert len(exported) > 4 and {oct(p.stat().st_mode & 0o777) for p in exported} == {oct(want)}


def test_synthetic_without_an_account_covering_them_is_a_clear_error(tmp_path):
    secrets_file = tmp_path / "secrets.yaml"
    secrets_file.write_text(yaml.safe_dump(generate_secrets([1, 2]).model_dump(mode="json", exclude_none=True)))
    secrets_file.chmod(0o600)
    r = subprocess.run([str(BIN / "chronos-server"), "--participants", "2", "--synthetic", "2", "--secrets",
                        str(secrets_file), "--listen", f"tcp/127.0.0.1:{free_tcp_port()}", "--no-console"],
                       env=cli_env(), capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert "--synthetic 2: no 'multi' account in the secrets file covers participants [1, 2]" in r.stderr
    assert "--with-synth" in r.stderr and "LISTENING" not in r.stdout
