"""Fixtures of the MPC tests: the planar model as the studies build it, the thesis's weights."""

import pytest

from workbench import planar_model
from workbench.control.bryson import bryson_weights
from tests.conftest import as_the_studies_build_it


@pytest.fixture(scope="module")
def model():
    # The same model as planar_model() (checked by the helper), built as the studies build it so
    # that the MPC compilations (RTI steps, sparse QPs, IPOPT NLPs) are shared by the test modules
    # and the studies instead of each compiling its own.
    return as_the_studies_build_it(planar_model())


@pytest.fixture(scope="module")
def weights(model):
    """The thesis's Bryson weights with integral action (a module may override them)."""
    return bryson_weights(model, integral=True)
