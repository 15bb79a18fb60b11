"""The FMU files: validation, simulation, model structure, sources, atomic writes, CLI."""

from __future__ import annotations

import json
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu
from fmu_build_driver import OK, Slave

from vatc.cli import main
from vatc.fmu_build import FmuBuildError, build_fmus
from vatc.fmu_build.builder import fmu_specs


@pytest.mark.parametrize("role", ["controller", "plant"])
def test_validate_fmu_finds_no_problem(paper_fmus, role):
    assert validate_fmu(str(getattr(paper_fmus, role))) == []


@pytest.mark.parametrize("which", ["two_theta_fmus", "base_parameter_fmus"])
def test_other_arms_validate(which, request):
    fmus = request.getfixturevalue(which)
    assert validate_fmu(str(fmus.controller)) == []
    assert validate_fmu(str(fmus.plant)) == []


def test_simulate_fmu_runs_both(paper_fmus):
    sc = paper_fmus.scenario
    res = simulate_fmu(str(paper_fmus.plant), stop_time=0.2, output_interval=sc.step)
    assert res["q[1]"][0] == sc.q0[0] and np.all(np.isfinite(res["q[2]"]))
    res = simulate_fmu(
        str(paper_fmus.controller), stop_time=0.2, output_interval=sc.step,
        start_values={"kp": 150.0, "lambda_kind": 1},
    )  # fmt: skip
    assert np.all(res["lambda"] == 0.0) and np.all(np.isfinite(res["tau[1]"]))


def test_model_description_declares_the_interface(paper_fmus):
    md = read_model_description(str(paper_fmus.controller))
    by_name = {v.name: v for v in md.modelVariables}
    assert md.guid == paper_fmus.guids["controller"]
    cs = md.coSimulation
    assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate
    for name in ["q[1]", "dq[2]", "q_ref[1]", "dq_ref[2]", "ddq_ref[1]"]:
        assert by_name[name].causality == "input"
    for name in ["tau[1]", "tau[2]", "theta_hat[1]", "e[1]", "s[2]", "lambda"]:
        assert by_name[name].causality == "output"
    assert by_name["tau[1]"].unit == "N.m" and by_name["ddq_ref[1]"].unit == "rad/s2"
    assert by_name["I1"].unit == "kg.m2" and by_name["theta_hat0[1]"].unit == "kg"
    deps = {u.variable.name: {d.name for d in u.dependencies} for u in md.outputs}
    assert {"q[1]", "dq[1]", "q_ref[2]", "ddq_ref[2]"} <= deps["tau[1]"]
    assert "q[2]" not in deps["tau[1]"]  # joint 1's torque needs only joint 1's feedback
    assert deps["e[2]"] == {"q[2]", "q_ref[2]"}
    assert deps["theta_hat[1]"] == set() and deps["lambda"] == set()
    plant = read_model_description(str(paper_fmus.plant))
    assert all(not u.dependencies for u in plant.outputs)  # no feedthrough from tau


def test_scenario_values_become_start_values():
    from vatc.scenarios import load_scenario

    sc = load_scenario("paper")
    sc = sc.replace(kp=123.0, theta_hat0=(4.5,), plant=sc.plant.__class__(parameters={"m1": 1.1}))
    ctrl, plant = fmu_specs(sc)
    c, p = ctrl.by_name(), plant.by_name()
    assert c["kp"].start == 123.0 and c["theta_hat0[1]"].start == 4.5
    assert c["m1"].start == 1.0  # the controller's model keeps the nominal known value
    assert p["m1"].start == 1.1 and p["m2"].start == 10.0  # the plant is the true arm
    assert c["lambda_a"].start == 20.0 and c["lambda_kind"].start == 2
    assert [c[f"reference_amplitude[{i}]"].start for i in (1, 2)] == [1.0, 1.0]


def test_sources_rebuild_elsewhere(paper_fmus, tmp_path):
    """sources/ is self-contained: cc builds a binary that behaves as the shipped one."""
    names = zipfile.ZipFile(paper_fmus.controller).namelist()
    for f in ["fmu.c", "model.c", "fmi2Functions.c", "casadi_functions.c", "config.h",
              "fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h",
              "CMakeLists.txt", "buildDescription.xml"]:  # fmt: skip
        assert f"sources/{f}" in names
    copy = shutil.copytree(paper_fmus.controller_dir, tmp_path / "rebuilt")
    so = next((copy / "binaries").rglob("*.so"))
    so.unlink()
    subprocess.run(
        ["cc", "-O2", "-shared", "-fPIC", f"-I{copy / 'sources'}", str(copy / "sources/fmu.c"),
         "-o", str(so), "-lm"],
        check=True, capture_output=True,
    )  # fmt: skip
    a, b = Slave(paper_fmus.controller_dir), Slave(copy)
    for s in (a, b):
        s.init()
        s.set_array("q", [0.2, -0.3])
        assert s.step(0.0, 1e-3) == OK
    assert a.get("tau[1]", "tau[2]", "theta_hat[1]") == b.get("tau[1]", "tau[2]", "theta_hat[1]")


@pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake not installed")
def test_sources_cmake_build(paper_fmus, tmp_path):
    src = paper_fmus.plant_dir / "sources"
    build = tmp_path / "build"
    for cmd in (["cmake", "-S", str(src), "-B", str(build)], ["cmake", "--build", str(build)]):
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stdout + proc.stderr
    assert (build / "vatc_paper_plant.so").is_file()


def test_failed_compile_leaves_no_partial_fmu(paper_fmus, tmp_path, monkeypatch):
    out = tmp_path / "out"
    out.mkdir()
    old = out / "controller.fmu"
    old.write_bytes(b"previous")
    monkeypatch.setenv("CC", "cc -include /nonexistent/header.h")
    with pytest.raises(FmuBuildError) as err:
        build_fmus(paper_fmus.scenario, out)
    assert "nonexistent/header.h" in str(err.value)  # the compiler's own output
    assert sorted(p.name for p in out.iterdir()) == ["controller.fmu"]  # no temp, no plant
    assert old.read_bytes() == b"previous"


def test_missing_compiler_message(paper_fmus, tmp_path, monkeypatch):
    monkeypatch.setenv("CC", "no-such-compiler-vatc")
    with pytest.raises(FmuBuildError, match="not found"):
        build_fmus(paper_fmus.scenario, tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_cli_build_json_and_errors(tmp_path, monkeypatch):
    runner = CliRunner()
    res = runner.invoke(main, ["fmu", "build", "paper", "--out", str(tmp_path), "--json"])
    assert res.exit_code == 0, res.output
    info = json.loads(res.output)
    system = info.pop("system")  # SSP and OSP files of the FMI 2.0 pair (tests/cosim)
    assert sorted(system) == ["osp", "ssp"] and all(Path(p).is_file() for p in system.values())
    assert sorted(info) == ["controller", "controller-fmi3", "plant", "plant-fmi3"]  # both
    for role in info:
        path = Path(info[role]["path"])
        assert path.is_file() and path.name == f"{role}.fmu"
        assert read_model_description(str(path)).guid == info[role]["guid"]
    monkeypatch.setenv("CC", "no-such-compiler-vatc")
    res = runner.invoke(main, ["fmu", "build", "paper", "--out", str(tmp_path / "x")])
    assert res.exit_code == 2 and "vatc: error:" in res.output and "not found" in res.output
    res = runner.invoke(main, ["fmu", "build", "no-such-scenario"])
    assert res.exit_code == 2


def test_cli_variables_table():
    res = CliRunner().invoke(main, ["fmu", "variables", "paper", "--json"])
    assert res.exit_code == 0
    names = [v["name"] for v in json.loads(res.output)["controller"]]
    assert names[:2] == ["q[1]", "q[2]"] and "lambda" in names and "I2" in names


def test_optimisation_level_by_the_size_of_the_generated_code():
    """-O2 up to 1 MB of CasADi C (every shipped scenario: the panda's controller is 0.11 MB),
    -O1 up to 10 MB (a 50-link chain's controller, 9.3 MB: 413 s of CPU at -O2), -O0 above."""
    from vatc.fmu_build.builder import optimization, optimization_reason

    assert [optimization(b) for b in (21_240, 105_524, 1_000_000)] == ["-O2"] * 3
    assert [optimization(b) for b in (1_000_001, 9_326_330, 10_000_000)] == ["-O1"] * 3
    assert optimization(10_000_001) == "-O0"
    assert optimization_reason(9_326_330).startswith("-O1 (up to 10 MB of generated C")
    assert optimization_reason(20_000_000).startswith("-O0 (above 10 MB of generated C")


def test_a_large_fmu_is_compiled_at_a_lower_level_and_says_so(paper_fmus, tmp_path, monkeypatch):
    """The level reaches the compiler, buildDescription.xml and a stage line before the
    compile (here with the thresholds lowered below the paper's 21 kB controller)."""
    from vatc.fmu_build import builder

    log = tmp_path / "cc.log"
    wrapper = tmp_path / "cc.sh"
    wrapper.write_text(f'#!/bin/sh\necho "$@" >> {log}\nexec cc "$@"\n')
    wrapper.chmod(0o755)
    monkeypatch.setenv("CC", str(wrapper))
    monkeypatch.setattr(builder, "OPTIMIZATION", ((1_000, "-O2"), (10_000, "-O1")))
    lines: list[str] = []
    built = builder.build_fmus_detailed(
        paper_fmus.scenario, tmp_path / "out", progress=lines.append
    )
    commands = log.read_text().splitlines()
    assert [c.split()[0] for c in commands] == ["-O0", "-O1"]  # controller 21 kB, plant 6 kB
    assert lines[0].startswith("controller (FMI 2.0): 0.0 MB of generated C: compiling at -O0")
    assert "C generated and compiled at -O0" in lines[1]
    assert lines[2].startswith("plant (FMI 2.0): 0.0 MB of generated C: compiling at -O1")
    for role, level in (("controller", "-O0"), ("plant", "-O1")):
        with zipfile.ZipFile(built[role][0]) as zf:
            text = zf.read("sources/buildDescription.xml").decode()
        assert f'compilerOptions="{level}"' in text
