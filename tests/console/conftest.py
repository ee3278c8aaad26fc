import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from console_helpers import T0, Desk, snapshot  # noqa: E402

from chronos_py.console import ConsoleServer  # noqa: E402


@pytest.fixture
def desk():
    return Desk()


@pytest.fixture
def console(desk):
    snap = snapshot()
    with ConsoleServer(snapshot=lambda: snap, desk=desk, now_ns=lambda: T0 + 12 * 10**9, port=0,
                       ping_s=2.0) as c:
        c.base = f"http://127.0.0.1:{c.port}"
        yield c
