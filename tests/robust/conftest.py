"""Shared fixtures: the thesis model, its first design and the Bryson scaling (built once)."""

import pytest

from workbench import planar_model
from workbench.robust import bryson_scaling, thesis_design


@pytest.fixture(scope="session")
def model():
    return planar_model()


@pytest.fixture(scope="session")
def design(model):
    return thesis_design(model)


@pytest.fixture(scope="session")
def scaling(model):
    return bryson_scaling(model)
