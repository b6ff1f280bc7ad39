import numpy as np
import pytest
import torch

from livehps.body import BodyModel


@pytest.fixture(scope="session")
def body() -> BodyModel:
    """The embedded open body model, float64 for tight numeric checks."""
    return BodyModel(dtype=torch.float64)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)
