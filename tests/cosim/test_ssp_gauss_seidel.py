"""An independent Gauss–Seidel master runs system.ssp as ``vatc cosim --order gauss-seidel``.

OMSimulator's master (and any master that exchanges in dependency order within a step)
reads plant q → controller → τ → plant at each communication point, then steps. This test
writes such a master from scratch, over fmpy's low-level FMI 2.0 calls, configured from
system.ssp alone: the components, the connections and the parameter bindings from its SSD
(its own XML parsing), the step from the SSD's annotation, and the order from the FMUs'
``<Outputs>`` dependencies (a topological sort of the variable graph: connection source →
target, and input → output inside an FMU where the output depends on it). Nothing of vatc's
master is used. Its run must be ``vatc cosim --order gauss-seidel``'s to 1e-9 of each
signal's peak (issue 21; libcosim, the Jacobi engine: test_libcosim.py).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
import zipfile
from graphlib import TopologicalSorter
from pathlib import Path

import numpy as np
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave

SSD_NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}


def _system(ssp: Path, into: Path) -> dict:
    """What system.ssp says: components, connections, bindings, stop time and step."""
    with zipfile.ZipFile(ssp) as zf:
        zf.extractall(into)
    root = ET.parse(into / "SystemStructure.ssd").getroot()
    components, bindings = {}, {}
    for c in root.iterfind(".//ssd:Component", SSD_NS):
        components[c.get("name")] = into / c.get("source")
        bindings[c.get("name")] = {
            p.get("name"): p.find("ssv:Boolean", SSD_NS).get("value") == "true"
            for p in c.iterfind(".//ssv:Parameter", SSD_NS)
        }
    connections = [
        ((c.get("startElement"), c.get("startConnector")),
         (c.get("endElement"), c.get("endConnector")))
        for c in root.iterfind(".//ssd:Connection", SSD_NS)
    ]  # fmt: skip
    experiment = root.find("ssd:DefaultExperiment", SSD_NS)
    step = experiment.find(".//osp:FixedStepAlgorithm", SSD_NS).get("baseStepSize")
    return {
        "components": components,
        "bindings": bindings,
        "connections": connections,
        "stop": float(experiment.get("stopTime")),
        "step": float(step),
    }


def _order(system: dict, descriptions: dict) -> list[tuple[str, str]]:
    """The variables (component, name) in dependency order: each connection's source before
    its target, each input before the outputs of its FMU that depend on it."""
    graph: dict[tuple[str, str], set[tuple[str, str]]] = {}
    for source, target in system["connections"]:
        graph.setdefault(target, set()).add(source)
    for name, md in descriptions.items():
        for output in md.outputs:
            node = (name, output.variable.name)
            deps = output.dependencies if output.dependencies is not None else [
                v for v in md.modelVariables if v.causality == "input"
            ]  # fmt: skip
            graph.setdefault(node, set()).update((name, d.name) for d in deps)
    return list(TopologicalSorter(graph).static_order())


def _gauss_seidel(ssp: Path, into: Path) -> dict:
    """Run the system: at every t_k walk the variables in dependency order (get an output,
    set an input from its source), then doStep(t_k, H) on every FMU; the values at t_k."""
    system = _system(ssp, into)
    descriptions, fmus, vr = {}, {}, {}
    for name, path in system["components"].items():
        md = descriptions[name] = read_model_description(str(path))
        folder = into / f"unzipped-{name}"
        with zipfile.ZipFile(path) as zf:
            zf.extractall(folder)
        fmu = fmus[name] = FMU2Slave(guid=md.guid, unzipDirectory=str(folder),
                                     modelIdentifier=md.coSimulation.modelIdentifier,
                                     instanceName=name)  # fmt: skip
        vr[name] = {v.name: v.valueReference for v in md.modelVariables}
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0, stopTime=system["stop"])
        for parameter, value in system["bindings"][name].items():
            fmu.setBoolean([vr[name][parameter]], [value])
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
    source_of = {target: source for source, target in system["connections"]}
    order = _order(system, descriptions)
    h = system["step"]
    n = round(system["stop"] / h)
    wanted = {"q": ("plant", "q[{}]", 2), "dq": ("plant", "dq[{}]", 2),
              "tau": ("controller", "tau[{}]", 2),
              "theta_hat": ("controller", "theta_hat[{}]", 1)}  # fmt: skip
    out = {key: np.empty((n + 1, size)) for key, (_, _, size) in wanted.items()}
    values: dict[tuple[str, str], float] = {}
    for k in range(n + 1):
        for node in order:
            name, variable = node
            if node in source_of:  # an input: its source was read before it
                fmus[name].setReal([vr[name][variable]], [values[source_of[node]]])
            else:
                values[node] = fmus[name].getReal([vr[name][variable]])[0]
        for key, (name, pattern, size) in wanted.items():
            names = [pattern.format(i) for i in range(1, size + 1)]
            out[key][k] = fmus[name].getReal([vr[name][x] for x in names])
        if k < n:
            for fmu in fmus.values():
                fmu.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
    for fmu in fmus.values():
        fmu.terminate()
        fmu.freeInstance()
    return out


def test_the_order_is_plant_then_controller(built, tmp_path):
    """The dependency order this master derives from the SSP: q, dq of the plant (no
    feedthrough) first, the controller's τ after its q, dq inputs, the plant's τ input last."""
    system = _system(built / "system.ssp", tmp_path)
    descriptions = {n: read_model_description(str(p)) for n, p in system["components"].items()}
    order = _order(system, descriptions)
    position = {node: i for i, node in enumerate(order)}
    assert position[("plant", "q[1]")] < position[("controller", "q[1]")]
    assert position[("controller", "dq[2]")] < position[("controller", "tau[1]")]
    assert position[("controller", "tau[2]")] < position[("plant", "tau[2]")]
    assert system["step"] == 1e-3 and system["bindings"]["controller"] == {
        "builtin_reference": True
    }


def test_a_gauss_seidel_engine_runs_the_ssp_as_vatc_cosim(built, tmp_path, vatc_cosim):
    gs = _gauss_seidel(built / "system.ssp", tmp_path / "gs")
    vatc = vatc_cosim(built, tmp_path, "gauss-seidel")
    for key in ("q", "dq", "tau", "theta_hat"):
        assert vatc[key].shape == gs[key].shape, key
        diff = np.max(np.abs(vatc[key] - gs[key])) / np.max(np.abs(gs[key]))
        print(f"Gauss-Seidel master vs vatc cosim --order gauss-seidel: {key} {diff:.2e}")
        assert diff < 1e-9, (key, diff)
    # the loop of the built-in reference: θ̂(10) 9.749 kg (the master's q_d gave 9.733)
    assert gs["theta_hat"][-1, 0] == np.float64(vatc["theta_hat"][-1, 0])
    assert abs(gs["theta_hat"][-1, 0] - 9.7486) < 5e-4
    jacobi = vatc_cosim(built, tmp_path, "jacobi")  # the other order is another loop
    assert abs(jacobi["theta_hat"][-1, 0] - gs["theta_hat"][-1, 0]) > 0.05
