"""The table of constants: one source for the fields, the finishing of every method, the
report's sections and JSON, the light import; the constants cache's bound."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys

import pytest

from vatc.verification import cache as cache_module
from vatc.verification import constant_table as table
from vatc.verification import report as rep
from vatc.verification.conditions import KEYS
from vatc.verification.constants import Constant, Constants, _finish, _from_search


def test_importing_the_table_loads_neither_casadi_nor_numpy():
    code = (
        "import sys\nimport vatc.verification.constant_table\n"
        "print('LOADED', sorted(m for m in ('casadi', 'numpy') if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "LOADED []" in out.stdout, out.stdout[-300:]


def test_the_table_is_the_order_of_the_constants_fields_and_the_condition_keys():
    fields = [f.name for f in dataclasses.fields(Constants) if f.type == "Constant"]
    assert fields == list(table.CONSTANT_NAMES)
    assert table.CONSTANT_NAMES == (
        "lambda_m",
        "lambda_M",
        "alpha_M",
        "c1",
        "c2",
        "c_g",
        "dqd",
        "ddqd",
        "eta",
    )
    assert KEYS == table.CONDITION_KEYS == ("16", "17", "18", "lambda1", "lambda2")
    assert [s.name for s in table.CONSTANT_SPECS if s.bound == "lower"] == ["lambda_m"]
    # one unit vector per q-box axis that gives one; trajectory and η have none
    for spec in table.CONSTANT_SPECS:
        assert len(spec.axes) == spec.units
        assert all(axis < spec.rank for axis in spec.axes)
    assert table.expanded(("c1", "eta")) == ["alpha_M", "c1", "c2", "c_g", "dqd", "ddqd", "eta"]


def test_finishing_squared_norm_rounds_outwards():
    c1 = table.SPECS["c1"]
    assert _from_search(c1, 2.0, certified=True) >= math.sqrt(2.0)
    assert _from_search(c1, 2.0, certified=False) <= math.sqrt(2.0)
    assert _from_search(c1, 2.0, certified=True) > _from_search(c1, 2.0, certified=False)
    assert _from_search(c1, 2.0, certified=True, root=False) == 2.0  # q-box: a norm already
    c = _finish(c1, 3.0, [2.5, 3.5], clamp=True, converged=True)
    assert (c.certified, c.attained, c.kind, c.symbol) == (3.0, 3.0, "upper", "c1")
    c = _finish(c1, 3.0, [2.5, 2.75], clamp=False, converged=False, boxes=7)
    assert (c.attained, c.converged, c.boxes, c.upper, c.lower) == (2.75, False, 7, 3.0, 2.75)


def test_finishing_an_inf_negates_and_keeps_the_smallest_attained():
    lam = table.SPECS["lambda_m"]
    assert _from_search(lam, -0.5, certified=True) == 0.5  # maximised −vᵀMv
    c = _finish(lam, 0.5, [0.7, 0.6], clamp=True, converged=True, method="q-box")
    assert (c.certified, c.attained, c.kind, c.method) == (0.5, 0.6, "lower", "q-box")
    assert (c.lower, c.upper) == (0.5, 0.6)
    c = _finish(lam, 0.5, [0.4], clamp=True, converged=True)  # never below the bound
    assert c.attained == 0.5


def test_json_sections_come_from_the_table(paper_result):
    doc = rep.to_json(paper_result)
    assert list(doc["constants"]) == ["lambda_m", "lambda_M", "alpha_M", "c1", "c2", "c_g", "eta"]
    assert list(doc["trajectory"]) == ["dqd_sup", "ddqd_sup"]
    assert doc["trajectory"]["dqd_sup"] == paper_result.constants.dqd.to_json()
    assert doc["constants"]["lambda_m"]["certified"] == "lower"


def test_report_blocks_are_typed_and_one_section_adds_a_block(paper_result, monkeypatch):
    blocks = rep.blocks(paper_result, with_suggestion=True)
    assert all(isinstance(b, rep.Heading | rep.Paragraph | rep.Table) for b in blocks)
    assert blocks[0] == rep.Heading("vatc verify: paper", level=1)
    assert isinstance(blocks[-1], rep.Paragraph) and blocks[-1].text.startswith("VERDICT")
    headings = [b.text for b in blocks if isinstance(b, rep.Heading)]
    assert headings[1:4] == ["Constants (P2–P4, A.1, η)", "Conditions", "Gain synthesis"]

    def extra(result, with_suggestion):
        return [rep.Heading("Extra"), rep.Table(["a", "b|c"], [["1", "x|y"]])]

    monkeypatch.setattr(rep, "SECTIONS", (*rep.SECTIONS[:-1], extra, rep.SECTIONS[-1]))
    text = rep.to_text(paper_result)
    assert "\nExtra\n  a  b|c\n" in text and text.rstrip("\n").split("\n")[-1].startswith("VERDICT")
    md = rep.to_markdown(paper_result)
    assert "\n## Extra\n\n| a | b|c |\n|---|---|\n| 1 | x\\|y |\n\n" in md


@pytest.fixture
def counted(monkeypatch):
    """compute_constants replaced by a counter of its calls; the in-memory cache emptied
    (the disk layer off: :mod:`vatc.verification.cache`)."""
    import vatc.model
    from vatc.verification import constants as constants_module

    calls = []

    def fake(model, trajectory, horizon, *, rtol, budget, progress):
        calls.append(horizon)
        return ("constants", horizon)

    monkeypatch.setattr(constants_module, "compute_constants", fake)
    monkeypatch.setattr(vatc.model, "model_of", lambda arm: arm)
    monkeypatch.setattr(cache_module, "_MEMORY", type(cache_module._MEMORY)())
    return calls


def test_the_constants_cache_is_a_bounded_lru(counted):
    from vatc.model import paper_arm

    size = cache_module.MEMORY_SIZE
    assert 1 < size <= 16

    def get(horizon: float) -> object:
        found = cache_module.obtain(paper_arm(), "trajectory", horizon, rtol=1e-3, use_disk=False)
        return found.constants

    for h in range(size):
        assert get(float(h)) == ("constants", float(h))
    assert get(0.0) == ("constants", 0.0) and len(counted) == size  # a hit, now the newest
    get(float(size))  # one more key: the least recently used (1.0) goes
    assert len(cache_module._MEMORY) == size
    get(0.0)
    assert len(counted) == size + 1
    get(1.0)
    assert counted[-1] == 1.0 and len(counted) == size + 2


def test_constant_keeps_its_table_symbol(paper_result):
    for spec, item in zip(table.CONSTANT_SPECS, paper_result.constants.items(), strict=True):
        assert isinstance(item, Constant)
        assert (item.name, item.symbol, item.kind) == (spec.name, spec.symbol, spec.bound)
