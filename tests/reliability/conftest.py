"""Fixtures of the hostile-input suite (helpers: hostile.py)."""

from __future__ import annotations

import pytest


@pytest.fixture
def work(tmp_path):
    """(cwd, tmpdir) of one subprocess run: both empty folders."""
    cwd, tmpdir = tmp_path / "cwd", tmp_path / "tmp"
    cwd.mkdir()
    tmpdir.mkdir()
    return cwd, tmpdir
