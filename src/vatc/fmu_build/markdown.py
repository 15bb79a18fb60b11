"""The variable table of one FMU as Markdown (``docs/fmu.md``, ``vatc fmu variables``)."""

from __future__ import annotations

from vatc.fmu_build.model_description import number
from vatc.fmu_build.variables import FmuSpec


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def variables_markdown(spec: FmuSpec) -> str:
    """The variable table of ``spec`` as Markdown."""
    rows = [
        "| name | vr | type | causality | variability | start | min | unit | description |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for v in spec.variables:
        start = "" if v.start is None else number(v.start)
        low = "" if v.minimum is None else number(v.minimum)
        rows.append(
            f"| `{v.name}` | {v.value_reference} | {v.type} | {v.causality} | {v.variability} "
            f"| {start} | {low} | {v.unit or ''} | {_cell(v.description)} |"
        )
    return "\n".join(rows)
