"""Shared, module-scoped results: a verification run is a couple of seconds."""

from __future__ import annotations

import pytest

from vatc.scenarios import load_scenario
from vatc.verification import verify_scenario


@pytest.fixture(scope="session")
def paper_result():
    return verify_scenario(load_scenario("paper"), samples=5000)


@pytest.fixture(scope="session")
def suggested_result():
    return verify_scenario(load_scenario("paper-suggested"), samples=5000)
