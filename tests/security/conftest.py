"""The security tests share the deployment tests' helpers (real CLIs, real Zenoh on loopback)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "deploy"))
