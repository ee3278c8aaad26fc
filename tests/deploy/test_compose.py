"""Structure of docker-compose.yml and the Dockerfile (no Docker engine runs on these machines).

Every container command must be a console script this package declares, and its arguments must
parse with that CLI's real argument parser and appear in the real ``--help`` output; the demo's
synthetic humans must cover the protocol's roster, talk to the server service on the port it
listens on and use the same session id; the recording folder must be a named volume.
"""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
COMPOSE = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
SECURE = yaml.safe_load((ROOT / "docker-compose.secure.yml").read_text())
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
SCRIPTS = PYPROJECT["project"]["scripts"]


def _flag_value(cmd: list[str], flag: str) -> str:
    i = cmd.index(flag)
    return cmd[i + 1]


def _parser_for(script: str):
    module = SCRIPTS[script].split(":")[0]
    mod = __import__(module, fromlist=["build_parser"])
    return mod.build_parser()


def _help_text(script: str) -> str:
    module = SCRIPTS[script].split(":")[0]
    r = subprocess.run([sys.executable, "-m", module, "--help"], capture_output=True, text=True,
                       timeout=60, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    return r.stdout


def _services():
    return COMPOSE["services"]


def _synths():
    return {k: v for k, v in _services().items() if v["command"][0] == "chronos-synth"}


def test_services_are_one_server_and_the_protocols_roster_of_synthetic_humans():
    services = _services()
    servers = [k for k, v in services.items() if v["command"][0] == "chronos-server"]
    assert servers == ["server"]
    protocol = _flag_value(services["server"]["command"], "--protocol")
    from chronos_py.resources import find

    n = yaml.safe_load(find("protocols", protocol).read_text())["participants"]
    from chronos_py.server.trial import parse_participants    # the synth's own parser ("3" = 1..3!)

    per_service = [parse_participants(_flag_value(v["command"], "--participants")) for v in _synths().values()]
    assert all(len(p) == 1 for p in per_service)            # one synthetic human per container/host
    assert sorted(p[0] for p in per_service) == list(range(1, n + 1)) == [1, 2, 3, 4, 5]


@pytest.mark.integration
@pytest.mark.parametrize("name, doc", [(n, "base") for n in COMPOSE["services"]]
                         + [(n, "secure") for n in SECURE["services"]])
def test_commands_use_real_clis_and_flags(name, doc):
    cmd = [str(x) for x in (COMPOSE if doc == "base" else SECURE)["services"][name]["command"]]
    script = cmd[0]
    assert script in SCRIPTS, f"{script} is not a console script of pyproject.toml"
    args = _parser_for(script).parse_args(cmd[1:])     # SystemExit(2) on an unknown flag
    assert args is not None
    help_text = _help_text(script)
    for flag in (a for a in cmd[1:] if a.startswith("--")):
        assert re.search(rf"(^|[\s,\[]){re.escape(flag)}\b", help_text), f"{flag} not in {script} --help"


def test_the_demo_protocol_validates_and_its_policies_ship():
    from chronos_py.protocol.spec import load_protocol
    from chronos_py.resources import find

    spec = load_protocol(_flag_value(_services()["server"]["command"], "--protocol"))
    missing = []
    for name, pol in spec.policies.items():
        try:
            find("policies", pol.file)
        except FileNotFoundError:
            missing.append(pol.file)
    assert missing == [], f"docker compose up would fail at start: {missing} not shipped"
    assert spec.policies  # the demo runs a CA avatar


def test_named_data_exist():
    from chronos_py.profiles import load_profile
    from chronos_py.resources import find

    find("protocols", _flag_value(_services()["server"]["command"], "--protocol"))
    for v in _synths().values():
        load_profile(_flag_value(v["command"], "--profile"))


def test_network_wiring_port_session_and_health():
    server = _services()["server"]
    listen = _flag_value(server["command"], "--listen")
    m = re.fullmatch(r"tcp/0\.0\.0\.0:(\d+)", listen)
    assert m, listen
    port = m.group(1)
    # published on the host's loopback only (the demo is unauthenticated)
    assert server["ports"] == [f"127.0.0.1:{port}:{port}"]
    assert "--no-multicast-scouting" in server["command"]
    session = _flag_value(server["command"], "--session")
    assert server["healthcheck"]["test"][0] == "CMD" and port in " ".join(server["healthcheck"]["test"])
    for name, v in _synths().items():
        assert _flag_value(v["command"], "--connect") == f"tcp/server:{port}", name
        assert _flag_value(v["command"], "--session") == session, name
        assert v["depends_on"]["server"]["condition"] == "service_healthy"
        assert v["image"] == server["image"]
        assert set(v["networks"]) & set(server["networks"])
        assert "--no-multicast-scouting" in v["command"]
    assert set(COMPOSE["networks"]) >= set(server["networks"])


def test_recordings_volume():
    server = _services()["server"]
    record = _flag_value(server["command"], "--record")
    mounts = dict(v.split(":", 1) for v in server["volumes"])
    assert mounts == {"recordings": record}
    assert "recordings" in COMPOSE["volumes"]


DOCKERFILE = (ROOT / "Dockerfile").read_text()


def _logical_lines(text: str) -> list[str]:
    out, cur = [], ""
    for line in text.splitlines():
        if line.strip().startswith("#"):
            continue
        cur += line.rstrip("\\").strip() + " "
        if not line.endswith("\\"):
            if cur.strip():
                out.append(cur.strip())
            cur = ""
    return out


def test_dockerfile_pins_the_cpu_torch_before_the_package():
    lines = _logical_lines(DOCKERFILE)
    pin = next(d for d in PYPROJECT["project"]["optional-dependencies"]["server"] if d.startswith("torch"))
    version = pin.split("==")[1]
    assert f"ARG TORCH_VERSION={version}" in lines
    torch_i = next(i for i, l in enumerate(lines) if 'torch==${TORCH_VERSION}' in l)
    assert "--index-url" in lines[torch_i] and any(l.startswith("ARG TORCH_INDEX_URL=") and "/cpu" in l
                                                   for l in lines)
    pkg_i = next(i for i, l in enumerate(lines) if 'pip install ".[server]"' in l)
    assert torch_i < pkg_i
    assert "torch.cuda.is_available()" in lines[pkg_i]     # the build fails on a CUDA torch


def test_dockerfile_copies_existing_paths_and_runs_a_real_cli():
    lines = _logical_lines(DOCKERFILE)
    for l in lines:
        if l.startswith("COPY ") and "--from=" not in l:
            for src in l.split()[1:-1]:
                assert (ROOT / src).exists(), f"Dockerfile COPY {src}: no such path"
    cmd = next(l for l in lines if l.startswith("CMD "))
    argv = yaml.safe_load(cmd[4:])
    assert argv[0] in SCRIPTS
    _parser_for(argv[0]).parse_args(argv[1:])
    port = re.search(r"EXPOSE (\d+)/tcp", DOCKERFILE).group(1)
    assert f"0.0.0.0:{port}" in cmd and port == "7447"
    assert any(l.startswith("USER ") and "root" not in l for l in lines)


def test_dockerignore_keeps_local_state_out():
    ignored = {l.strip() for l in (ROOT / ".dockerignore").read_text().splitlines()
               if l.strip() and not l.startswith("#")}
    assert {".git", ".venv", "recordings"} <= ignored
    assert any(p.startswith("secrets") for p in ignored)
    for needed in ("chronos_py", "participants", "policies", "protocols", "pyproject.toml", "setup.py"):
        assert needed not in ignored


def test_secure_override_only_adds_the_mounted_secrets_file():
    assert set(SECURE["services"]) == set(COMPOSE["services"])
    (secret_name, secret), = SECURE["secrets"].items()
    src = secret["file"]
    for name, svc in SECURE["services"].items():
        cmd = [str(x) for x in svc["command"]]
        i = cmd.index("--secrets")
        assert cmd[:i] + cmd[i + 2:] == [str(x) for x in COMPOSE["services"][name]["command"]], name
        (mount,) = svc["secrets"]
        assert mount["source"] == secret_name and mount["target"] == cmd[i + 1]
        assert mount["mode"] == 0o400      # readable by the container's user only (no warning)
    # the secrets file never enters git or the image
    assert "secrets*.yaml" in (ROOT / ".gitignore").read_text().split()
    ignored = (ROOT / ".dockerignore").read_text().split()
    import fnmatch

    assert any(fnmatch.fnmatch(Path(src).name, pat) for pat in ignored)
