"""``modelDescription.xml`` (FMI 2.0 co-simulation) of one :class:`~.variables.FmuSpec`,
written with ``xml.etree.ElementTree`` (every attribute and text escaped by the library;
free text passed through :func:`vatc.fmu_build.names.xml_text` first).

What the FMU was built from (:func:`vatc.fmu_build.variables.built_from`) is stored as JSON
in ``<VendorAnnotations><Tool name="vatc"><BuiltFrom>`` (and in ``resources/``).
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

from vatc import __version__
from vatc.control.schedules import KINDS as LAMBDA_KINDS
from vatc.fmu_build.variables import (
    LAMBDA_KIND_TYPE,
    UNITS,
    FmuSpec,
    Variable,
    controller_spec,
    plant_spec,
)

# controller_spec and plant_spec are imported from here by vatc.cosim.master
__all__ = ["controller_spec", "model_description_xml", "number", "plant_spec"]

#: The vendor annotation tool name under which vatc stores what the FMU was built from.
TOOL = "vatc"

LOG_CATEGORIES = (
    ("logStatusError", "calls that return fmi2Error"),
    ("logStatusDiscard", "steps that return fmi2Discard"),
    ("logAll", "every call (with fmi2SetDebugLogging)"),
)


def number(value: float | int | bool) -> str:
    """An attribute value: ``true``/``false``, integers as such, floats by ``repr``."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    return repr(float(value))


def _sub(parent: ET.Element, tag: str, **attrs: str | None) -> ET.Element:
    return ET.SubElement(parent, tag, {k: v for k, v in attrs.items() if v is not None})


def _co_simulation(root: ET.Element, spec: FmuSpec, source_files: list[str]) -> None:
    cs = _sub(
        root,
        "CoSimulation",
        modelIdentifier=spec.model_identifier,
        canHandleVariableCommunicationStepSize="true",
        canGetAndSetFMUstate="true",
        canSerializeFMUstate="true",
        canNotUseMemoryManagementFunctions="false",
        canInterpolateInputs="false",
        maxOutputDerivativeOrder="0",
        providesDirectionalDerivative="false",
    )
    files = _sub(cs, "SourceFiles")
    for name in source_files:
        _sub(files, "File", name=name)


def _scalar_variable(parent: ET.Element, v: Variable) -> None:
    sv = _sub(
        parent,
        "ScalarVariable",
        name=v.name,
        valueReference=str(v.value_reference),
        description=v.description,
        causality=v.causality,
        variability=v.variability,
        initial=v.initial,
    )
    _sub(
        sv,
        v.type,
        declaredType=LAMBDA_KIND_TYPE if v.type == "Enumeration" else None,
        unit=v.unit,
        min=None if v.minimum is None else number(v.minimum),
        max=None if v.maximum is None else number(v.maximum),
        start=None if v.start is None else number(v.start),
    )


def model_description_xml(spec: FmuSpec, guid: str, source_files: list[str]) -> str:
    """modelDescription.xml (FMI 2.0 co-simulation) for ``spec``."""
    root = ET.Element(
        "fmiModelDescription",
        {
            "fmiVersion": "2.0",
            "modelName": spec.model_name,
            "guid": guid,
            "description": spec.description,
            "generationTool": f"vatc {__version__} (CasADi code generation)",
            "variableNamingConvention": "structured",
            "numberOfEventIndicators": "0",
        },
    )
    _co_simulation(root, spec, source_files)
    units = _sub(root, "UnitDefinitions")
    for u in sorted({v.unit for v in spec.variables if v.unit}):
        _sub(_sub(units, "Unit", name=u), "BaseUnit", **{k: str(e) for k, e in UNITS[u].items()})
    if any(v.type == "Enumeration" for v in spec.variables):
        enum = _sub(_sub(_sub(root, "TypeDefinitions"), "SimpleType", name=LAMBDA_KIND_TYPE),
                    "Enumeration")  # fmt: skip
        for i, kind in enumerate(LAMBDA_KINDS, start=1):
            _sub(enum, "Item", name=kind, value=str(i))
    categories = _sub(root, "LogCategories")
    for name, text in LOG_CATEGORIES:
        _sub(categories, "Category", name=name, description=text)
    start, stop, step = map(number, spec.default_experiment)
    _sub(root, "DefaultExperiment", startTime=start, stopTime=stop, stepSize=step)
    if spec.built_from:
        tool = _sub(_sub(root, "VendorAnnotations"), "Tool", name=TOOL)
        _sub(tool, "BuiltFrom", format="json").text = json.dumps(spec.built_from, sort_keys=True)
    variables = _sub(root, "ModelVariables")
    index = {}
    for k, v in enumerate(spec.variables, start=1):
        index[v.name] = k
        variables.append(ET.Comment(f" {k} "))
        _scalar_variable(variables, v)
    structure = _sub(root, "ModelStructure")
    outputs = [v for v in spec.variables if v.causality == "output"]
    block = _sub(structure, "Outputs")
    for v in outputs:
        deps = " ".join(str(index[d]) for d in spec.dependencies.get(v.name, []))
        _sub(block, "Unknown", index=str(index[v.name]), dependencies=deps)
    block = _sub(structure, "InitialUnknowns")
    for v in outputs:
        _sub(block, "Unknown", index=str(index[v.name]))
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, "unicode") + "\n"


def read_built_from(xml_text: str) -> dict | None:
    """The ``BuiltFrom`` annotation of a modelDescription.xml, or None if it has none."""
    root = ET.fromstring(xml_text)
    for tool in root.iterfind("VendorAnnotations/Tool"):
        node = tool.find("BuiltFrom")
        if tool.get("name") == TOOL and node is not None and node.text:
            return json.loads(node.text)
    return None
