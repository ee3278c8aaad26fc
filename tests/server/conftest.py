import pytest

from chronos_py.wire.zconfig import free_tcp_port


@pytest.fixture
def port() -> int:
    return free_tcp_port()
