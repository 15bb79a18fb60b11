"""The FMUs' I/O layout: one table per FMU (variables.CONTROLLER_IO, PLANT_IO) from which
the XML, config.h and the master's columns are made; reorder or add a row and the loop still
agrees with the CVODES reference."""

from __future__ import annotations

import re
import zipfile

import numpy as np
import pytest

from vatc.control.schedules import KIND_CODES, KINDS
from vatc.cosim.fmus import load_fmu
from vatc.cosim.master import Master, common_grid, scenario_parameters, wired_first
from vatc.fmu_build import variables
from vatc.fmu_build.builder import build_fmus_detailed
from vatc.fmu_build.variables import Columns, Port, controller_layout, plant_layout
from vatc.simulation.monolithic import simulate


def test_columns_name_each_block():
    cols = Columns(["tau[1]", "tau[2]", "lambda", "theta_hat[1]"])
    assert (cols.slice("tau"), cols.slice("lambda"), len(cols)) == (slice(0, 2), slice(2, 3), 4)
    rows = np.arange(8.0).reshape(2, 4)
    np.testing.assert_array_equal(cols.take(rows, "tau"), [[0, 1], [4, 5]])
    np.testing.assert_array_equal(cols.take(rows, "lambda"), [2, 6])  # a scalar: (K,)
    with pytest.raises(ValueError, match="not contiguous"):
        Columns(["q[1]", "dq[1]", "q[2]"])


def test_shipped_layout_is_the_masters_rows(paper):
    """The master's rows: the plant's outputs first among the controller's inputs, its input
    tau first among the controller's outputs (n = 2 joints, l = 1 unknown)."""
    ctl, plant = controller_layout(paper.model), plant_layout(paper.plant_model())
    u = wired_first(plant.outputs, ctl.inputs)
    y = wired_first(plant.inputs, ctl.outputs)
    assert [u.slice(b) for b in ("q", "dq", "q_ref", "dq_ref", "ddq_ref")] == [
        slice(0, 2), slice(2, 4), slice(4, 6), slice(6, 8), slice(8, 10)]  # fmt: skip
    assert y.names == ("tau[1]", "tau[2]", "theta_hat[1]", "e[1]", "e[2]", "s[1]", "s[2]",
                       "lambda")  # fmt: skip
    assert ctl.units["theta_hat"] == ("kg",)
    with pytest.raises(ValueError, match="without a counterpart: q_ref"):
        wired_first(Columns(["q_ref[1]"]), plant.outputs)


def _sources(fmu):
    """(config.h, modelDescription.xml) of an FMU."""
    with zipfile.ZipFile(fmu) as zf:
        return zf.read("sources/config.h").decode(), zf.read("modelDescription.xml").decode()


def _defines(config):
    return {k: int(v) for k, v in re.findall(r"#define (\w+) (-?\d+)\n", config)}


def _pick(table, *names):
    by_name = {p.name: p for p in table}
    return tuple(by_name[k] for k in names)


# the controller's inputs reordered (q and dq apart, dq first), an output added (de = dq -
# dq_ref, which the law gives) and the outputs reversed (tau last, lambda second); the plant's
# outputs swapped
REORDERED_CONTROLLER = (
    *_pick(variables.CONTROLLER_IO, "ddq_ref", "dq_ref", "dq", "q_ref", "q"),
    Port("de", "output", "n", "rad/s", "tracking error rate dq{i} - dq_d{i}/dt"),
    *_pick(variables.CONTROLLER_IO, "lambda", "s", "e", "theta_hat", "tau"),
)
REORDERED_PLANT = _pick(variables.PLANT_IO, "dq", "tau", "q")
SHIPPED = {"CONTROLLER_IO": variables.CONTROLLER_IO, "PLANT_IO": variables.PLANT_IO}
REORDERED = {"CONTROLLER_IO": REORDERED_CONTROLLER, "PLANT_IO": REORDERED_PLANT}


def _patch(mp, tables):
    for name, table in tables.items():
        mp.setattr(variables, name, table)


@pytest.fixture(scope="module")
def reordered(tmp_path_factory, paper):
    """FMI 2.0 and 3.0 FMUs built from the reordered tables."""
    mp = pytest.MonkeyPatch()
    _patch(mp, REORDERED)
    try:
        built = build_fmus_detailed(paper, tmp_path_factory.mktemp("reordered"),
                                    fmi_versions=("2", "3"))  # fmt: skip
    finally:
        mp.undo()
    return {role: path for role, (path, _) in built.items()}


def test_reordered_table_reaches_the_xml_and_config_h(reordered):
    config, xml = _sources(reordered["controller"])
    names = re.findall(r'<ScalarVariable name="([^"]+)"', xml)
    assert names[:6] == ["ddq_ref[1]", "ddq_ref[2]", "dq_ref[1]", "dq_ref[2]", "dq[1]", "dq[2]"]
    assert names[10:13] == ["de[1]", "de[2]", "lambda"] and names[18:20] == ["tau[1]", "tau[2]"]
    d = _defines(config)
    # the outputs group spans every output, wherever tau and lambda are (2 + 8 of them)
    assert (d["VR_outputs"], d["N_outputs"]) == (10, 10)
    assert (d["VR_inputs"], d["N_inputs"]) == (0, 10)
    assert (d["VR_de"], d["VR_lambda"], d["VR_tau"]) == (10, 12, 18)
    assert d["VR_lambda"] + 1 - d["VR_tau"] < 0  # the old count would have been negative
    assert [d[f"LAMBDA_KIND_{k}"] for k in KINDS] == [1, 2, 3, 4] == list(KIND_CODES.values())
    assert "(res)[CTRL_OUT_RES_de] = &(r)[VR_de];" in config
    # de depends on dq and dq_ref at the same instant (the Jacobian of the law, by CasADi)
    index = {n: k for k, n in enumerate(names, start=1)}
    deps = re.search(rf'<Unknown index="{index["de[1]"]}" dependencies="([^"]*)"', xml)
    assert deps and sorted(map(int, deps.group(1).split())) == sorted(
        [index["dq[1]"], index["dq_ref[1]"]])  # fmt: skip
    plant_config, plant_xml = _sources(reordered["plant"])
    assert re.findall(r'<ScalarVariable name="([^"]+)"', plant_xml)[:6] == [
        "tau[1]", "tau[2]", "dq[1]", "dq[2]", "q[1]", "q[2]"]  # fmt: skip
    assert "VR_x" not in plant_config and _defines(plant_config)["VR_outputs"] == 2


def test_added_output_is_the_laws(reordered, paper):
    """de of the added row is computed: dq - dq_ref at the inputs set."""
    with load_fmu(reordered["controller"], "controller", [], [], "--controller") as fmu:
        fmu.set_parameters(scenario_parameters(paper, "controller"))
        fmu.initialize(0.0, 1.0)
        vr = {v.name: v.valueReference for v in fmu.model_description.modelVariables}
        fmu.fmu.setReal([vr["dq[1]"], vr["dq[2]"], vr["dq_ref[1]"], vr["dq_ref[2]"]],
                        [0.5, -1.0, 2.0, 0.25])  # fmt: skip
        np.testing.assert_allclose(fmu.fmu.getReal([vr["de[1]"], vr["de[2]"]]), [-1.5, -1.25])


@pytest.fixture(scope="module")
def shipped_run(fmus, paper):
    with Master(paper.replace(horizon=2.0), fmus.controller, fmus.plant) as m:
        return m.run(progress=False)


@pytest.mark.parametrize("tables", ["shipped", "reordered"])
@pytest.mark.parametrize("fmi", ["", "-fmi3"])
def test_reordered_fmus_run_the_same_loop(reordered, shipped_run, paper, fmi, tables,
                                          monkeypatch):  # fmt: skip
    """Reordered and extended FMUs (FMI 2.0 and 3.0) give the shipped FMUs' traces, whether
    the master reads the shipped tables (it addresses the FMUs by name) or the reordered ones
    (its rows then hold de as well); and they agree with the CVODES reference as the 1 ms runs
    do (within 0.04 rad over 2 s)."""
    sc = paper.replace(horizon=2.0)
    if tables == "reordered":
        _patch(monkeypatch, REORDERED)
    with Master(sc, reordered["controller" + fmi], reordered["plant" + fmi]) as m:
        assert ("de[1]" in m.y_columns.names) == (tables == "reordered")
        assert m.y_columns.names[:2] == ("tau[1]", "tau[2]")  # the plant's input first
        got = m.run(progress=False)
    assert got.fault is None and got.steps == 2000
    for trace in ("q", "dq", "q_ref", "tau", "theta_hat", "e", "s", "lam", "V"):
        np.testing.assert_allclose(getattr(got, trace), getattr(shipped_run, trace),
                                   rtol=1e-12, atol=1e-12, err_msg=trace)  # fmt: skip
    ref = simulate(sc)
    k, kr = common_grid(len(got.time), got.step, sc.step)
    assert np.max(np.abs(got.q[k] - ref.q[kr])) < 0.04
    assert got.lam[0] == pytest.approx(20.0) and got.lam.shape == (2001,)
