import pytest
import torch

from chronos_py.policy.export import build_metadata, save_policy
from chronos_py.policy.network import QNetwork


@pytest.fixture(scope="session")
def standin_policy(tmp_path_factory):
    """A real TorchScript policy file (seeded random weights) with valid metadata."""
    torch.manual_seed(7)
    path = tmp_path_factory.mktemp("policy") / "standin.pt"
    save_policy(QNetwork(), path, build_metadata(dt=0.01, omega_bounds=(-15.0, 15.0), normalization="none",
                                                 training_config={"stand_in": True}, seed=7,
                                                 name="standin", commit="test"))
    return path
