"""Scenarios whose [model] names a URDF: the shipped ur5 and panda, relative paths, errors."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from vatc.scenarios import load_scenario, scenario_text

pytest.importorskip("pinocchio")  # the test extra brings example-robot-data with it


@pytest.mark.parametrize(
    "name, n, theta",
    [("ur5", 6, [2.275, 0.1879]), ("panda", 7, [3.587895, 1.495522])],
)
def test_shipped_urdf_scenarios(name, n, theta):
    sc = load_scenario(name)
    assert sc.model.n == n and len(sc.q0) == n and sc.trajectory.n == n
    np.testing.assert_allclose(sc.model.theta(), theta, rtol=1e-12)
    # the reference starts at the home pose + A sin(phase)
    q_d0, _, _ = sc.trajectory.evaluate(0.0)
    assert np.max(np.abs(q_d0 - np.array(sc.q0))) < 0.5


def _scenario(tmp_path, **model):
    """ur5.toml with its [model] table changed, written beside a copy of the UR5 URDF."""
    text = scenario_text("ur5")[1]
    for key, value in model.items():
        old = next(line for line in text.splitlines() if line.startswith(f"{key} ="))
        text = text.replace(old, f"{key} = {value}")
    path = tmp_path / "mine.toml"
    path.write_text(text)
    return path


def test_relative_urdf_path(tmp_path):
    """urdf = "robot.urdf" is found beside the scenario file, whatever the working folder."""
    from vatc.model.urdf import resolve_urdf

    src = resolve_urdf("package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf")
    (tmp_path / "robot.urdf").write_text(src.read_text())
    sc = load_scenario(str(_scenario(tmp_path, urdf='"robot.urdf"')))
    assert sc.model.n == 6 and sc.model.urdf == str(tmp_path / "robot.urdf")


def test_bad_link_is_one_line_exit_2(tmp_path):
    path = _scenario(tmp_path, tip_link='"no_such_link"')
    run = subprocess.run(
        [sys.executable, "-m", "vatc", "simulate", str(path)], capture_output=True, text=True
    )
    assert run.returncode == 2
    assert run.stderr.count("\n") == 1
    assert f"{path}: model.tip_link: expected a link of ur5_robot.urdf" in run.stderr


def test_fmu_variables_of_a_urdf_arm():
    """The FMUs' parameter tables name the ten parameters per body with their units."""
    from vatc.fmu_build.model_description import controller_spec, plant_spec

    sc = load_scenario("ur5")
    plant = {v.name: v for v in plant_spec(sc).variables}
    assert len([v for v in plant.values() if v.causality == "parameter"]) >= 60
    assert (plant["m6"].unit, plant["mc6_x"].unit, plant["I6_zz"].unit) == ("kg", "kg.m", "kg.m2")
    assert plant["I6_zz"].start == pytest.approx(sc.model.parameter_values()["I6_zz"])
    assert "first moment m*c x of body 6" in plant["mc6_x"].description
    ctl = controller_spec(sc, {})
    assert "ur5_robot.urdf" in plant_spec(sc).description
    theta_hat = [v for v in ctl.variables if v.name.startswith("theta_hat[")]
    assert [v.unit for v in theta_hat] == ["kg", "kg"]
