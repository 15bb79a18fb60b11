"""Shared helpers for the simulation tests: short scenario files written from paper.toml."""

from __future__ import annotations

import re

import pytest

from vatc.scenarios import scenario_text


def _paper_text(**top: str) -> str:
    """paper.toml with top-level keys (horizon, ...) replaced by the given TOML values."""
    text = scenario_text("paper")[1]
    for key, value in top.items():
        text, count = re.subn(rf"(?m)^{key} = .*$", f"{key} = {value}", text)
        assert count == 1, key
    return text


@pytest.fixture
def short_paper(tmp_path):
    """A 0.5 s copy of the paper scenario on disk."""
    path = tmp_path / "short.toml"
    path.write_text(_paper_text(horizon="0.5"))
    return path


@pytest.fixture
def paper_text():
    """paper_text(**top) -> paper.toml text with top-level keys replaced."""
    return _paper_text
