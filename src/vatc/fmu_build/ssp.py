"""The system structure of the two FMUs: an SSP 1.0 package and libcosim's OSP file.

``vatc fmu build`` writes beside ``controller.fmu`` and ``plant.fmu``:

``system.ssp``, a zip
(SSP 1.0, "System Structure and Parameterization", Modelica Association) holding
``SystemStructure.ssd`` and the two FMUs under ``resources/``. The SSD declares

- one ``ssd:Component`` per FMU (``type="application/x-fmu-sharedlibrary"``), with a
  ``ssd:Connector`` for each of its inputs and outputs, read from the FMU's own
  ``modelDescription.xml`` (so the structure is that of the binaries, whatever built them);
- the closed loop as ``ssd:Connection`` elements: every plant output to the controller input of the
  same name (q, dq) and every controller output to the plant input of the same name (tau);
- ``ssd:DefaultExperiment`` with the scenario's horizon, and, as an annotation of type
  ``com.opensimulationplatform``, DNV's fixed-step algorithm with the scenario's step (the
  form libcosim reads);
- on the system, an annotation of type ``org.openmodelica``: OMSimulator's fixed-step master
  with the same step (its own importer reads the system type from there; other engines
  ignore annotations of types they do not know).

The description's and the system's names are identifiers (``vatc_paper``): OMSimulator's
importer refuses a name with a space or a dot.

Nothing feeds the controller's reference inputs q_ref, dq_ref, ddq_ref: the controller's
built-in reference is the trajectory source of the system, switched on by a parameter
binding ``builtin_reference = true`` (SSD ``ssd:ParameterBindings``, OSP ``InitialValues``)
for sine–cosine trajectories (the FMU's own default is off: its ports say what it uses).
``vatc cosim`` uses it in both exchange orders, so an engine that steps every FMU and then
exchanges (Jacobi: libcosim) gives ``vatc cosim --order jacobi`` and one that exchanges in
dependency order within a step (Gauss–Seidel: OMSimulator) ``--order gauss-seidel``
(docs/cosim.md).

``OspSystemStructure.xml``, the same system in the format of DNV's Open Simulation Platform
(libcosim, ``cosim`` CLI): the two FMUs by relative path as ``Simulator`` elements, the same
connections as ``VariableConnection`` elements, the start and end time, the base step and the
fixed-step algorithm.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from vatc.fmu_build.names import c_identifier
from vatc.outputs import atomic_path, write_text
from vatc.scenarios import Scenario

SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
OSP = "http://opensimulationplatform.com/SSP/OSPAnnotations"
OMS = "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"
MSMI = "http://opensimulationplatform.com/MSMI/OSPSystemStructure"
OSP_NAME = "OspSystemStructure.xml"
SSD_NAME = "SystemStructure.ssd"
SSP_NAME = "system.ssp"
FMU_TYPE = "application/x-fmu-sharedlibrary"
#: the FMI 2.0 variable types and their SSP connector type elements
TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")


def fmu_ports(fmu: str | os.PathLike) -> list[tuple[str, str, str]]:
    """(name, causality, type) of each input and output of the FMU at ``fmu``, in order."""
    with zipfile.ZipFile(fmu) as zf:
        root = ET.fromstring(zf.read("modelDescription.xml"))
    ports = []
    for var in root.iter("ScalarVariable"):
        causality = var.get("causality", "local")
        if causality not in ("input", "output"):
            continue
        kind = next((child.tag for child in var if child.tag in TYPES), "Real")
        ports.append((var.get("name", ""), causality, kind))
    return ports


def closed_loop(ports: dict[str, list[tuple[str, str, str]]]) -> list[tuple[str, str, str]]:
    """(source FMU, variable, target FMU): every output of one FMU that is an input of the
    other under the same name (plant q, dq -> controller; controller tau -> plant)."""
    links = []
    for source, target in (("plant", "controller"), ("controller", "plant")):
        inputs = {name for name, causality, _ in ports[target] if causality == "input"}
        links += [
            (source, name, target)
            for name, causality, _ in ports[source]
            if causality == "output" and name in inputs
        ]
    return links


def _parameters(scenario: Scenario, role: str) -> dict[str, str]:
    """The parameter values the system sets on ``role``: the controller's built-in
    reference where the trajectory has one (nothing else feeds its reference inputs)."""
    if role == "controller" and scenario.trajectory.kind == "sine_cosine":
        return {"builtin_reference": "true"}
    return {}


def osp_system_structure(scenario: Scenario, fmus: dict[str, Path]) -> str:
    """The text of ``OspSystemStructure.xml`` (FMU paths relative to the file's folder)."""
    ET.register_namespace("", MSMI)

    def sub(parent: ET.Element, tag: str, attrs: dict | None = None, text: str = "") -> ET.Element:
        element = ET.SubElement(parent, f"{{{MSMI}}}{tag}", attrs or {})
        if text:
            element.text = text
        return element

    root = ET.Element(f"{{{MSMI}}}OspSystemStructure", {"version": "0.1"})
    sub(root, "StartTime", text="0.0")
    sub(root, "EndTime", text=repr(float(scenario.horizon)))
    sub(root, "BaseStepSize", text=repr(float(scenario.step)))
    sub(root, "Algorithm", text="fixedStep")
    simulators = sub(root, "Simulators")
    for role, path in fmus.items():
        simulator = sub(simulators, "Simulator", {"name": role, "source": Path(path).name})
        for name, value in _parameters(scenario, role).items():
            initial = sub(sub(simulator, "InitialValues"), "InitialValue", {"variable": name})
            sub(initial, "Boolean", {"value": value})
    connections = sub(root, "Connections")
    ports = {role: fmu_ports(path) for role, path in fmus.items()}
    for source, name, target in closed_loop(ports):
        link = sub(connections, "VariableConnection")
        sub(link, "Variable", {"simulator": source, "name": name})
        sub(link, "Variable", {"simulator": target, "name": name})
    ET.indent(root)
    return ET.tostring(root, encoding="unicode", xml_declaration=True) + "\n"


def system_structure(scenario: Scenario, fmus: dict[str, Path]) -> str:
    """The text of ``SystemStructure.ssd`` for ``fmus`` = {"controller": path, "plant": path}."""
    ET.register_namespace("ssd", SSD)
    ET.register_namespace("ssc", SSC)
    ET.register_namespace("ssv", SSV)
    ET.register_namespace("osp", OSP)
    ET.register_namespace("oms", OMS)
    root = ET.Element(
        f"{{{SSD}}}SystemStructureDescription",
        {"version": "1.0", "name": c_identifier(f"vatc_{scenario.name}")},
    )
    system = ET.SubElement(
        root,
        f"{{{SSD}}}System",
        {
            "name": "closed_loop",
            "description": "controller (11)-(12) and plant, closed by q, dq and tau",
        },
    )
    elements = ET.SubElement(system, f"{{{SSD}}}Elements")
    ports = {role: fmu_ports(path) for role, path in fmus.items()}
    for role, path in fmus.items():
        component = ET.SubElement(
            elements,
            f"{{{SSD}}}Component",
            {"name": role, "type": FMU_TYPE, "source": f"resources/{Path(path).name}"},
        )
        connectors = ET.SubElement(component, f"{{{SSD}}}Connectors")
        for name, causality, kind in ports[role]:
            connector = ET.SubElement(
                connectors, f"{{{SSD}}}Connector", {"name": name, "kind": causality}
            )
            ET.SubElement(connector, f"{{{SSC}}}{kind}")
        parameters = _parameters(scenario, role)
        if parameters:
            binding = ET.SubElement(
                ET.SubElement(component, f"{{{SSD}}}ParameterBindings"),
                f"{{{SSD}}}ParameterBinding",
            )
            values = ET.SubElement(binding, f"{{{SSD}}}ParameterValues")
            parameter_set = ET.SubElement(
                values, f"{{{SSV}}}ParameterSet", {"version": "1.0", "name": f"{role}_values"}
            )
            listed = ET.SubElement(parameter_set, f"{{{SSV}}}Parameters")
            for name, value in parameters.items():
                parameter = ET.SubElement(listed, f"{{{SSV}}}Parameter", {"name": name})
                ET.SubElement(parameter, f"{{{SSV}}}Boolean", {"value": value})
    connections = ET.SubElement(system, f"{{{SSD}}}Connections")
    for source, name, target in closed_loop(ports):
        ET.SubElement(
            connections,
            f"{{{SSD}}}Connection",
            {
                "startElement": source,
                "startConnector": name,
                "endElement": target,
                "endConnector": name,
            },
        )
    oms = ET.SubElement(
        ET.SubElement(system, f"{{{SSD}}}Annotations"),
        f"{{{SSC}}}Annotation",
        {"type": "org.openmodelica"},
    )
    information = ET.SubElement(
        ET.SubElement(oms, f"{{{OMS}}}Annotations"), f"{{{OMS}}}SimulationInformation"
    )
    ET.SubElement(
        information,
        f"{{{OMS}}}FixedStepMaster",
        {"description": "oms-ma", "stepSize": repr(float(scenario.step))},
    )
    experiment = ET.SubElement(
        root,
        f"{{{SSD}}}DefaultExperiment",
        {"startTime": "0.0", "stopTime": repr(float(scenario.horizon))},
    )
    annotations = ET.SubElement(experiment, f"{{{SSD}}}Annotations")
    annotation = ET.SubElement(
        annotations, f"{{{SSC}}}Annotation", {"type": "com.opensimulationplatform"}
    )
    algorithm = ET.SubElement(annotation, f"{{{OSP}}}Algorithm")
    ET.SubElement(
        algorithm, f"{{{OSP}}}FixedStepAlgorithm", {"baseStepSize": repr(float(scenario.step))}
    )
    ET.indent(root)
    return ET.tostring(root, encoding="unicode", xml_declaration=True) + "\n"


def write_system_structure(
    scenario: Scenario, controller: str | os.PathLike, plant: str | os.PathLike
) -> dict[str, Path]:
    """Write ``system.ssp`` (SSD + both FMUs under ``resources/``) and
    ``OspSystemStructure.xml`` beside ``controller``; {"ssp": path, "osp": path}.

    Atomic: each file is written to a temporary file and renamed into place.
    """
    fmus = {"controller": Path(controller), "plant": Path(plant)}
    folder = fmus["controller"].parent
    text = system_structure(scenario, fmus)
    with (
        atomic_path(folder / SSP_NAME) as tmp,
        zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf,
    ):
        zf.writestr(SSD_NAME, text)
        for path in fmus.values():
            zf.write(path, f"resources/{path.name}")
    write_text(folder / OSP_NAME, osp_system_structure(scenario, fmus))
    return {"ssp": folder / SSP_NAME, "osp": folder / OSP_NAME}
