"""Issue 14.3: every output option against a target it cannot write — a folder of that
name, a virtual filesystem, a full disk — gives one line naming the option and the path, a
non-zero exit, no temporary file left (beside the target or in TMPDIR), and leaves an
existing file at the target intact. Table-driven: one row per output option."""

from __future__ import annotations

import errno
import os
from pathlib import Path

import numpy as np
import pytest
from hostile import (
    error_lines,
    full_disk_available,
    leftovers,
    run_on_full_disk,
    run_vatc,
    short_scenario,
)

from vatc import outputs
from vatc.errors import VatcInputError, VatcOutputError
from vatc.simulation.results import write_csv

# id: (command and options before the target, option, "file" or "dir", file inside a dir)
OUTPUTS = {
    "simulate --csv": (["simulate", "{scenario}", "--csv"], "--csv", "file", None),
    "cosim --csv": (["cosim", "{scenario}", "--csv"], "--csv", "file", None),
    "cosim --rrd": (["cosim", "{scenario}", "--rrd"], "--rrd", "file", None),
    "verify --report": (
        ["verify", "{scenario}", "-q", "--no-run", "--samples", "100", "--report"],
        "--report",
        "file",
        None,
    ),
    "compare --plot": (
        ["compare", "{scenario}", "--plot"],
        "--plot",
        "dir",
        "short-fig2-tracking-error.png",
    ),
    "fmu build --out": (["fmu", "build", "{scenario}", "--out"], "--out", "dir", "controller.fmu"),
}


def _args(row: str, scenario: Path, target: Path) -> list[str]:
    head, _, _, _ = OUTPUTS[row]
    return [a.replace("{scenario}", str(scenario)) for a in head] + [str(target)]


def _one_error_line(stderr: str, option: str) -> str:
    assert "Traceback" not in stderr, stderr[-2000:]
    lines = error_lines(stderr)
    assert len(lines) == 1, stderr[-2000:]
    assert option in lines[0], lines[0]
    return lines[0]


@pytest.mark.parametrize("row", sorted(OUTPUTS))
def test_a_folder_where_the_file_goes(work, row):
    cwd, tmpdir = work
    _, option, kind, inner = OUTPUTS[row]
    scenario = short_scenario(cwd)
    if kind == "file":
        target = cwd / "out.file"
        target.mkdir()
        blocker = target
    else:
        target = cwd / "outdir"
        blocker = target / inner
        blocker.mkdir(parents=True)
    (blocker / "keep").write_text("x")
    out = run_vatc(_args(row, scenario, target), cwd, tmpdir)
    assert out.returncode == 2, out.stderr[-2000:]
    line = _one_error_line(out.stderr, option)
    assert "folder" in line or "directory" in line, line
    assert (blocker / "keep").read_text() == "x"
    assert leftovers(cwd, tmpdir) == []


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="needs a /proc filesystem")
@pytest.mark.parametrize("row", sorted(OUTPUTS))
def test_a_virtual_filesystem(work, row):
    cwd, tmpdir = work
    _, option, kind, _ = OUTPUTS[row]
    target = Path("/proc/vatc-out.file") if kind == "file" else Path("/proc")
    out = run_vatc(_args(row, short_scenario(cwd), target), cwd, tmpdir)
    assert out.returncode == 2, out.stderr[-2000:]
    line = _one_error_line(out.stderr, option)
    assert "/proc" in line, line
    assert leftovers(cwd, tmpdir) == []


FULL = full_disk_available()


# the rows whose output is far larger than 64 KiB: the disk fills while they write
FILLS_UP = ["simulate --csv", "cosim --csv", "cosim --rrd", "fmu build --out"]


@pytest.mark.skipif(FULL is not None, reason=f"full-disk tests skipped: {FULL}")
@pytest.mark.parametrize(
    "row, free",
    [(row, 0) for row in sorted(OUTPUTS)] + [(row, 64 * 1024) for row in FILLS_UP],
)
def test_a_full_disk(work, row, free):
    cwd, tmpdir = work
    _, option, kind, inner = OUTPUTS[row]
    mount = cwd / "full"
    target = mount / "out.file" if kind == "file" else mount
    existing = target if kind == "file" else mount / inner
    rc, stderr, listing, content = run_on_full_disk(
        _args(row, short_scenario(cwd), target), mount, existing, cwd, tmpdir, free
    )
    assert rc != 0, stderr[-2000:]
    line = _one_error_line(stderr, option)
    assert str(mount) in line and "No space left on device" in line, line
    assert content == "old", "the existing file at the target was replaced"
    assert set(listing) <= {"filler", existing.name}, listing
    assert leftovers(tmpdir) == []


# -- in-process: the writer itself ------------------------------------------------------------
@pytest.mark.parametrize("code", [errno.ENOSPC, errno.EROFS, errno.EDQUOT, errno.EIO])
def test_a_failing_write_keeps_the_old_file_and_names_the_option(tmp_path, monkeypatch, code):
    path = tmp_path / "run.csv"
    path.write_text("old\n")
    outputs.output_folder("--csv", path)

    def fail(*args, **kwargs):
        raise OSError(code, os.strerror(code))

    monkeypatch.setattr(np, "savetxt", fail)
    with pytest.raises(VatcOutputError) as err:
        write_csv(path, {"time": np.zeros(3)})
    assert str(err.value) == f"--csv: cannot write {path}: {os.strerror(code)}"
    assert isinstance(err.value, OSError)
    assert path.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.csv"]
    assert outputs._TEMPORARIES == set()


def test_a_signal_before_the_rename_commits_nothing(tmp_path):
    from vatc import interrupts
    from vatc.errors import Interrupted

    path = tmp_path / "r.md"
    path.write_text("old")
    interrupts._state.update(received=15, raised=False)
    try:
        with pytest.raises(Interrupted):
            outputs.write_text(path, "new")
    finally:
        interrupts._state.update(received=None, raised=False)
    assert path.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.md"]


def test_registered_temporaries_are_removed(tmp_path):
    f, d = tmp_path / "f.tmp", tmp_path / "d"
    f.write_text("x")
    d.mkdir()
    (d / "inner").write_text("y")
    with outputs.temporary(f), outputs.temporary(d):
        assert outputs._TEMPORARIES == {f, d}
        outputs.remove_temporaries()
        assert not f.exists() and not d.exists()
    assert outputs._TEMPORARIES == set()


def test_an_existing_folder_is_refused_before_any_work(tmp_path):
    (tmp_path / "x.csv").mkdir()
    with pytest.raises(VatcInputError, match="a file name, not a folder"):
        outputs.output_folder("--csv", tmp_path / "x.csv")
