"""Shared fixtures: the FMUs are built once per test session into a temporary folder."""

from __future__ import annotations

import subprocess
from dataclasses import dataclass
from pathlib import Path

import pytest
from fmu_build_driver import unzip

from vatc.fmu_build.builder import build_fmus_detailed, fmi_headers_dir
from vatc.scenarios import Scenario, load_scenario


@dataclass
class Built:
    scenario: Scenario
    controller: Path  # .fmu
    plant: Path
    controller_dir: Path  # unzipped
    plant_dir: Path
    guids: dict


def _build(scenario: Scenario, root: Path, model_identifier: str | None = None) -> Built:
    built = build_fmus_detailed(scenario, root / "out", model_identifier)
    (ctrl, g1), (plant, g2) = built["controller"], built["plant"]
    return Built(
        scenario=scenario,
        controller=ctrl,
        plant=plant,
        controller_dir=unzip(ctrl, root / "controller"),
        plant_dir=unzip(plant, root / "plant"),
        guids={"controller": g1, "plant": g2},
    )


@pytest.fixture(scope="session")
def paper_fmus(tmp_path_factory) -> Built:
    """controller.fmu and plant.fmu of the shipped ``paper`` scenario."""
    return _build(load_scenario("paper"), tmp_path_factory.mktemp("paper_fmus"))


@dataclass
class Built3:
    scenario: Scenario
    controller: Path  # .fmu (FMI 3.0)
    plant: Path
    controller_dir: Path
    plant_dir: Path
    guids: dict
    fmi2: Built  # the FMI 2.0 units of the same build


@pytest.fixture(scope="session")
def fmi3_fmus(tmp_path_factory) -> Built3:
    """The FMI 3.0 and 2.0 units of ``paper`` from one build."""
    root = tmp_path_factory.mktemp("fmi3_fmus")
    sc = load_scenario("paper")
    built = build_fmus_detailed(sc, root / "out", fmi_versions=("2", "3"))
    (c2, g1), (p2, g2) = built["controller"], built["plant"]
    (c3, g3), (p3, g4) = built["controller-fmi3"], built["plant-fmi3"]
    fmi2 = Built(sc, c2, p2, unzip(c2, root / "c2"), unzip(p2, root / "p2"),
                 {"controller": g1, "plant": g2})  # fmt: skip
    return Built3(sc, c3, p3, unzip(c3, root / "c3"), unzip(p3, root / "p3"),
                  {"controller": g3, "plant": g4}, fmi2)  # fmt: skip


@pytest.fixture(scope="session")
def literal_fmus(tmp_path_factory) -> Built:
    """``paper-literal`` (the arm upright: gravity at 180°) under paper's modelIdentifiers."""
    root = tmp_path_factory.mktemp("literal_fmus")
    return _build(load_scenario("paper-literal"), root, model_identifier="vatc_paper")


@pytest.fixture(scope="session")
def two_theta_fmus(tmp_path_factory) -> Built:
    """A variant with two unknowns (theta = [m1, m2]), uniform rods and relative angles."""
    base = load_scenario("paper")
    from vatc.model.description import ArmDescription, Link

    arm = ArmDescription(
        links=(Link.uniform_rod(1.5, 0.8), Link.uniform_rod(4.0, 0.6)),
        angles="relative",
        gravity=9.81,
        gravity_angle=0.3,
        unknown=("m1", "m2"),
        name="rods",
    )
    scenario = base.replace(name="rods", model=arm, gamma=(2.0, 3.0), theta_hat0=(1.0, 3.0))
    return _build(scenario, tmp_path_factory.mktemp("rods_fmus"))


@pytest.fixture(scope="session")
def base_parameter_fmus(tmp_path_factory) -> Built:
    """Link 2 parametrised by its base parameters: theta = [m2, mlc2, J2] (P5 in m, m·lc, J)."""
    base = load_scenario("paper")
    from vatc.model.description import ArmDescription, Link

    arm = ArmDescription(
        links=(Link.uniform_rod(1.5, 0.8), Link(m=4.0, l=0.6, lc=0.35, I=0.02)),
        unknown=("m2", "mlc2", "J2"),
        name="base-parameters",
    )
    scenario = base.replace(
        name="base-parameters", model=arm, gamma=(2.0, 1.0, 0.5), theta_hat0=(3.0, 1.0, 0.4)
    )
    return _build(scenario, tmp_path_factory.mktemp("base_fmus"))


HARNESS = Path(__file__).parents[2] / "benchmarks" / "fmu_step_harness.c"


@pytest.fixture(scope="session")
def harness(tmp_path_factory) -> Path:
    """The C master benchmarks/fmu_step_harness.c, compiled once."""
    exe = tmp_path_factory.mktemp("harness") / "fmu_step_harness"
    subprocess.run(
        ["cc", "-O2", "-g", f"-I{fmi_headers_dir()}", str(HARNESS), "-o", str(exe), "-ldl", "-lm"],
        check=True, capture_output=True,
    )  # fmt: skip
    return exe
