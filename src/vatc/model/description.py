"""Plain-data description of a planar serial manipulator with revolute joints.

The description holds numbers only; :mod:`vatc.model.dynamics` turns it into CasADi
expressions. Conventions (see ``docs/model.md``):

- Link ``i`` (1-based) has mass ``m``, length ``l``, centre of mass at distance ``lc`` from
  its joint along the link, and inertia ``I`` about its centre of mass (kg m²).
- ``angles = "absolute"``: q_i is the angle of link i from the zero axis (the paper's
  convention); ``"relative"``: q_i is measured from link i-1.
- Gravity has magnitude ``gravity`` (m/s²) and points at angle ``gravity_angle`` (rad) from the
  zero axis. ``gravity_angle = 0`` means the arm hangs at q = 0 and gravity is restoring
  (g(q) = +m g l sin q, the ``paper`` scenario); ``pi`` means the arm stands upright at
  q = 0 (g(q) = -m g l sin q, the printed sign, the ``paper-literal`` scenario).
- ``unknown`` names the dynamic parameters collected in theta (P5), e.g. ``("m2",)``; the
  others are known (theta_0). Names are ``m{i}``, ``lc{i}``, ``I{i}`` and ``l{i}``, or the
  base (linear) parameters ``mlc{i}`` = m·lc (first moment, kg m) and ``J{i}`` = I + m·lc²
  (inertia about joint i, kg m²).
- Parametrisation per link: a link one of whose ``mlc{i}``, ``J{i}`` is unknown is
  parametrised by (m, l, mlc, J) (its base symbols; ``lc{i}``, ``I{i}`` are then no
  parameters of it); every other link by its physical (m, l, lc, I). The description always
  stores the physical values; the base ones are computed from them.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from vatc.errors import VatcInputError
from vatc.validate import index_name, number

LINK_FIELDS = ("m", "l", "lc", "I")  # a physically parametrised link
BASE_FIELDS = ("m", "l", "mlc", "J")  # a link parametrised by its base (linear) parameters
ALL_FIELDS = ("m", "l", "lc", "I", "mlc", "J")
ANGLE_CONVENTIONS = ("absolute", "relative")
GRAVITY_DIRECTIONS = {"hanging": 0.0, "upright": math.pi}


@dataclass(frozen=True)
class Link:
    """One rigid link: mass m (kg), length l (m), centre of mass lc (m), inertia I (kg m²)."""

    m: float
    l: float
    lc: float
    I: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "m", number(self.m, "m", positive=True))
        object.__setattr__(self, "l", number(self.l, "l", positive=True))
        object.__setattr__(self, "lc", number(self.lc, "lc"))
        object.__setattr__(self, "I", number(self.I, "I", nonneg=True))

    @classmethod
    def point_mass_at_tip(cls, m: float, l: float) -> Link:
        """A link whose mass sits at its tip (the paper's arm)."""
        return cls(m=m, l=l, lc=l, I=0.0)

    @classmethod
    def uniform_rod(cls, m: float, l: float) -> Link:
        """A uniform slender rod: lc = l/2, I = m l²/12."""
        return cls(m=m, l=l, lc=l / 2, I=m * l * l / 12)


class ParameterSplit:
    """θ and θ0 (P5) of a description with ``unknown``, ``parameter_names()`` and
    ``parameter_values()``: the planar and the URDF descriptions alike."""

    unknown: tuple[str, ...]

    def parameter_names(self) -> tuple[str, ...]:  # pragma: no cover - overridden
        raise NotImplementedError

    def parameter_values(self) -> dict[str, float]:  # pragma: no cover - overridden
        raise NotImplementedError

    def theta(self) -> list[float]:
        """The true values of the unknown parameters, in the order of ``unknown``."""
        values = self.parameter_values()
        return [values[p] for p in self.unknown]

    def known_names(self) -> tuple[str, ...]:
        """The names of the known parameters (theta_0), in order."""
        return tuple(p for p in self.parameter_names() if p not in self.unknown)

    def theta0(self) -> list[float]:
        """The values of the known parameters (theta_0), in the order of ``known_names``."""
        values = self.parameter_values()
        return [values[p] for p in self.known_names()]


@dataclass(frozen=True)
class ArmDescription(ParameterSplit):
    """A planar serial arm: links, joint-angle convention, gravity, unknown parameters."""

    links: tuple[Link, ...]
    angles: str = "absolute"
    gravity: float = 9.81
    gravity_angle: float = 0.0
    unknown: tuple[str, ...] = ("m2",)
    name: str = "arm"

    def __post_init__(self) -> None:
        links = tuple(self.links)
        if not links:
            raise VatcInputError("links", "at least one link", list(links))
        for i, link in enumerate(links, start=1):
            if not isinstance(link, Link):
                raise VatcInputError(f"links[{i}]", "a Link", link)
        object.__setattr__(self, "links", links)
        if self.angles not in ANGLE_CONVENTIONS:
            raise VatcInputError("angles", "one of " + ", ".join(ANGLE_CONVENTIONS), self.angles)
        object.__setattr__(self, "gravity", number(self.gravity, "gravity", nonneg=True))
        object.__setattr__(self, "gravity_angle", number(self.gravity_angle, "gravity_angle"))
        unknown = tuple(self.unknown)
        for p in unknown:
            if not isinstance(p, str) or _parse_name(p, len(links)) is None:
                names = ", ".join(f"{f}{i}" for i in range(1, len(links) + 1) for f in LINK_FIELDS)
                raise VatcInputError(
                    "unknown", f"parameter names among {names} (or mlc{{i}}, J{{i}})", p
                )
        if len(set(unknown)) != len(unknown):
            raise VatcInputError("unknown", "each parameter named once", list(unknown))
        if not unknown:
            raise VatcInputError("unknown", "at least one unknown parameter", [])
        object.__setattr__(self, "unknown", unknown)
        for i in self.base_links():
            # lc, I and (mlc, J) describe the same link twice: one set must be known.
            base = [p for p in (f"mlc{i}", f"J{i}") if p in unknown]
            physical = [p for p in (f"lc{i}", f"I{i}") if p in unknown]
            if physical:
                raise VatcInputError(
                    "unknown",
                    f"either {', '.join(physical)} or {', '.join(base)}, not both: naming "
                    f"{' or '.join(base)} parametrises link {i} by m{i}, mlc{i} = m{i}·lc{i}, "
                    f"J{i} = I{i} + m{i}·lc{i}², so lc{i} and I{i} are not its parameters",
                    list(unknown),
                )

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.links)

    @property
    def n_theta(self) -> int:
        """Number of unknown parameters l (the length of theta)."""
        return len(self.unknown)

    def base_links(self) -> tuple[int, ...]:
        """The links (1-based) parametrised by base symbols: those with mlc{i} or J{i} unknown."""
        return tuple(
            i for i in range(1, self.n + 1) if f"mlc{i}" in self.unknown or f"J{i}" in self.unknown
        )

    def link_fields(self, i: int) -> tuple[str, ...]:
        """The parameter fields of link i (1-based): BASE_FIELDS or LINK_FIELDS."""
        return BASE_FIELDS if i in self.base_links() else LINK_FIELDS

    def parameter_names(self) -> tuple[str, ...]:
        """All dynamic parameter names, link by link: m1, l1, lc1, I1, m2, ...

        A link parametrised by base symbols has m{i}, l{i}, mlc{i}, J{i} instead.
        """
        return tuple(f"{f}{i}" for i in range(1, self.n + 1) for f in self.link_fields(i))

    def parameter_values(self) -> dict[str, float]:
        """Every parameter by name, with its value in this description."""
        values = {}
        for i, link in enumerate(self.links, start=1):
            for f in self.link_fields(i):
                values[f"{f}{i}"] = _link_value(link, f)
        return values

    def with_parameters(self, **values: float) -> ArmDescription:
        """A copy with some parameters changed by name, e.g. ``with_parameters(m1=1.1)``.

        Names are those of :meth:`parameter_names`. For a link parametrised by base symbols
        the changed (m, mlc, J) are held and the others kept: lc = mlc/m, I = J − mlc²/m.
        """
        changes: dict[int, dict[str, float]] = {}
        for name, value in values.items():
            f, i = _split_name(name, self.n)
            if f not in self.link_fields(i):
                raise VatcInputError(
                    "parameter",
                    f"a parameter of link {i}: one of "
                    + ", ".join(f"{g}{i}" for g in self.link_fields(i))
                    + (" (mlc or J is unknown)" if i in self.base_links() else ""),
                    name,
                )
            changes.setdefault(i, {})[f] = value
        links = list(self.links)
        for i, change in changes.items():
            links[i - 1] = _changed_link(links[i - 1], change, i, base=i in self.base_links())
        return dataclasses.replace(self, links=tuple(links))

    @classmethod
    def from_mapping(cls, data: Mapping, source: str | None = None) -> ArmDescription:
        """Build from TOML-like data (the ``[model]`` table of a scenario).

        Keys: ``links`` (list of tables with m, l, lc, I; or ``point_mass = true``),
        ``angles``, ``gravity``, ``gravity_direction`` ("hanging", "upright" or degrees),
        ``unknown`` (list of names), ``name``.
        """
        try:
            return _from_mapping(cls, data)
        except VatcInputError as err:
            raise (err.with_source(source) if source else err) from None


def _parse_name(name: str, n: int) -> tuple[str, int] | None:
    """(field, link) of a parameter name such as ``mlc2``, or None."""
    for f in sorted(ALL_FIELDS, key=len, reverse=True):
        i = index_name(name[len(f) :]) if name.startswith(f) else None
        if i is not None and 1 <= i <= n:
            return f, i
    return None


def _split_name(name: str, n: int) -> tuple[str, int]:
    parsed = _parse_name(name, n)
    if parsed is None:
        raise VatcInputError(
            "parameter", f"a name like m1, l1, lc1, I1, mlc1, J1 up to link {n}", name
        )
    return parsed


def _link_value(link: Link, f: str) -> float:
    """A parameter of a link: a field, or a base parameter computed from the fields."""
    if f == "mlc":
        return link.m * link.lc
    if f == "J":
        return link.I + link.m * link.lc**2
    return getattr(link, f)


def _changed_link(link: Link, change: Mapping[str, float], i: int, base: bool) -> Link:
    """``link`` with some of its parameters (BASE_FIELDS if ``base``, else LINK_FIELDS) changed."""
    fields = dict(m=link.m, l=link.l, lc=link.lc, I=link.I)
    if not base or not {"m", "mlc", "J"} & set(change):
        fields.update(change)
        return Link(**fields)
    # Base parameters: hold m, mlc, J (the changed ones and the others' current values).
    m = number(change.get("m", link.m), "m", positive=True)
    mlc = number(change.get("mlc", _link_value(link, "mlc")), "mlc")
    J = number(change.get("J", _link_value(link, "J")), "J", nonneg=True)
    inertia = J - mlc * mlc / m
    if inertia < -1e-12 * max(J, 1.0):
        # A rigid body's inertia about its centre of mass is >= 0: J >= m lc² = mlc²/m.
        raise VatcInputError(
            "J", f"at least mlc{i}²/m{i} = {mlc * mlc / m:.6g} (so that I{i} >= 0)", J
        )
    fields.update(m=m, lc=mlc / m, I=max(inertia, 0.0), l=change.get("l", link.l))
    return Link(**fields)


_MODEL_KEYS = {"links", "angles", "gravity", "gravity_direction", "unknown", "name"}
_LINK_KEYS = {"m", "l", "lc", "I", "shape"}
_SHAPES = ("point_mass_at_tip", "uniform_rod")


def _from_mapping(cls, data: Mapping) -> ArmDescription:
    if not isinstance(data, Mapping):
        raise VatcInputError("model", "a table", data)
    for key in data:
        if key not in _MODEL_KEYS:
            raise VatcInputError(f"model.{key}", "one of " + ", ".join(sorted(_MODEL_KEYS)), key)
    raw_links = data.get("links")
    if not isinstance(raw_links, Sequence) or isinstance(raw_links, str) or not raw_links:
        raise VatcInputError("model.links", "a non-empty array of link tables", raw_links)
    links = []
    for i, raw in enumerate(raw_links, start=1):
        where = f"model.links[{i}]"
        if not isinstance(raw, Mapping):
            raise VatcInputError(where, "a table with m, l and lc, I or shape", raw)
        for key in raw:
            if key not in _LINK_KEYS:
                raise VatcInputError(f"{where}.{key}", "one of " + ", ".join(sorted(_LINK_KEYS)))
        for key in ("m", "l"):
            if key not in raw:
                raise VatcInputError(f"{where}.{key}", "a positive number (missing)")
        try:
            shape = raw.get("shape")
            if shape is not None:
                if shape not in _SHAPES:
                    raise VatcInputError("shape", "one of " + ", ".join(_SHAPES), shape)
                if "lc" in raw or "I" in raw:
                    raise VatcInputError("shape", "either shape or lc/I, not both", shape)
                m = number(raw["m"], "m", positive=True)
                length = number(raw["l"], "l", positive=True)
                links.append(getattr(Link, shape)(m, length))
            else:
                if "lc" not in raw:
                    raise VatcInputError("lc", "a number (missing; or give shape)")
                links.append(Link(m=raw["m"], l=raw["l"], lc=raw["lc"], I=raw.get("I", 0.0)))
        except VatcInputError as err:
            raise err.with_prefix(where) from None
    direction = data.get("gravity_direction", "hanging")
    if isinstance(direction, str):
        if direction not in GRAVITY_DIRECTIONS:
            raise VatcInputError(
                "model.gravity_direction", '"hanging", "upright" or an angle in degrees', direction
            )
        gravity_angle = GRAVITY_DIRECTIONS[direction]
    else:
        gravity_angle = math.radians(number(direction, "model.gravity_direction"))
    unknown = data.get("unknown", ["m2"])
    if not isinstance(unknown, Sequence) or isinstance(unknown, str):
        raise VatcInputError("model.unknown", "an array of parameter names", unknown)
    try:
        return cls(
            links=tuple(links),
            angles=data.get("angles", "absolute"),
            gravity=data.get("gravity", 9.81),
            gravity_angle=gravity_angle,
            unknown=tuple(unknown),
            name=str(data.get("name", "arm")),
        )
    except VatcInputError as err:
        field_name = err.field if err.field.startswith("model.") else f"model.{err.field}"
        raise VatcInputError(field_name, err.expected, err.got) from None


def paper_arm(gravity_direction: str = "hanging") -> ArmDescription:
    """The two-link arm of the paper's numeric example.

    m1 = 1 kg, m2 = 10 kg, l1 = l2 = 1 m, point masses at the tips, absolute angles,
    theta = [m2]. ``gravity_direction`` is ``"hanging"`` (restoring, the ``paper``
    scenario) or ``"upright"`` (the printed -g sin q, ``paper-literal``); see docs/errata.md.
    """
    if gravity_direction not in GRAVITY_DIRECTIONS:
        raise VatcInputError("gravity_direction", '"hanging" or "upright"', gravity_direction)
    return ArmDescription(
        links=(Link.point_mass_at_tip(1.0, 1.0), Link.point_mass_at_tip(10.0, 1.0)),
        angles="absolute",
        gravity=9.81,
        gravity_angle=GRAVITY_DIRECTIONS[gravity_direction],
        unknown=("m2",),
        name=f"paper-arm-{gravity_direction}",
    )
