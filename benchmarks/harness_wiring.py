"""The value references the C master benchmarks/fmu_step_harness.c wires, read from the two
FMUs' modelDescription.xml (nothing hard-coded in C: issue 9).

    python benchmarks/harness_wiring.py CONTROLLER_DIR PLANT_DIR

prints ``N CTRL_Q CTRL_DQ CTRL_TAU CTRL_THETA PLANT_TAU PLANT_Q PLANT_DQ``: the number of
joints and the first value reference of each block (the elements of a block have
consecutive value references, as vatc's FMUs declare them); for FMI 3.0 units the value
references of the arrays themselves. Used by the tests, the
benchmark and scripts/valgrind_fmu.sh.
"""

from __future__ import annotations

import sys
from pathlib import Path

from fmpy import read_model_description


def first_references(unzipped: str | Path, *blocks: str) -> dict[str, int]:
    """{block: value reference of ``block[1]``} of an FMU, checking that each is consecutive."""
    md = read_model_description(str(unzipped))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    out = {}
    for block in blocks:
        size = sum(1 for name in vr if name.startswith(block + "["))
        first = vr[f"{block}[1]"]
        if [vr[f"{block}[{i}]"] for i in range(1, size + 1)] != list(range(first, first + size)):
            raise ValueError(f"{unzipped}: {block} has no consecutive value references")
        out[block] = first
    return out


def block_size(unzipped: str | Path, block: str) -> int:
    md = read_model_description(str(unzipped))
    return sum(1 for v in md.modelVariables if v.name.startswith(block + "["))


def fmi3_references(unzipped: str | Path, *names: str) -> list[int]:
    """The FMI 3.0 value references of the variables ``names`` (whole arrays)."""
    vr = {v.name: v.valueReference for v in read_model_description(str(unzipped)).modelVariables}
    return [vr[name] for name in names]


def loop_wiring(controller: str | Path, plant: str | Path) -> list[str]:
    """The wiring arguments of ``fmu_step_harness loop`` (see the module docstring), or of
    ``loop3`` for FMI 3.0 units."""
    if read_model_description(str(controller)).fmiVersion == "3.0":
        c = fmi3_references(controller, "q", "dq", "tau", "theta_hat")
        p = fmi3_references(plant, "tau", "q", "dq")
        n = int(next(v for v in read_model_description(str(plant)).modelVariables
                     if v.name == "q").dimensions[0].start)  # fmt: skip
        return [str(x) for x in (n, *c, *p)]
    c = first_references(controller, "q", "dq", "tau", "theta_hat")
    p = first_references(plant, "tau", "q", "dq")
    n = block_size(plant, "q")
    return [str(x) for x in (n, c["q"], c["dq"], c["tau"], c["theta_hat"], p["tau"], p["q"],
                             p["dq"])]  # fmt: skip


if __name__ == "__main__":
    print(" ".join(loop_wiring(sys.argv[1], sys.argv[2])))
