"""TLS end to end over loopback with certificates made in the test (a lab CA, openssl): the real
chronos-server on ``tls/127.0.0.1:<port>`` with its synthetic humans (the server hands them its CA
and --synthetic-cfg entries), real chronos-synth clients without the CA or over plain TCP refused,
and mutual TLS with client certificates bound to accounts (``cert_common_name``)."""

from __future__ import annotations

import subprocess

import pytest
import yaml

from chronos_py.security import generate_secrets
from chronos_py.security.secrets import Secrets
from chronos_py.wire.zconfig import free_tcp_port
from deploy_helpers import BIN, cli_env, read_recording, start_server, stop_all
from tlscerts import make_lab_ca

pytestmark = pytest.mark.integration

SESSION = "tlslab"


def _secrets_file(tmp_path, secrets: Secrets):
    f = tmp_path / "secrets.yaml"
    f.write_text(yaml.safe_dump(secrets.model_dump(mode="json", exclude_none=True)))
    f.chmod(0o600)
    return f


def _account_file(tmp_path, secrets: Secrets, pid: int):
    acc = secrets.participants[pid]
    f = tmp_path / f"p{pid}.yaml"
    f.write_text(yaml.safe_dump({"user": acc.user, "password": acc.password}))
    f.chmod(0o600)
    return f


def _synth(pid: int, ep: str, extra: list[str], duration_s: float = 2.0, seed: int = 3) -> subprocess.CompletedProcess:
    return subprocess.run([str(BIN / "chronos-synth"), "--participants", f"{pid}-{pid}", "--connect", ep,
                           "--session", SESSION,
                           "--duration", str(duration_s), "--seed", str(seed), *extra], env=cli_env(), capture_output=True,
                          text=True, timeout=60)


def test_demo_session_over_tls_and_refused_clients(tmp_path):
    ca = make_lab_ca(tmp_path / "ca")
    secrets = generate_secrets([1, 2, 3], multi_user="synth")
    sfile = _secrets_file(tmp_path, secrets)
    port = free_tcp_port()
    ep = f"tls/127.0.0.1:{port}"
    rec_dir = tmp_path / "rec"
    server, listening = start_server(
        ["--session", SESSION, "--participants", "3", "--synthetic", "1-2", "--countdown", "0.5", "--duration", "4",
         "--wait-timeout", "4", "--record", str(rec_dir), "--secrets", str(sfile), "--listen", ep,
         "--tls-cert", str(ca.server_cert), "--tls-key", str(ca.server_key), "--tls-ca", str(ca.ca)])
    try:
        assert listening == ep
        p3 = _account_file(tmp_path, secrets, 3)
        plain = _synth(3, f"tcp/127.0.0.1:{port}", ["--secrets", str(p3)])
        no_ca = _synth(3, ep, ["--secrets", str(p3)])
        out, err = server.communicate(timeout=90)
    finally:
        stop_all([server])
    assert server.returncode == 0, err
    for refused in (plain, no_ca):
        assert refused.returncode == 1 and "Unable to connect" in refused.stderr, refused.stderr
    assert "security: authenticated, TLS, ACL on" in err and "security: authenticated, TLS, ACL on" in out
    (rec_path,) = rec_dir.glob("*.mcap")
    rec = read_recording(rec_path)
    assert {m.message["participant"] for m in rec["/hand"]} == {1, 2}      # the two of --synthetic
    assert len(rec["/hand"]) > 100
    from chronos_py.recording.reader import RecordingReader
    meta = RecordingReader(rec_path).metadata["security"]
    assert meta == {"authenticated": "true", "tls": "all", "client_certificates": "false", "acl": "true",
                    "endpoints": ep}


def test_mutual_tls_with_certificates_bound_to_accounts(tmp_path):
    """--tls-client-certs: the server's synthetic humans present a certificate (--synthetic-cfg);
    a client with the CA but no certificate is refused; participant 3's account is bound to the
    common name p3, so p3 logging in with p2's certificate gets nothing in, with its own it plays."""
    ca = make_lab_ca(tmp_path / "ca")
    secrets = generate_secrets([1, 2, 3], multi_user="synth")
    data = secrets.model_dump(mode="json", exclude_none=True)
    data["participants"]["3"]["cert_common_name"] = "p3"  # BINDING
    secrets = Secrets.model_validate(data)
    sfile = _secrets_file(tmp_path, secrets)
    synth_cert, synth_key = ca.client("synth")
    p2_cert, p2_key = ca.client("p2")
    p3_cert, p3_key = ca.client("p3")
    port = free_tcp_port()
    ep = f"tls/127.0.0.1:{port}"
    rec_dir = tmp_path / "rec"
    # a 9 s trial: the three clients below run one after another, and the last must still find the
    # session running when each start-up takes seconds on a loaded machine
    server, _ = start_server(
        ["--session", SESSION, "--participants", "3", "--synthetic", "1-2", "--countdown", "0.5", "--duration", "9",
         "--wait-timeout", "4", "--record", str(rec_dir), "--secrets", str(sfile), "--listen", ep,
         "--tls-cert", str(ca.server_cert), "--tls-key", str(ca.server_key), "--tls-ca", str(ca.ca),
         "--tls-client-certs",
         "--synthetic-cfg", f'transport/link/tls/connect_certificate:"{synth_cert}"',
         "--synthetic-cfg", f'transport/link/tls/connect_private_key:"{synth_key}"',
         "--synthetic-cfg", "transport/link/tls/enable_mtls:true"])
    try:
        p3 = _account_file(tmp_path, secrets, 3)
        no_cert = _synth(3, ep, ["--secrets", str(p3), "--tls-ca", str(ca.ca)])
        right_cert = _synth(3, ep, ["--secrets", str(p3), "--tls-ca", str(ca.ca), "--tls-cert", str(p3_cert),
                                    "--tls-key", str(p3_key)], duration_s=3.0, seed=3)
        wrong_cert = _synth(3, ep, ["--secrets", str(p3), "--tls-ca", str(ca.ca), "--tls-cert", str(p2_cert),
                                    "--tls-key", str(p2_key)], duration_s=2.0, seed=4)
        out, err = server.communicate(timeout=90)
    finally:
        stop_all([server])
    assert server.returncode == 0, err
    assert no_cert.returncode == 1 and "Unable to connect" in no_cert.stderr, no_cert.stderr
    assert wrong_cert.returncode == 0, wrong_cert.stderr              # connected; the ACL drops its input
    assert right_cert.returncode == 0, right_cert.stderr
    assert "TLS (client certificates required)" in out
    rec = read_recording(next(rec_dir.glob("*.mcap")))
    assert {m.message["participant"] for m in rec["/hand"]} == {1, 2, 3}
    # the run with p2's certificate (another seed, so another client instance) got nothing in
    p3_hand = [m for m in rec["/hand"] if m.message["participant"] == 3]
    assert len(p3_hand) > 20
    assert len({m.message["instance"] for m in p3_hand}) == 1    # all from the run with its own certificate


def test_tls_flags_endpoints_and_mode(tmp_path):
    import argparse

    import zenoh

    from chronos_py.security.tls import add_tls_args, apply_tls, describe_mode, security_mode
    from chronos_py.wire.zconfig import add_zenoh_args, loopback_endpoint, resolve_port0

    (ep,) = resolve_port0(["tls/127.0.0.1:0"])
    assert ep.startswith("tls/127.0.0.1:") and not ep.endswith(":0")
    assert loopback_endpoint("tls/0.0.0.0:7447") == "tls/127.0.0.1:7447"
    p = argparse.ArgumentParser()
    add_zenoh_args(p)
    add_tls_args(p, "client")
    with pytest.raises(ValueError, match="--tls-ca .*no such file"):
        apply_tls(zenoh.Config(), p.parse_args(["--tls-ca", str(tmp_path / "missing.pem")]))
    pem = tmp_path / "ca.pem"
    pem.write_text("x")
    with pytest.raises(ValueError, match="go together"):
        apply_tls(zenoh.Config(), p.parse_args(["--tls-cert", str(pem)]))
    from chronos_py.wire.zconfig import config_from_args
    args = p.parse_args(["--tls-ca", str(pem), "--cfg", 'transport/link/tls/root_ca_certificate:"other.pem"'])
    cfg = apply_tls(config_from_args(args)[0], args)
    assert cfg.get_json("transport/link/tls/root_ca_certificate") == '"other.pem"'   # --cfg wins
    mode = security_mode(zenoh.Config(), ["tcp/0.0.0.0:7447", "tls/0.0.0.0:7448"], [], False, False)
    assert mode["tls"] == "some" and mode["authenticated"] == "false"
    assert describe_mode(mode) == "security: UNAUTHENTICATED, TLS on some endpoints only, no ACL"
