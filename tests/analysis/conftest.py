"""One simulated session recording shared by the analysis tests (written once per test run)."""

import pytest

from chronos_py.analysis.simulated_session import write_simulated_session


@pytest.fixture(scope="session")
def simulated_recording(tmp_path_factory):
    path = tmp_path_factory.getbasetemp() / "simulated_session.mcap"
    if not path.exists():
        write_simulated_session(path, seed=11)
    return path


@pytest.fixture(scope="session")
def simulated_session(simulated_recording):
    from chronos_py.analysis.session import load_session

    return load_session(simulated_recording)


@pytest.fixture(scope="session")
def simulated_analysis(simulated_session):
    from chronos_py.analysis.report import analyse_session

    return analyse_session(simulated_session, window_s=2.0, n_replications=3, seed=0)


@pytest.fixture(scope="session")
def short_recording(tmp_path_factory):
    """3 short trials (Solo, P, CA): for tests that rewrite or replay a whole file."""
    path = tmp_path_factory.getbasetemp() / "short_session.mcap"
    if not path.exists():
        write_simulated_session(path, seed=2, conditions=("Solo", "P", "CA"), trial_s=1.5, rest_s=0.25)
    return path
