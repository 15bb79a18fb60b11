"""Random FMI 3.0 and 2.0 call sequences (call_sequences.py) against a model of the standard's
co-simulation state machine, on the controller and the plant (issue 21): every call's status is
the model's (refused: fmi*Error with an Error message; allowed: OK, or Discard where the model
allows it), the values read back are the ones set (or restored with an FMU state), FMI 3.0
logging follows loggingOn, FMI 2.0 frees every block it allocated. The sequences run in a
subprocess, so a crash fails the test with its seed and its calls.

VATC_FUZZ_SEQUENCES=2000 for a long run (default 200 sequences of 25 calls per FMU)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).with_name("call_sequences.py")
CALLS = 25


def _dir(fmi3_fmus, unit: str) -> Path:
    role, version = unit.split("-")
    built = fmi3_fmus if version == "fmi3" else fmi3_fmus.fmi2
    return getattr(built, f"{role}_dir")


def _crash_report(stdout: str, proc: subprocess.CompletedProcess) -> str:
    """The seed and the calls of the sequence that was running when the process ended."""
    rows = [json.loads(x) for x in stdout.splitlines() if x.startswith('{"seed"')]
    calls = [r for r in rows if "call" in r]
    if not calls:
        return f"exit {proc.returncode} before any call: {proc.stderr[-1500:]}"
    seed = calls[-1]["seed"]
    sequence = [r["call"] for r in calls if r["seed"] == seed]
    return (f"exit {proc.returncode} (a crash?) in seed {seed}, at its call {len(sequence)}: "
            f"{json.dumps(sequence)}\nstderr: {proc.stderr[-1500:]}")  # fmt: skip


@pytest.mark.parametrize("unit", ["controller-fmi3", "plant-fmi3", "controller-fmi2", "plant-fmi2"])
def test_random_call_sequences_follow_the_state_machine(fmi3_fmus, unit):
    n = int(os.environ.get("VATC_FUZZ_SEQUENCES", "200"))
    d = _dir(fmi3_fmus, unit)
    cmd = [sys.executable, str(SCRIPT), str(d), "--seeds", f"0:{n}", "--calls", str(CALLS)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60 + n)
    rows = [json.loads(x) for x in proc.stdout.splitlines() if x.startswith("{")]
    assert proc.returncode == 0 and rows and "summary" in rows[-1], _crash_report(proc.stdout, proc)
    failures = [r for r in rows if "failure" in r]
    replay = f"python {SCRIPT} {d} --seeds SEED:SEED+1"
    assert not failures, (
        "\n".join(
            f"seed {r['seed']}: {r['failure']}\n  {json.dumps(r['sequence'][-6:])}"
            for r in failures[:3]
        )
        + f"\n({len(failures)} failed sequences; replay one with {replay})"
    )
    summary = rows[-1]["summary"]
    assert summary["fmi"] == (3 if unit.endswith("fmi3") else 2)
    assert summary["sequences"] == n and summary["calls"] >= n * CALLS
    # the sequences reach misuse and discarded steps, not only the happy path
    assert summary["refused"] > n * 3 and summary["discarded"] > 0, summary
