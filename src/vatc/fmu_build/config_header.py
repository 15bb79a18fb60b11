"""``config.h``: the C layer's view of one FMU, generated from the same lists as the XML.

It holds the identifiers (modelIdentifier, the per-FMU prefix of the CasADi helpers, the
GUID), the work sizes of the CasADi Functions, the value reference and size of every
variable block (``VR_q``, ``N_q``), the argument/result index of every input/output of the
CasADi Functions (``CTRL_OUT_ARG_q`` from ``codegen.CTRL_OUT_INPUTS``: the C model files
fill ``arg[CTRL_OUT_ARG_q]``, never a bare number), and per-type tables (names, causality,
start values, min/max) that every fmi2Set/Get call is checked against.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence

from vatc import __version__
from vatc.control.schedules import KIND_CODES as LAMBDA_KIND_CODES
from vatc.fmu_build.model_description import number
from vatc.fmu_build.names import c_comment, c_identifier, c_string
from vatc.fmu_build.variables import FmuSpec, Variable, fmi3_variables

#: Causality codes of the generated tables (used by templates/fmi2Functions.c).
CAUSALITY_CODE = {"parameter": "CAUS_PARAMETER", "input": "CAUS_INPUT", "output": "CAUS_OUTPUT"}
_CTYPE = {"Real": "double", "Integer": "int", "Boolean": "int"}
#: FMI 3.0 variable kinds of the FMI3_KIND table (time is value reference 0).
FMI3_KINDS = {"time": "KIND_TIME", "Float64": "KIND_FLOAT64", "Int32": "KIND_INT32",
              "Enumeration": "KIND_ENUMERATION", "Boolean": "KIND_BOOLEAN"}  # fmt: skip


class ConfigError(ValueError):
    """The variable list cannot be wired to the C layer (a bug of the spec, not user input)."""


def _c_number(value: float | int | bool) -> str:
    return ("1" if value else "0") if isinstance(value, bool) else number(value)


def _group(spec: FmuSpec, group: str, first: str, count: int) -> int:
    """The first value reference of ``count`` consecutive Reals from ``first``; or an error."""
    names = [v.name for v in spec.variables]
    if first not in names:
        raise ConfigError(f"group {group}: no variable {first!r}")
    k = names.index(first)
    run = spec.variables[k : k + count]
    vrs = [w.value_reference for w in run]
    if len(run) != count or any(w.api_type != "Real" for w in run):
        raise ConfigError(f"group {group}: {count} Reals from {first!r} expected")
    if vrs != list(range(vrs[0], vrs[0] + count)):
        raise ConfigError(f"group {group}: value references {vrs} are not consecutive")
    return vrs[0]


def _indices(prefix: str, names: Sequence[str]) -> list[str]:
    out = [f"#define {prefix}_{c_identifier(name)} {k}" for k, name in enumerate(names)]
    return [*out, f"#define {prefix}_COUNT {len(names)}"]


def _results_macro(spec: FmuSpec, prefix: str, outputs: Sequence[str]) -> list[str]:
    """``PREFIX_RESULTS(res, r)``: each result of a Function that is a Real block of ``spec``
    (the controller's outputs tau, e, ...) written in place into that block; none if a result
    is not a block (the plant's M, rhs). The model file needs no line per output."""
    blocks = {v.block for v in spec.of_type("Real")}
    if not outputs or any(name not in blocks for name in outputs):
        return []
    sets = [f"(res)[{prefix}_RES_{c_identifier(name)}] = &(r)[VR_{c_identifier(name)}];"
            for name in outputs]  # fmt: skip
    return [f"#define {prefix}_RESULTS(res, r) do {{ {' '.join(sets)} }} while (0)"]


def _table(api: str, vs: list[Variable]) -> list[str]:
    tag, n = api.upper(), max(len(vs), 1)

    def row(values: list[str]) -> str:
        return ", ".join(values) or "0"

    out = [
        f"static const char *const {tag}_NAMES[{n}] = {{{row([c_string(v.name) for v in vs])}}};",
        f"static const unsigned char {tag}_CAUSALITY[{n}] = "
        f"{{{row([CAUSALITY_CODE[v.causality] for v in vs])}}};",
        f"static const {_CTYPE[api]} {tag}_START[{n}] = "
        f"{{{row([_c_number(v.start if v.start is not None else 0) for v in vs])}}};",
    ]
    if api in ("Real", "Integer"):
        none_lo, none_hi = ("-DBL_MAX", "DBL_MAX") if api == "Real" else ("INT_MIN", "INT_MAX")
        lo = [none_lo if v.minimum is None else _c_number(v.minimum) for v in vs]
        hi = [none_hi if v.maximum is None else _c_number(v.maximum) for v in vs]
        out += [
            f"static const {_CTYPE[api]} {tag}_MIN[{n}] = {{{row(lo)}}};",
            f"static const {_CTYPE[api]} {tag}_MAX[{n}] = {{{row(hi)}}};",
        ]
    return out


def _fmi3_table(spec: FmuSpec) -> list[str]:
    """FMI 3.0 value reference -> (kind, index of its first element in the table of its type,
    number of elements): fmi3Get/Set copy whole arrays through it."""
    rows = [("time", 0, 1)] + [(f.type, f.first.value_reference, len(f.elements))
                               for f in fmi3_variables(spec)]  # fmt: skip
    n = len(rows)
    return [
        *[f"#define {code} {k}" for k, code in enumerate(FMI3_KINDS.values())],
        f"#define FMI3_N_VARIABLES {n}",
        f"static const unsigned char FMI3_KIND[{n}] = "
        f"{{{', '.join(FMI3_KINDS[kind] for kind, _, _ in rows)}}};",
        f"static const unsigned FMI3_FIRST[{n}] = {{{', '.join(str(i) for _, i, _ in rows)}}};",
        f"static const unsigned FMI3_SIZE[{n}] = {{{', '.join(str(c) for _, _, c in rows)}}};",
        "",
    ]


def config_header(
    spec: FmuSpec,
    guid: str,
    sizes: Mapping[str, int],
    functions: Mapping[str, tuple[Sequence[str], Sequence[str]]],
    fmi_version: int = 2,
) -> str:
    """``config.h`` of ``spec``. ``functions``: C prefix (``CTRL_OUT``) -> (input names,
    output names) of a CasADi Function, in the order it takes them; ``fmi_version``: the FMI
    layer fmu.c compiles (2 or 3)."""
    ident = c_identifier(spec.model_identifier)
    if ident != spec.model_identifier:
        raise ConfigError(f"modelIdentifier {spec.model_identifier!r} is not a C identifier")
    out = [
        f"/* Generated by vatc {c_comment(__version__)} from the same variable list as",
        "   modelDescription.xml. Do not edit: run `vatc fmu build` again. */",
        "#ifndef VATC_CONFIG_H",
        "#define VATC_CONFIG_H",
        "",
        "#include <float.h>",
        "#include <limits.h>",
        "",
        *[f"#define {code} {k}" for k, code in enumerate(CAUSALITY_CODE.values(), start=1)],
        "",
        f"#define VATC_FMI_VERSION {int(fmi_version)}",
        f"#define MODEL_IDENTIFIER {ident}",
        f"#define MODEL_IDENTIFIER_STRING {c_string(ident)}",
        f"#define MODEL_GUID {c_string(guid)}",
        "/* the CasADi helpers (casadi_sq, ...) get this per-FMU prefix */",
        "#define CASADI_CODEGEN_PREFIX",
        f"#define CODEGEN_PREFIX {ident}_casadi_",
        "",
    ]
    out += [f"#define {key} {max(int(value), 1)}" for key, value in sizes.items()]
    out.append("")
    for prefix, (inputs, outputs) in functions.items():
        out += _indices(f"{prefix}_ARG", inputs) + _indices(f"{prefix}_RES", outputs)
        out += _results_macro(spec, prefix, outputs)
    out.append("")
    out += [f"#define N_{api.upper()} {len(spec.of_type(api))}" for api in _CTYPE]
    out.append("")
    if any(v.type == "Enumeration" for v in spec.variables):
        # the lambda_kind codes, so that the model file never compares with a bare number
        out += [f"#define LAMBDA_KIND_{kind} {code}" for kind, code in LAMBDA_KIND_CODES.items()]
        out.append("")
    sizes_of = Counter(v.block for v in spec.variables)
    for v in spec.variables:
        if v.block in sizes_of:  # the first element of each block
            block = c_identifier(v.block)
            out.append(f"#define VR_{block} {v.value_reference}")
            out.append(f"#define N_{block} {sizes_of.pop(v.block)}")
    for group, (first, count) in spec.groups.items():
        out.append(f"#define VR_{group} {_group(spec, group, first, count)}")
        out.append(f"#define N_{group} {count}")
    out.append("")
    for api in _CTYPE:
        out += [*_table(api, spec.of_type(api)), ""]
    out += [*_fmi3_table(spec), "#endif", ""]
    return "\n".join(out)
