"""What an FMU says it is: modelIdentifier, what it was built from, hostile names (issue 9
point 1, issue 12 point 2, issue 14 point 4), and ``vatc cosim`` refusing FMUs of another
arm."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest
from click.testing import CliRunner
from fmpy import read_model_description
from fmpy.validation import validate_fmu
from fmu_build_driver import OK, Slave

from vatc.cli import main
from vatc.errors import VatcInputError
from vatc.fmu_build.builder import build_fmus_detailed
from vatc.fmu_build.model_description import read_built_from
from vatc.fmu_build.names import MAX_IDENTIFIER, c_comment, c_identifier, c_string, xml_text
from vatc.fmu_build.variables import model_identifiers
from vatc.model.description import ArmDescription
from vatc.scenarios import load_scenario

HOSTILE = [
    "../../etc/passwd",
    "a/b\\c",
    "quote\"'s <&> ]]> --> */ /* ??= %s %n",
    "ctl\x00\x01\x07\x1b[31m\t\n\r\x7f",
    "é 漢字 \U0001f916",
    "x" * 300,
]


@pytest.mark.parametrize("name", HOSTILE)
def test_sanitisers_keep_each_target_valid(name):
    ident = c_identifier(name)
    assert re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", ident) and len(ident) <= MAX_IDENTIFIER
    literal = c_string(name)
    assert re.fullmatch(r'"([ !#-/0->@-\[\]-~]|\\[0-7]{3})*"', literal), literal
    comment = c_comment(name)
    assert "*/" not in comment and "\n" not in comment
    text = xml_text(name)
    node = ET.fromstring(ET.tostring(ET.Element("x", {"v": text}), "unicode"))
    assert node.get("v") == text  # well-formed and read back unchanged
    assert len(xml_text(name)) <= 200


def test_long_names_stay_distinct():
    a, b = c_identifier("y" * 300 + "a"), c_identifier("y" * 300 + "b")
    assert a != b and len(a) == len(b) == MAX_IDENTIFIER


@pytest.fixture(scope="module")
def hostile_build(tmp_path_factory):
    """Both FMUs of a scenario and arm with hostile names (one build: every target at once)."""
    base = load_scenario("paper")
    name = "".join(HOSTILE[:4]) + HOSTILE[5]
    arm = ArmDescription(links=base.model.links, unknown=base.model.unknown, name=name)
    sc = base.replace(name=name, model=arm)
    root = tmp_path_factory.mktemp("hostile")
    return sc, root, build_fmus_detailed(sc, root / "out")


def test_hostile_names_give_valid_fmus_written_where_asked(hostile_build):
    sc, root, built = hostile_build
    assert sorted(p.name for p in (root / "out").iterdir()) == ["controller.fmu", "plant.fmu"]
    for role, (path, guid) in built.items():
        assert validate_fmu(str(path)) == []  # well-formed, schema-valid modelDescription.xml
        md = read_model_description(str(path))
        assert md.guid == guid and "../../etc/passwd" in md.modelName
        ident = md.coSimulation.modelIdentifier
        assert re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", ident) and ident.endswith("_" + role)
        with zipfile.ZipFile(path) as zf:
            assert all(".." not in n.split("/") and not n.startswith("/") for n in zf.namelist())
            xml = zf.read("modelDescription.xml").decode()
            assert read_built_from(xml)["scenario"] == sc.name  # JSON escapes what XML cannot


def test_hostile_names_fmus_run(hostile_build, tmp_path):
    _, _, built = hostile_build
    for role, (path, _) in built.items():
        d = tmp_path / role
        with zipfile.ZipFile(path) as zf:
            zf.extractall(d)
        s = Slave(d)
        s.init()
        assert s.step(0.0, 1e-3) == OK
        s.free()


def test_model_identifier_from_scenario_and_option(tmp_path):
    assert model_identifiers(load_scenario("paper-literal")) == {
        "controller": "vatc_paper_literal_controller",
        "plant": "vatc_paper_literal_plant",
    }
    assert model_identifiers(load_scenario("paper"), "arm7")["plant"] == "arm7_plant"
    with pytest.raises(VatcInputError, match="--model-identifier"):
        model_identifiers(load_scenario("paper"), "7arm")
    res = CliRunner().invoke(main, ["fmu", "build", "--model-identifier", "a-b", "--out",
                                    str(tmp_path)])  # fmt: skip
    assert res.exit_code == 2 and "--model-identifier" in res.output
    assert list(tmp_path.iterdir()) == []


def test_fmus_carry_what_they_were_built_from(paper_fmus):
    for role in ("controller", "plant"):
        d = getattr(paper_fmus, f"{role}_dir")
        info = json.loads((d / "resources" / "vatc_build.json").read_text())
        annotated = read_built_from((d / "modelDescription.xml").read_text())
        assert info == {**annotated, "guid": paper_fmus.guids[role]}
        assert info["scenario"] == "paper" and info["fmu"] == role
        assert info["structure"]["gravity_angle"] == 0.0 and info["structure"]["n"] == 2
        assert info["structure"]["unknown"] == ["m2"]
        assert info["parameter_values"]["m2"] == 10.0


def test_cosim_refuses_fmus_of_another_arm(paper_fmus, tmp_path):
    """FMUs built from paper (hanging arm) under the paper-literal scenario (upright arm):
    exit 2, one line naming what differs, before any step."""
    args = ["cosim", "paper-literal", "--controller", str(paper_fmus.controller), "--plant",
            str(paper_fmus.plant), "--no-progress"]  # fmt: skip
    # the venv's own vatc (not one from PATH: the test runs without the venv activated)
    vatc = str(Path(sys.executable).parent / "vatc")
    proc = subprocess.run([vatc, *args], capture_output=True, text=True, timeout=300,
                          cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 2, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "--controller" in lines[0] and "gravity_angle" in lines[0], lines
    assert "'paper'" in lines[0] and "3.14159" in lines[0]


def test_built_from_check_passes_the_scenario_they_were_built_from(paper_fmus, literal_fmus):
    from vatc.cosim.fmus import check_built_from, load_fmu

    for built, other in ((paper_fmus, "paper-literal"), (literal_fmus, "paper")):
        with load_fmu(built.plant, "plant", [], [], "--plant") as fmu:
            check_built_from(fmu, built.scenario)  # no error
            with pytest.raises(VatcInputError, match="gravity_angle"):
                check_built_from(fmu, load_scenario(other))
