"""The simulated session (tests/conftest.py: ``simulated_recording``) loaded and analysed once."""

import pytest


@pytest.fixture(scope="session")
def simulated_session(simulated_recording):
    from chronos_py.analysis.session import load_session

    return load_session(simulated_recording)


@pytest.fixture(scope="session")
def simulated_analysis(simulated_session):
    from chronos_py.analysis.report import analyse_session

    return analyse_session(simulated_session, window_s=2.0, n_replications=3, seed=0)
