"""The table of the theorem's constants: one row per constant, the one source of their facts.

Light on purpose (neither casadi nor numpy): the CLI's help, the sweep's columns and the
report's layout read it without loading the symbolic model. Everything else that names a
constant is generated from :data:`CONSTANT_SPECS`: the ``Constants`` fields and their order
(:mod:`.constants`), how each search's raw value becomes a bound (sign, square root, side),
the exact search's unit vectors and the q-box method's tensor axes, the report's table and
JSON sections (:mod:`.report`) and the sweep's ``const.<name>`` columns.

The paper's constants: λm{M}, λM{M} of (3), αM of (4), c1 of (5), c2 of (7), cg of (8), the
trajectory bounds of A.1 and η (after (18)).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

Bound = Literal["upper", "lower"]
Source = Literal["configuration", "trajectory", "derived"]


@dataclass(frozen=True)
class ConstantSpec:
    """One constant of the theorem.

    ``bound``: ``"upper"`` (a sup: certified ≥ true ≥ attained) or ``"lower"`` (an inf, λm:
    certified ≤ true ≤ attained); every search maximises, so an inf is searched as the sup of
    the negated objective. ``squared``: the search maximises the squared norm (smooth), the
    root is taken at the end. ``units``: unit vectors of the exact search's objective (their
    hyperspherical angles are box coordinates). ``axes``: which axes of the q-box method's
    tensor (of order ``rank``) give those unit vectors. ``source``: searched over the
    configuration space, over the trajectory's time, or derived from ``inputs``.
    ``json``: (section, key) of the constant in ``vatc verify --json``.
    """

    name: str
    symbol: str
    equation: str
    bound: Bound = "upper"
    squared: bool = True
    units: int = 0
    axes: tuple[int, ...] = ()
    rank: int = 0
    source: Source = "configuration"
    inputs: tuple[str, ...] = ()
    json: tuple[str, str] = ("constants", "")

    @property
    def json_key(self) -> tuple[str, str]:
        """(section, key) in the JSON report; the key defaults to the name."""
        section, key = self.json
        return section, key or self.name


CONSTANT_SPECS: tuple[ConstantSpec, ...] = (
    # q-box tensors: M is (n, n) with v on axis 0; T[j, k, i] = ∂_k M_ij (v on axis j);
    # T[k, i, j] = C(q, e_k)_ij (y on k, z on j); T[k, l, i, j] = ∂_l C(q, e_k)_ij (u on l);
    # T[i, k] = ∂_k g_i (u on k)
    ConstantSpec(
        "lambda_m", "λm{M}", "(3)", bound="lower", squared=False, units=1, axes=(0,), rank=2
    ),
    ConstantSpec("lambda_M", "λM{M}", "(3)", squared=False, units=1, axes=(0,), rank=2),
    ConstantSpec("alpha_M", "αM", "(4)", units=1, axes=(0,), rank=3),
    ConstantSpec("c1", "c1", "(5)", units=2, axes=(0, 2), rank=3),
    ConstantSpec("c2", "c2", "(7)", units=3, axes=(0, 3, 1), rank=4),
    ConstantSpec("c_g", "cg", "(8)", units=1, axes=(1,), rank=2),
    ConstantSpec("dqd", "sup‖q̇_d‖", "A.1", source="trajectory", json=("trajectory", "dqd_sup")),
    ConstantSpec("ddqd", "sup‖q̈_d‖", "A.1", source="trajectory", json=("trajectory", "ddqd_sup")),
    ConstantSpec(
        "eta",
        "η",
        "after (18)",
        squared=False,
        source="derived",
        inputs=("alpha_M", "c2", "c_g", "dqd", "ddqd"),
    ),
)

SPECS: dict[str, ConstantSpec] = {s.name: s for s in CONSTANT_SPECS}
CONSTANT_NAMES: tuple[str, ...] = tuple(SPECS)
CONFIGURATION_NAMES = tuple(s.name for s in CONSTANT_SPECS if s.source == "configuration")
TRAJECTORY_NAMES = tuple(s.name for s in CONSTANT_SPECS if s.source == "trajectory")

# the theorem's conditions (16)-(18) and the proof's λ1 > 0, λ2 > 0 (after (32))
CONDITION_KEYS = ("16", "17", "18", "lambda1", "lambda2")

# the default search budget: boxes per constant for each method, seconds for all together
DEFAULT_BOXES = {"exact": 200_000, "q-box": 150_000}
DEFAULT_SECONDS = 600.0
#: the part of the default time limit (no ``--budget`` seconds) the searches leave for the
#: rest of ``vatc verify`` (model, sups, Lyapunov, decrease, simulation: 30 s on the Panda),
#: so that the whole run, not only its searches, ends within DEFAULT_SECONDS
DEFAULT_RESERVE = 0.1
# verified PD's least relative tolerance (λm, λM of URDF arms; a finer --rtol is raised to it)
PD_RTOL_FLOOR = 0.02
#: the default relative tolerance of URDF arms' searches (every constant: trig q-box and
#: verified PD alike; on the UR5 αM converges at 0.02 after 134 873 boxes, and at 0.01 it
#: had not after 78 769, its share of the default 600 s: docs/benchmarks.md)
URDF_RTOL = PD_RTOL_FLOOR


def expanded(names: tuple[str, ...] | list[str] | set[str]) -> list[str]:
    """``names`` with each derived constant's inputs added, in the table's order."""
    wanted = set(names)
    for name in names:
        wanted.update(SPECS[name].inputs)
    return [s.name for s in CONSTANT_SPECS if s.name in wanted]


__all__ = [
    "CONDITION_KEYS",
    "CONFIGURATION_NAMES",
    "CONSTANT_NAMES",
    "CONSTANT_SPECS",
    "DEFAULT_BOXES",
    "DEFAULT_SECONDS",
    "SPECS",
    "TRAJECTORY_NAMES",
    "URDF_RTOL",
    "ConstantSpec",
    "expanded",
]
