"""Fixtures for every test: no test writes the user's own caches."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session", autouse=True)
def fmu_cache_dir(tmp_path_factory):
    """A private FMU cache (vatc.fmu_build.cache, $VATC_CACHE_DIR) for the whole session;
    the certified constants' disk cache off (vatc.verification.cache), so that no test
    depends on what another one certified: its own tests switch it on."""
    with pytest.MonkeyPatch.context() as mp:
        path = tmp_path_factory.mktemp("vatc-cache")
        mp.setenv("VATC_CACHE_DIR", str(path))
        mp.setenv("VATC_CONSTANTS_CACHE", "off")
        yield path
