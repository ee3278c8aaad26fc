"""Secrets file loader, command-line refusal of secrets, and the recording-folder preflight."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest
import yaml

from chronos_py.security import (PreflightError, RouterSecurity, SecretsError, check_recording_dir,
                                 load_credentials, load_secrets, refuse_secrets_in_cfg)
from chronos_py.security.secrets import generate_secrets


def _write(tmp_path: Path, data, name="secrets.yaml", mode=0o600) -> Path:
    p = tmp_path / name
    p.write_text(data if isinstance(data, str) else yaml.safe_dump(data))
    os.chmod(p, mode)
    return p


GOOD = {"server": {"user": "srv", "password": "server-pass-1"},
        "participants": {1: {"user": "p1", "password": "pass-one-1"},
                         2: {"user": "p2", "password": "pass-two-2"}},
        "multi": [{"user": "synth", "password": "synth-pass", "participants": [1, 2]}]}


def test_good_file_loads_and_maps_accounts(tmp_path):
    s = load_secrets(_write(tmp_path, GOOD))
    assert s.accounts() == {"srv": [], "p1": [1], "p2": [2], "synth": [1, 2]}
    assert s.for_participant(2).user == "p2"
    assert s.for_participants([1, 2]).user == "synth"
    assert s.dictionary_text().splitlines() == ["srv:server-pass-1", "p1:pass-one-1", "p2:pass-two-2",
                                                "synth:synth-pass"]
    assert "pass-one-1" not in repr(s)   # passwords are not shown in reprs / logs


@pytest.mark.parametrize("mutate, field, reason", [
    (lambda d: d["participants"][1].update(password="short"), "participants.1.password", "at least 8"),
    (lambda d: d["participants"][2].update(user="p:2"), "participants.2.user", "':'"),
    (lambda d: d["participants"][2].update(user="p1"), "(top level)", "appears twice"),
    (lambda d: d.update(extra=1), "extra", "Extra inputs"),
    (lambda d: d["multi"][0].update(participants=[]), "multi.0.participants", "at least 1"),
    (lambda d: d["participants"].update({0: {"user": "p0", "password": "pass-zero-0"}}), "participants.0", ""),
])
def test_bad_file_names_file_field_and_reason(tmp_path, mutate, field, reason):
    import copy

    d = copy.deepcopy(GOOD)
    mutate(d)
    p = _write(tmp_path, d)
    with pytest.raises(SecretsError) as e:
        load_secrets(p)
    msg = str(e.value)
    assert str(p) in msg and field in msg and reason in msg


def test_missing_and_not_yaml(tmp_path):
    with pytest.raises(SecretsError, match="not found"):
        load_secrets(tmp_path / "nope.yaml")
    with pytest.raises(SecretsError, match="not valid YAML"):
        load_secrets(_write(tmp_path, "participants: [unclosed"))
    with pytest.raises(SecretsError, match="expected a mapping"):
        load_secrets(_write(tmp_path, "- a\n- b\n"))


def test_world_readable_file_warns(tmp_path, capsys):
    load_secrets(_write(tmp_path, GOOD, mode=0o644))
    assert "readable by other users" in capsys.readouterr().err
    load_secrets(_write(tmp_path, GOOD, name="ok.yaml", mode=0o600))
    assert capsys.readouterr().err == ""


def test_client_credentials(tmp_path):
    own = _write(tmp_path, {"user": "p2", "password": "pass-two-2"}, name="p2.yaml")
    assert load_credentials(own).user == "p2"
    full = _write(tmp_path, GOOD)
    assert load_credentials(full, [1]).user == "p1"
    assert load_credentials(full, [1, 2]).user == "synth"
    with pytest.raises(SecretsError, match="say which participant"):
        load_credentials(full)
    with pytest.raises(SecretsError, match="no account for participant 7"):
        load_credentials(full, [7])


def test_secrets_never_from_the_command_line():
    refuse_secrets_in_cfg(["transport/shared_memory/enabled:false"])
    for bad in ("transport/auth/usrpwd/password:\"x\"", "access_control/enabled:false",
                "/transport/auth/usrpwd:{}"):
        with pytest.raises(ValueError, match="secrets file"):
            refuse_secrets_in_cfg([bad])


def test_router_security_dictionary_file_is_private_and_removed():
    import zenoh

    s = generate_secrets([1, 2])
    with RouterSecurity(s, "default") as sec:
        cfg = sec.apply(zenoh.Config())
        usrpwd = __import__("json").loads(cfg.get_json("transport/auth/usrpwd"))
        dict_file = Path(usrpwd["dictionary_file"])
        assert dict_file.read_text() == s.dictionary_text(include_server=False)  # it never connects out
        assert s.server.password not in dict_file.read_text()
        assert dict_file.stat().st_mode & 0o077 == 0
        acl = __import__("json").loads(cfg.get_json("access_control"))
        assert acl["enabled"] is True and acl["default_permission"] == "deny"
    assert not dict_file.exists()


def test_env_variable_selects_secrets(tmp_path, monkeypatch):
    p = _write(tmp_path, GOOD)
    monkeypatch.setenv("CHRONOS_SECRETS", str(p))
    assert RouterSecurity.from_args(None, "default").authenticated
    monkeypatch.delenv("CHRONOS_SECRETS")
    assert not RouterSecurity.from_args(None, "default").authenticated


# ----------------------------------------------------------------------------- preflight
def test_preflight_creates_and_accepts_a_writable_folder(tmp_path):
    d = check_recording_dir(tmp_path / "a" / "b", min_free_bytes=1)
    assert d.is_dir() and list(d.iterdir()) == []


def test_preflight_refuses_a_file_in_place_of_the_folder(tmp_path):
    (tmp_path / "rec").write_text("x")
    with pytest.raises(PreflightError, match="is not a folder"):
        check_recording_dir(tmp_path / "rec")
    with pytest.raises(PreflightError, match="cannot be created"):
        check_recording_dir(tmp_path / "rec" / "sub")


def test_preflight_refuses_too_little_free_space(tmp_path):
    import shutil

    free = shutil.disk_usage(tmp_path).free
    with pytest.raises(PreflightError, match=r"only .* free, the session needs at least"):
        check_recording_dir(tmp_path, min_free_bytes=free * 4 + 2**40)


def _mount_tmpfs(where: Path, opts: str) -> bool:
    where.mkdir(parents=True, exist_ok=True)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(where)],
                       capture_output=True, text=True)
    return r.returncode == 0


@pytest.fixture
def tmpfs(tmp_path):
    mounted: list[Path] = []

    def make(name: str, opts: str) -> Path:
        if os.geteuid() != 0:
            pytest.skip("mounting a tmpfs needs root")
        where = tmp_path / name
        if not _mount_tmpfs(where, opts):
            pytest.skip("cannot mount a tmpfs here (no CAP_SYS_ADMIN)")
        mounted.append(where)
        return where

    yield make
    for m in mounted:
        subprocess.run(["umount", "-l", str(m)], check=False)


def test_preflight_refuses_a_full_disk(tmpfs):
    disk = tmpfs("full", "size=256k")
    with open(disk / "filler", "wb") as f:      # fill the disk for real
        try:
            while True:
                f.write(b"\0" * 65536)
                f.flush()
        except OSError:
            pass
    with pytest.raises(PreflightError, match="the disk is full"):
        check_recording_dir(disk, min_free_bytes=0)


def test_preflight_refuses_a_read_only_file_system(tmpfs):
    disk = tmpfs("ro", "size=256k,ro")
    with pytest.raises(PreflightError, match="read-only"):
        check_recording_dir(disk, min_free_bytes=0)


def test_generate_and_extract_cli(tmp_path):
    import sys

    full, own = tmp_path / "secrets.yaml", tmp_path / "p3.yaml"
    r = subprocess.run([sys.executable, "-m", "chronos_py.security", "generate", "--participants", "1-5",
                        "--with-synth", "--out", str(full)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    r = subprocess.run([sys.executable, "-m", "chronos_py.security", "extract", str(full), "--participant", "3",
                        "--out", str(own)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    s = load_secrets(full)
    assert s.accounts()["synth"] == [1, 2, 3, 4, 5] and sorted(s.participants) == [1, 2, 3, 4, 5]
    assert load_credentials(own) == s.participants[3]
    for f in (full, own):
        assert f.stat().st_mode & 0o077 == 0
    assert s.participants[3].password not in r.stdout + r.stderr      # never printed
    r = subprocess.run([sys.executable, "-m", "chronos_py.security", "generate", "--participants", "1",
                        "--out", str(full)], capture_output=True, text=True, timeout=60)
    assert r.returncode != 0 and "exists" in (r.stdout + r.stderr)
