"""Shared fixtures of the co-simulation tests: one FMU build of the paper scenario."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import pytest

from vatc.scenarios import load_scenario


@pytest.fixture(scope="session")
def paper():
    return load_scenario("paper")


@pytest.fixture(scope="session")
def fmus(tmp_path_factory, paper):
    """The controller and plant FMUs of the paper scenario (built once)."""
    from vatc.fmu_build import build_fmus

    return build_fmus(paper, tmp_path_factory.mktemp("cosim-fmus"))


@pytest.fixture(scope="session")
def short_toml(tmp_path_factory) -> Path:
    """The paper scenario over 0.5 s, as a TOML file (for the CLI)."""
    from vatc.scenarios import scenario_text

    _, text = scenario_text("paper")
    assert "horizon = 10.0" in text
    path = tmp_path_factory.mktemp("cosim-scenarios") / "short.toml"
    path.write_text(text.replace("horizon = 10.0", "horizon = 0.5"), encoding="utf-8")
    return path


@pytest.fixture(scope="session")
def rrd_rows():
    """rrd_rows(path): rows per entity on sim_time, read back with rerun's own reader."""
    return _rrd_rows


def _rrd_rows(path: Path) -> dict[str, int]:
    """Rows per entity path on the sim_time timeline, read back with rerun's own reader."""
    from rerun.chunk import RrdReader

    rows: dict[str, int] = defaultdict(int)
    for chunk in RrdReader(path).stream():
        if not chunk.is_static and "sim_time" in chunk.timeline_names:
            rows[chunk.entity_path] += chunk.num_rows
    return dict(rows)


@pytest.fixture(scope="session")
def series():
    """The time-series entities of one run of the paper arm (2 joints, 1 unknown), docs/cosim.md."""
    return [
        "/joint1/q", "/joint1/q_ref", "/joint2/q", "/joint2/q_ref", "/error/e1", "/error/e2",
        "/torque/tau1", "/torque/tau2", "/theta/theta_hat1", "/theta/theta1", "/lyapunov/V",
        "/lambda/lambda", "/speed/dq_norm", "/speed/gamma_bar", "/arm/links", "/arm/reference",
    ]  # fmt: skip


@pytest.fixture(scope="session")
def built(tmp_path_factory):
    """``vatc fmu build paper --out DIR``: the two FMUs and system.ssp (the system that other
    engines run: test_libcosim.py, test_ssp_gauss_seidel.py)."""
    import json

    from click.testing import CliRunner

    from vatc.cli import main

    out = tmp_path_factory.mktemp("ssp")
    res = CliRunner().invoke(main, ["fmu", "build", "paper", "--out", str(out), "--json"])
    assert res.exit_code == 0, res.output
    info = json.loads(res.stdout)
    assert info["system"] == {
        "ssp": str(out / "system.ssp"),
        "osp": str(out / "OspSystemStructure.xml"),
    }
    return out


@pytest.fixture(scope="session")
def vatc_cosim():
    """vatc_cosim(built, folder, order): ``vatc cosim paper --order ORDER --csv`` over the FMUs
    of ``built``; {"q", "dq", "tau", "theta_hat": (N + 1, size)} read back from the CSV."""
    return _vatc_cosim


def _vatc_cosim(built: Path, folder: Path, order: str) -> dict:
    import numpy as np
    from click.testing import CliRunner

    from vatc.cli import main
    from vatc.simulation.results import read_csv

    csv = folder / f"{order}.csv"
    res = CliRunner().invoke(
        main,
        ["cosim", "paper", "--order", order, "--csv", str(csv), "--no-progress",
         "--controller", str(built / "controller.fmu"), "--plant", str(built / "plant.fmu")],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    data = read_csv(csv)
    sizes = {"q": 2, "dq": 2, "tau": 2, "theta_hat": 1}
    return {
        key: np.column_stack([data[f"{key}[{i}]"] for i in range(1, size + 1)])
        for key, size in sizes.items()
    }
