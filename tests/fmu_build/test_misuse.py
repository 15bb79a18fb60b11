"""Every misuse returns fmi2Error with a logged message, and the process lives.

The cases (misuse_cases.py) run in a subprocess, so that a crash shows as a failure here
instead of killing pytest."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from fmu_build_driver import run_cases

DISCARD, ERROR = 2, 3
EXPECTED_DISCARD = {"non-finite controller step", "non-finite plant step"}


@pytest.fixture(scope="module")
def misuse_results(paper_fmus) -> dict:
    return run_cases(Path(__file__).with_name("misuse_cases.py"), paper_fmus.controller_dir,
                     paper_fmus.plant_dir)  # fmt: skip


def _case_names() -> list[str]:
    sys.path.insert(0, str(Path(__file__).parent))
    from misuse_cases import INSTANTIATIONS, cases

    return [c[0] for c in cases(Path("."), Path("."))] + [c[0] for c in INSTANTIATIONS]


@pytest.mark.parametrize("case", _case_names())
def test_misuse_is_refused_and_logged(misuse_results, case):
    r = misuse_results[case]
    expected = DISCARD if case in EXPECTED_DISCARD else ERROR
    assert r["status"] == expected, r
    assert r["logged"] and r["logged"][0], r  # a message through the logger callback
    assert r["alive"], r


def test_messages_say_why(misuse_results):
    assert "not finite" in misuse_results["set NaN input"]["logged"][0]
    assert "cannot be set" in misuse_results["set output tau"]["logged"][0]
    assert "illegal call sequence" in misuse_results["doStep before initialization"]["logged"][0]
    assert "GUID" in misuse_results["instantiate with a wrong GUID"]["logged"][0]
    assert "RK4 sub-step" in misuse_results["non-finite plant step"]["logged"][0]
    assert "theta_hat[1]" in misuse_results["non-finite controller step"]["logged"][0]
    epoch = misuse_results["doStep 0.5 s ahead from an epoch start"]["logged"][0]
    assert "differs from the FMU time" in epoch
    assert (
        "passes stopTime" in misuse_results["doStep past stopTime from an epoch start"]["logged"][0]
    )
    assert (
        "missing instance name"
        in misuse_results["instantiate with a blank instance name"]["logged"][0]
    )
