"""A lab certificate authority made with ``openssl`` for the TLS tests: a CA, a server certificate
for localhost / 127.0.0.1 and client certificates whose common name names an account."""

from __future__ import annotations

import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import pytest


def _openssl(*args: str, cwd: Path) -> None:
    r = subprocess.run(["openssl", *args], cwd=cwd, capture_output=True, text=True, timeout=60)
    if r.returncode != 0:
        raise RuntimeError(f"openssl {' '.join(args)}: {r.stderr.strip()}")


@dataclass(frozen=True)
class LabCA:
    folder: Path
    ca: Path
    server_cert: Path
    server_key: Path

    def client(self, cn: str) -> tuple[Path, Path]:
        """(certificate, key) of a client certificate with common name ``cn``, signed by the CA."""
        key, csr, cert = (self.folder / f"{cn}.{ext}" for ext in ("key", "csr", "pem"))
        if not cert.exists():
            _openssl("req", "-newkey", "rsa:2048", "-nodes", "-keyout", key.name, "-out", csr.name,
                     "-subj", f"/CN={cn}", cwd=self.folder)
            (self.folder / f"{cn}.ext").write_text("extendedKeyUsage=clientAuth\n")
            _openssl("x509", "-req", "-in", csr.name, "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial",
                     "-out", cert.name, "-days", "2", "-sha256", "-extfile", f"{cn}.ext", cwd=self.folder)
        return cert, key


def make_lab_ca(folder: Path, server_names: tuple[str, ...] = ("localhost",),
                server_ips: tuple[str, ...] = ("127.0.0.1",)) -> LabCA:
    """The recipe of docs/security.md ("TLS"), with 2-day certificates."""
    if shutil.which("openssl") is None:
        pytest.skip("openssl is not installed")
    folder.mkdir(parents=True, exist_ok=True)
    _openssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", "ca.key", "-out", "ca.pem",
             "-days", "2", "-subj", "/CN=chronos lab CA", cwd=folder)
    san = ",".join([f"DNS:{n}" for n in server_names] + [f"IP:{i}" for i in server_ips])
    (folder / "server.ext").write_text(f"subjectAltName={san}\nextendedKeyUsage=serverAuth\n")
    _openssl("req", "-newkey", "rsa:2048", "-nodes", "-keyout", "server.key", "-out", "server.csr",
             "-subj", "/CN=chronos-server", cwd=folder)
    _openssl("x509", "-req", "-in", "server.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial",
             "-out", "server.pem", "-days", "2", "-sha256", "-extfile", "server.ext", cwd=folder)
    for k in folder.glob("*.key"):
        k.chmod(0o600)
    return LabCA(folder, folder / "ca.pem", folder / "server.pem", folder / "server.key")
