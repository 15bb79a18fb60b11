"""A second, independent co-simulation engine: DNV's libcosim (libcosimpy) runs system.ssp.

``vatc fmu build`` writes ``system.ssp`` (SSP 1.0) beside the FMUs; libcosim loads it as it
is (the FMUs, the connections q, dq, tau and the fixed step all come from the package) and
steps the closed loop. Its result must be ``vatc cosim --order jacobi``'s to 1e-12 of each
signal's peak (measured: 5.5e-14 at most; libcosim's step sizes differ from vatc's constant H
by ulps of its nanosecond time points, which the FMUs' RK4 sub-step count ignores), and the
Gauss–Seidel order must differ from it (the test can fail).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest

from vatc.fmu_build.ssp import OMS, SSC, SSD, SSD_NAME


def _libcosim():
    """libcosimpy's modules, or a skip that says exactly why they cannot be used here."""
    try:
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimObserver import CosimObserver
    except (ImportError, OSError) as err:  # not installed, or its libcosimc.so does not load
        pytest.skip(
            f"libcosimpy (DNV's libcosim, test extra) cannot be used here: "
            f"{type(err).__name__}: {err}"
        )
    log_output_level(CosimLogLevel.ERROR)
    return CosimExecution, CosimObserver


def test_system_ssp_is_an_ssp_package_of_the_closed_loop(built):
    with zipfile.ZipFile(built / "system.ssp") as zf:
        assert sorted(zf.namelist()) == [
            SSD_NAME,
            "resources/controller.fmu",
            "resources/plant.fmu",
        ]
        assert zf.read("resources/plant.fmu") == (built / "plant.fmu").read_bytes()
        root = ET.fromstring(zf.read(SSD_NAME))
    ns = {"ssd": SSD}
    assert root.tag == f"{{{SSD}}}SystemStructureDescription" and root.get("version") == "1.0"
    sources = {c.get("name"): c.get("source") for c in root.iterfind(".//ssd:Component", ns)}
    assert sources == {"controller": "resources/controller.fmu", "plant": "resources/plant.fmu"}
    links = {
        (c.get("startElement"), c.get("startConnector"), c.get("endElement"))
        for c in root.iterfind(".//ssd:Connection", ns)
    }
    assert links == {
        ("plant", "q[1]", "controller"),
        ("plant", "q[2]", "controller"),
        ("plant", "dq[1]", "controller"),
        ("plant", "dq[2]", "controller"),
        ("controller", "tau[1]", "plant"),
        ("controller", "tau[2]", "plant"),
    }
    experiment = root.find("ssd:DefaultExperiment", ns)
    assert float(experiment.get("stopTime")) == 10.0
    # identifiers (OMSimulator's importer refuses "vatc paper"), and its own annotation of
    # the system type, which other engines ignore
    assert root.get("name") == "vatc_paper"
    assert root.find("ssd:System", ns).get("name").isidentifier()
    path = "ssd:System/ssd:Annotations/ssc:Annotation/oms:Annotations/oms:SimulationInformation"
    master = root.find(f"{path}/oms:FixedStepMaster", {**ns, "ssc": SSC, "oms": OMS})
    assert master is not None and float(master.get("stepSize")) == 1e-3


def _run_libcosim(structure, steps):
    """libcosim configured from the structure file alone (system.ssp or
    OspSystemStructure.xml): q, dq (plant), tau, theta_hat (controller) after each step."""
    CosimExecution, CosimObserver = _libcosim()
    if structure.suffix == ".ssp":
        execution = CosimExecution.from_ssp_file(str(structure))
    else:
        execution = CosimExecution.from_osp_config_file(str(structure))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    index = {s.name.decode(): s.index for s in execution.slave_infos()}
    refs = {
        role: {v.name.decode(): v.reference for v in execution.slave_variables(i)}
        for role, i in index.items()
    }
    wanted = {
        "q": ("plant", ["q[1]", "q[2]"]),
        "dq": ("plant", ["dq[1]", "dq[2]"]),
        "tau": ("controller", ["tau[1]", "tau[2]"]),
        "theta_hat": ("controller", ["theta_hat[1]"]),
    }
    out = {key: np.full((steps + 1, len(names)), np.nan) for key, (_, names) in wanted.items()}
    for k in range(1, steps + 1):  # row 0 is read only after the first step initialises
        assert execution.step(1), f"libcosim step {k} failed"
        for key, (role, names) in wanted.items():
            vrs = [refs[role][name] for name in names]
            out[key][k] = observer.last_real_values(index[role], vrs)
    return out


def test_libcosim_runs_the_ssp_as_vatc_cosim_order_jacobi(built, tmp_path, vatc_cosim):
    lc = _run_libcosim(built / "system.ssp", 10_000)
    jacobi = vatc_cosim(built, tmp_path, "jacobi")
    for key in ("q", "dq", "tau", "theta_hat"):
        assert jacobi[key].shape == lc[key].shape, key
        # relative to the signal's peak: τ (hundreds of N·m) amplifies q's last digits by kp·α
        diff = np.max(np.abs(jacobi[key][1:] - lc[key][1:])) / np.max(np.abs(lc[key][1:]))
        print(f"libcosim vs vatc cosim --order jacobi: {key} {diff:.2e} (relative to peak)")
        assert diff < 1e-12, (key, diff)
    np.testing.assert_allclose(jacobi["q"][0], [1.0, 0.1])  # q(0) of the paper
    assert lc["theta_hat"][-1, 0] == pytest.approx(9.852, abs=5e-4)  # θ̂(10) in this order
    gauss_seidel = vatc_cosim(built, tmp_path, "gauss-seidel")
    assert abs(gauss_seidel["theta_hat"][-1, 0] - lc["theta_hat"][-1, 0]) > 0.05


def test_libcosim_runs_the_osp_file_as_the_ssp(built):
    """OspSystemStructure.xml describes the same system: the same run, step for step."""
    osp = _run_libcosim(built / "OspSystemStructure.xml", 2000)
    ssp = _run_libcosim(built / "system.ssp", 2000)
    for key in ("q", "dq", "tau", "theta_hat"):
        np.testing.assert_array_equal(osp[key][1:], ssp[key][1:], err_msg=key)
