"""Session fixtures."""

import pytest

from tests.shapes import make_bumpy_sphere


@pytest.fixture(scope="session")
def bumpy_sphere():
    return make_bumpy_sphere()
