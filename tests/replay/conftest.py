"""The simulated session recording (shared with tests/analysis: same file in the run's temp dir)."""

import pytest

from chronos_py.analysis.simulated_session import write_simulated_session


@pytest.fixture(scope="session")
def simulated_recording(tmp_path_factory):
    path = tmp_path_factory.getbasetemp() / "simulated_session.mcap"
    if not path.exists():
        write_simulated_session(path, seed=11)
    return path
