"""The security tests share the deployment and server tests' helpers (real CLIs, real Zenoh on
loopback)."""

import sys
from pathlib import Path

_TESTS = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(_TESTS / "server"))
sys.path.insert(0, str(_TESTS / "deploy"))
