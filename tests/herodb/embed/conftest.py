import pytest
import torch


@pytest.fixture(autouse=True, scope="module")
def _one_torch_thread():
    """The models here are tiny; on a shared, loaded CPU torch's thread pool spins against the
    other processes and runs ~20x slower than one thread does."""
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)
