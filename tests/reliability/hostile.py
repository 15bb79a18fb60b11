"""Helpers of the hostile-input suite: scenario data covering every key, its numeric leaves,
and running ``vatc`` as a subprocess with a private TMPDIR (what it leaves there shows)."""

from __future__ import annotations

import copy
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

from vatc.scenarios import scenario_text, shipped_names

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

Path_ = tuple  # a path into TOML data: keys and list indices


def shipped_data(name: str) -> dict:
    return tomllib.loads(scenario_text(name)[1])


def base_scenarios() -> dict[str, dict]:
    """Scenario data that together use every numeric key the loader knows: the shipped
    scenarios plus variants with the other trajectory kinds, λ schedules, link forms and
    gravity given in degrees."""
    out = {name: shipped_data(name) for name in shipped_names()}
    paper = shipped_data("paper")
    quintic = copy.deepcopy(paper)
    quintic["trajectory"] = {
        "kind": "quintic",
        "q_start": [0.0, 0.1],
        "q_end": [0.5, 0.2],
        "duration": 2.0,
        "start_time": 0.5,
    }
    quintic["lambda_schedule"] = {"kind": "power", "a": 5.0, "p": 1.5}
    quintic["model"]["links"] = [
        {"m": 1.0, "l": 1.0, "lc": 0.5, "I": 0.1},
        {"m": 2.0, "l": 0.8, "lc": 0.4, "I": 0.05},
    ]
    quintic["model"]["gravity_direction"] = 30.0
    out["variant-quintic-power"] = quintic
    setpoint = copy.deepcopy(paper)
    setpoint["trajectory"] = {"kind": "setpoint", "q": [0.2, -0.3]}
    setpoint["lambda_schedule"] = {"kind": "sigma", "sigma": 0.5}
    setpoint["plant"] = {
        "parameters": {"m1": 1.1, "l2": 1.05},
        "disturbance": {"amplitude": [0.5, 0.2], "omega": 3.0},
    }
    out["variant-setpoint-sigma"] = setpoint
    return out


def numeric_leaves(data: object, path: Path_ = ()) -> Iterator[tuple[Path_, object]]:
    """Every number in ``data`` (not bools), with its path."""
    if isinstance(data, dict):
        for key, value in data.items():
            yield from numeric_leaves(value, (*path, key))
    elif isinstance(data, list):
        for i, value in enumerate(data):
            yield from numeric_leaves(value, (*path, i))
    elif isinstance(data, (int, float)) and not isinstance(data, bool):
        yield path, data


def replaced(data: dict, path: Path_, value: object) -> dict:
    out = copy.deepcopy(data)
    node = out
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return out


def dotted(path: Path_) -> str:
    return ".".join(str(p) for p in path)


# PYTHONPATH: a checkout run with its sources first (a worktree beside an editable install)
ENV_KEEP = ("PATH", "HOME", "LANG", "LC_ALL", "CC", "VIRTUAL_ENV", "PYTHONPATH")


def vatc_env(tmpdir: Path, **extra: str) -> dict[str, str]:
    """A clean environment with a private TMPDIR (to find what a run leaves there)."""
    env = {k: os.environ[k] for k in ENV_KEEP if k in os.environ}
    # a private FMU cache beside TMPDIR: each test builds its own, none writes the user's
    cache = str(tmpdir.parent / "fmu-cache")
    env.update(TMPDIR=str(tmpdir), PYTHONUNBUFFERED="1", VATC_CACHE_DIR=cache, **extra)
    return env


def run_vatc(args: list[str], cwd: Path, tmpdir: Path, timeout: float = 120, **env: str):
    """``python -m vatc ARGS`` in ``cwd`` with TMPDIR = ``tmpdir``."""
    return subprocess.run(
        [sys.executable, "-m", "vatc", *args],
        cwd=cwd,
        env=vatc_env(tmpdir, **env),
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def error_lines(stderr: str) -> list[str]:
    """The ``vatc: ...`` lines of stderr (progress lines have a stage prefix)."""
    return [line for line in stderr.splitlines() if line.startswith("vatc:")]


def leftovers(*folders: Path) -> list[str]:
    """Temporary files or folders vatc may leave: names with .tmp, vatc- prefixes, probes."""
    found = []
    for folder in folders:
        for p in folder.rglob("*"):
            name = p.name
            if ".tmp" in name or name.startswith(("vatc-", ".vatc-")) or name.endswith(".tmp"):
                found.append(str(p.relative_to(folder)))
    return sorted(found)


def short_scenario(folder: Path, horizon: float = 1.0, name: str | None = None) -> Path:
    """short.toml in ``folder``: the paper scenario with a shorter horizon, named after the
    file (``short``) or ``name``."""
    import json
    import re

    text = scenario_text("paper")[1]
    text = re.sub(r"(?m)^horizon = .*$", f"horizon = {horizon}", text)
    if name is not None:  # a top-level key: before the first table
        text = f"name = {json.dumps(name)}\n" + text
    path = folder / "short.toml"
    path.write_text(text, encoding="utf-8")
    return path


def full_disk_available() -> str | None:
    """None if a private mount namespace with a tmpfs can be made here, else why not."""
    import shutil
    import tempfile

    if not sys.platform.startswith("linux") or shutil.which("unshare") is None:
        return "needs Linux and unshare(1)"
    with tempfile.TemporaryDirectory() as d:
        out = subprocess.run(
            ["unshare", "-rm", "sh", "-c", f"mount -t tmpfs -o size=64k tmpfs {d}"],
            capture_output=True,
            text=True,
        )
    if out.returncode != 0:
        return f"no private mount namespace here: {out.stderr.strip()[:200]}"
    return None


def run_on_full_disk(
    args: list[str], mount: Path, existing: Path, cwd: Path, tmpdir: Path, free: int = 0
) -> tuple[int, str, list[str], str]:
    """Run ``vatc ARGS`` with ``mount`` a full 256 KiB tmpfs (in a private mount namespace)
    that holds ``existing`` (content "old") and a filler taking every free block but
    ``free`` bytes (so that a run can start writing and fill the disk on the way).

    Returns (exit code, stderr, the names left in ``mount``, the content of ``existing``);
    the mount disappears with the namespace, so they are read inside it."""
    import shlex

    mount.mkdir(parents=True, exist_ok=True)
    report = cwd / ".report"
    report.mkdir()
    vatc = " ".join(shlex.quote(a) for a in [sys.executable, "-m", "vatc", *args])
    m, e, r = shlex.quote(str(mount)), shlex.quote(str(existing)), shlex.quote(str(report))
    script = f"""set -e
mount -t tmpfs -o size=256k tmpfs {m}
mkdir -p "$(dirname {e})"
printf old > {e}
dd if=/dev/zero of={m}/filler bs=4096 2>/dev/null || true
truncate -s -{int(free)} {m}/filler
set +e
{vatc} > {r}/stdout 2> {r}/stderr
echo $? > {r}/rc
ls -A {m} > {r}/listing
ls -A "$(dirname {e})" >> {r}/listing
cat {e} > {r}/content
"""
    subprocess.run(
        ["unshare", "-rm", "sh", "-c", script],
        cwd=cwd,
        env=vatc_env(tmpdir),
        check=True,
        timeout=300,
    )
    listing = sorted(set((report / "listing").read_text().split()))
    return (
        int((report / "rc").read_text()),
        (report / "stderr").read_text(),
        listing,
        (report / "content").read_text(),
    )
