"""The constants of P2–P4 and η, each as a certified bound and a best attained value.

Every constant is a sup (an inf for λm) over the configuration space of a scalar expression
built from the model's own CasADi Functions; unit vectors are written in hyperspherical
angles, so each constant is a branch and bound over a box (:mod:`.branch_bound`). Revolute
joints: every function of the model is 2π-periodic in each q_i, so q ∈ [−π, π]^n covers the
whole configuration space. A unit vector and its opposite give the same value (all the
expressions below are even in each unit vector), so half of the sphere suffices.

========  ===================================================  ================================
constant  expression maximised                                 paper
========  ===================================================  ================================
λM{M}     vᵀ M(q) v,  ‖v‖ = 1                                  (3)
λm{M}     inf of vᵀ M(q) v                                     (3)
αM        ‖(vᵀ ∂M/∂q_k v)_k‖,  ‖v‖ = 1                         (4): sup_u ‖∂M/∂q · u‖ exactly
c1        ‖C(q, y) z‖,  ‖y‖ = ‖z‖ = 1                          (5)
c2        ‖∂(C(q, y) z)/∂q · u‖,  ‖y‖ = ‖z‖ = ‖u‖ = 1          (7), by the mean value theorem
cg        ‖∂g/∂q · u‖,  ‖u‖ = 1                                (8), by the mean value theorem
‖q̇_d‖     ‖q̇_d(t)‖ over t ∈ [0, horizon]                        A.1
‖q̈_d‖     ‖q̈_d(t)‖ over t ∈ [0, horizon]                        A.1
η         αM ‖q̈_d‖ + c2 ‖q̇_d‖² + cg                              after (18)
========  ===================================================  ================================

αM: ∂M/∂q · u is symmetric, so its 2-norm is sup_v |vᵀ(Σ u_k ∂_k M)v| = sup_v |u · g(v)| with
g_k = vᵀ ∂_k M v, and the sup over unit u is ‖g(v)‖: one unit vector fewer than the
definition, and no looser. Norms are maximised squared (smooth), the root taken at the end.

Three methods certify a configuration-space constant; the report names the one used:

- ``exact``: the scalar search above, over q and the unit vectors' angles, used when that
  box has at most :data:`EXACT_DIMS` free coordinates, for two links and for the tensors
  (:func:`use_exact`; the paper's two-link arm: its 0.1 % gaps, in about a second);
- ``q-box``: :mod:`.matrix_bounds`, boxes of q only with the norms over the unit vectors
  bounded in closed form (eigenvalue enclosures, flattenings), for everything larger. Its
  cost grows with the dimension of q, not with the number of unit vectors;
- ``closed form``: planar arms with absolute angles from three links on
  (:mod:`.planar_closed_form`): λm, λM, c1, c2, cg from H = M(0) and γ in closed form, αM by
  a branch and bound over one unit vector (``closed form, z-search``); where the structure
  check fails the q-box method is used; with relative angles cg alone (λmax(Lᵀ|Γ|L));
- ``verified PD``: λm and λM of arms whose M(q) is a trigonometric polynomial of degree ≤ 2
  per joint (URDF serial arms; :mod:`.verified_pd`): M − λI (λI − M) proven positive
  definite box by box through a Cholesky factor and a perturbation bound (Rump);
- ``trig q-box``: αM, c1, c2, cg of arms whose M(q) and g(q) are trigonometric polynomials
  (URDF serial arms; relative-angle planar arms for :data:`RELATIVE_TRIG`, where it
  measured better; :mod:`.trig_tensor`): the q-box search with the arrays' exact
  expansions instead of interval enclosures.

Every way the attained value is the objective of the table evaluated in interval
arithmetic at a point (q and unit vectors): found by the search and polished by IPOPT, or
the closed form's witness.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from vatc.control import Trajectory
from vatc.model import ManipulatorModel
from vatc.verification import intervals as iv
from vatc.verification.branch_bound import (
    RTOL,
    TIME_PIECES,
    BoundResult,
    Objective,
    maximize,
    polish,
)
from vatc.verification.constant_table import (
    CONSTANT_SPECS,
    DEFAULT_BOXES,
    DEFAULT_RESERVE,
    DEFAULT_SECONDS,
    SPECS,
    ConstantSpec,
)
from vatc.verification.matrix_bounds import (
    EDGE,
    MatrixObjective,
    maximize_matrix,
    sphere_angles,
    sphere_box,
    tensor_entries,
    unit_vector,
    unit_vectors_at,
)
from vatc.verification.planar_closed_form import (
    PlanarStructure,
    RelativeGravity,
    alpha_m_bound,
    c1_bound,
    c2_bound,
    c_g_bound,
    lambda_bounds,
    planar_structure,
    relative_c_g_bound,
    relative_gravity,
)
from vatc.verification.tensor_norm import all_flattenings
from vatc.verification.trig_polynomial import TrigArray, TrigMass
from vatc.verification.trig_tensor import METHOD as TENSOR_METHOD
from vatc.verification.trig_tensor import TrigTensor, certify_tensor, gravity_tensor, mass_tensors
from vatc.verification.verified_pd import METHOD as PD_METHOD
from vatc.verification.verified_pd import TIME_SHARE as PD_TIME_SHARE
from vatc.verification.verified_pd import as_matrix_result, certify_eigenvalue, pd_rtol

Q_LOWER, Q_UPPER = -math.pi - EDGE, math.pi + EDGE


@dataclass
class Constant:
    """One constant: certified bound and best attained value.

    ``kind = "upper"``: ``certified`` ≥ the true sup ≥ ``attained``. ``kind = "lower"``
    (λm): ``certified`` ≤ the true inf ≤ ``attained``.
    """

    name: str
    symbol: str
    certified: float
    attained: float
    kind: str = "upper"
    converged: bool = True
    boxes: int = 0
    where: dict = field(default_factory=dict)
    method: str = "exact"
    method_gap: float = 0.0  # the closed form's own looseness at the best point (q-box)
    seconds: float = 0.0
    rtol: float | None = None  # the search's relative tolerance (verified PD: its floor)

    @property
    def upper(self) -> float:
        return self.certified if self.kind == "upper" else self.attained

    @property
    def lower(self) -> float:
        return self.attained if self.kind == "upper" else self.certified

    @property
    def gap(self) -> float:
        """Relative gap between the certified bound and the attained value."""
        scale = max(abs(self.attained), 1e-300)
        return abs(self.certified - self.attained) / scale

    def to_json(self) -> dict:
        return {
            "upper": self.upper,
            "lower": self.lower,
            "certified": self.kind,
            "relative_gap": self.gap,
            "converged": self.converged,
            "boxes": self.boxes,
            "method": self.method,
            "method_gap": self.method_gap,
            "seconds": self.seconds,
            "rtol": self.rtol,
        }

    @property
    def usable(self) -> bool:
        """Finite, and for λm a positive certified lower bound (a PD M needs one)."""
        ok = math.isfinite(self.certified) and math.isfinite(self.attained)
        return ok and (self.kind == "upper" or self.certified > 0)


@dataclass
class Constants:
    """All constants of the theorem for one model and trajectory."""

    lambda_m: Constant
    lambda_M: Constant
    alpha_M: Constant
    c1: Constant
    c2: Constant
    c_g: Constant
    dqd: Constant  # sup ‖q̇_d‖
    ddqd: Constant  # sup ‖q̈_d‖
    eta: Constant
    rtol: float = RTOL
    budget: Budget | None = None

    @property
    def converged(self) -> bool:
        return all(c.converged for c in self.items())

    def items(self) -> list[Constant]:
        """Every constant, in the order of :data:`.constant_table.CONSTANT_SPECS`."""
        return [getattr(self, spec.name) for spec in CONSTANT_SPECS]

    def interval(self, name: str) -> tuple[float, float]:
        """[lower, upper] holding the true value of constant ``name``."""
        c = getattr(self, name)
        return c.lower, c.upper


@dataclass(frozen=True)
class Budget:
    """When a search stops unconverged: ``boxes`` per constant, ``seconds`` for all of them.

    ``seconds`` is shared: each search gets an equal share of the time left when it starts
    (time a quick one does not use passes to the next); the bounds found by then still
    hold, the constants are reported as not converged. The default (neither given) is the
    default boxes per method and at most :data:`DEFAULT_SECONDS` in all (the searches end
    :data:`DEFAULT_RESERVE` of it earlier, for the checks after them), so that an arm
    whose searches cannot converge (many links, relative angles, URDF arms) ends with a
    verdict in minutes rather than hours; ``boxes`` alone sets no time limit.
    """

    boxes: int | None = None  # None: DEFAULT_BOXES of the method (exact search, q-boxes)
    seconds: float | None = None

    def boxes_for(self, method: str) -> int:
        """The box budget of one search (a q-box costs far more than an exact-search box)."""
        if self.boxes is not None:
            return self.boxes
        return DEFAULT_BOXES["exact" if method == "exact" else "q-box"]

    def time_limit(self) -> float | None:
        """Seconds for all the searches together, or None (no limit)."""
        if self.seconds is not None:
            return self.seconds
        return DEFAULT_SECONDS if self.boxes is None else None

    def describe(self) -> str:
        if self.seconds is not None:
            return f"{self.seconds:g} s"
        if self.boxes is None:
            return (
                f"{DEFAULT_BOXES['exact']} boxes per constant (exact), "
                f"{DEFAULT_BOXES['q-box']} (q-box), at most {DEFAULT_SECONDS:g} s in all"
            )
        return f"{self.boxes} boxes per constant"

    def to_json(self) -> dict:
        return {"boxes": self.boxes, "seconds": self.time_limit()}


EXACT_DIMS = 4  # the exact search when its box has at most this many free coordinates


class _Builder:
    """Box variables (q and unit-vector angles) and the model evaluated on them."""

    def __init__(self, model: ManipulatorModel) -> None:
        self.model = model
        self.n = model.n
        self.theta = ca.SX.sym("theta", model.n_theta)
        self.theta0 = ca.SX.sym("theta0", model.theta0.size)
        self.p = ca.vertcat(self.theta, self.theta0)
        self.p_value = np.concatenate([model.theta, model.theta0])

    def objective(self, name: str, make: Callable) -> Objective:
        n, n_units = self.n, SPECS[name].units
        q = ca.SX.sym("q", n)
        angles = [ca.SX.sym(f"phi{k}", n - 1) for k in range(n_units)]
        units = [unit_vector(a, n) for a in angles]
        expr = make(q, *units)
        s_lo, s_hi = sphere_box(n)
        lower = [Q_LOWER] * n + s_lo * n_units
        upper = [Q_UPPER] * n + s_hi * n_units
        obj = Objective(
            name=name,
            x=ca.vertcat(q, *angles),
            expr=expr,
            p=self.p,
            p_value=self.p_value,
            lower=np.array(lower),
            upper=np.array(upper),
        )
        # symmetries (absolute angles: only differences; relative: q1 unused) fix coordinates
        for i in iv.invariant_coordinates(obj.value_fn, 0, range(n)):
            obj.fix(i, 0.0)
        return obj

    def M(self, q: ca.SX) -> ca.SX:
        return self.model.mass_matrix(q, self.theta, self.theta0)

    def C(self, q: ca.SX, y: ca.SX) -> ca.SX:
        return self.model.coriolis(q, y, self.theta, self.theta0)

    def g(self, q: ca.SX) -> ca.SX:
        return self.model.gravity(q, self.theta, self.theta0)


def objectives(model: ManipulatorModel) -> dict[str, Objective]:
    """The objective of each configuration-space constant (see the module docstring)."""
    b = _Builder(model)

    def quad_m(q: ca.SX, v: ca.SX) -> ca.SX:
        return ca.dot(v, ca.mtimes(b.M(q), v))

    def alpha_m(q: ca.SX, v: ca.SX) -> ca.SX:
        return ca.sumsqr(ca.gradient(quad_m(q, v), q))  # g_k = vᵀ ∂_k M v

    def c1(q: ca.SX, y: ca.SX, z: ca.SX) -> ca.SX:
        return ca.sumsqr(ca.mtimes(b.C(q, y), z))

    def c2(q: ca.SX, y: ca.SX, z: ca.SX, u: ca.SX) -> ca.SX:
        return ca.sumsqr(ca.jtimes(ca.mtimes(b.C(q, y), z), q, u))

    def cg(q: ca.SX, u: ca.SX) -> ca.SX:
        return ca.sumsqr(ca.jtimes(b.g(q), q, u))

    # λM first: the order of the searches after the trajectory's (compute_constants' shares)
    return {
        "lambda_M": b.objective("lambda_M", quad_m),
        "lambda_m": b.objective("lambda_m", lambda q, v: -quad_m(q, v)),  # an inf: maximised −
        "alpha_M": b.objective("alpha_M", alpha_m),
        "c1": b.objective("c1", c1),
        "c2": b.objective("c2", c2),
        "c_g": b.objective("c_g", cg),
    }


def trajectory_objectives(trajectory: Trajectory, horizon: float) -> dict[str, Objective]:
    """sup ‖q̇_d‖² and sup ‖q̈_d‖² over t ∈ [0, horizon] from the trajectory's Function."""
    t = ca.SX.sym("t")
    _, dqd, ddqd = trajectory.function(t)
    p = ca.SX.sym("p", 0)
    out = {}
    for name, expr in (("dqd", ca.sumsqr(dqd)), ("ddqd", ca.sumsqr(ddqd))):
        out[name] = Objective(
            name=name,
            x=t,
            expr=expr,
            p=p,
            p_value=np.zeros(0),
            lower=np.array([0.0]),
            upper=np.array([float(horizon)]),
        )
    return out


def _sqrt_up(x: float) -> float:
    return float(iv.sqrt(iv.point(max(x, 0.0)))[1])


def _sqrt_down(x: float) -> float:
    return float(iv.sqrt(iv.point(max(x, 0.0)))[0])


def _from_search(spec: ConstantSpec, value: float, *, certified: bool, root: bool = True) -> float:
    """A maximised value as the constant's: negated for an inf (every search maximises), the
    root of a squared norm (rounded up for a certified bound, down for an attained value).

    ``root=False``: the q-box method's values, norms already (its λ-values are signed alike).
    """
    if spec.bound == "lower":
        value = -value
    if root and spec.squared:
        return _sqrt_up(value) if certified else _sqrt_down(value)
    return value


def _finish(
    spec: ConstantSpec,
    certified: float,
    attained: Sequence[float],
    *,
    clamp: bool,
    converged: bool,
    boxes: int = 0,
    where: dict | None = None,
    method: str = "exact",
    method_gap: float = 0.0,
    seconds: float = 0.0,
    rtol: float | None = None,
) -> Constant:
    """The one way every method's values become a :class:`Constant`.

    ``attained``: candidate attained values (the constant's form); the best is kept (the
    largest for a sup, the smallest for an inf) and, with ``clamp``, kept from passing the
    certified bound (two computations whose roundings differ).
    """
    upper = spec.bound == "upper"
    att = max(attained) if upper else min(attained)
    if clamp:
        att = min(att, certified) if upper else max(att, certified)
    return Constant(
        name=spec.name,
        symbol=spec.symbol,
        certified=float(certified),
        attained=float(att),
        kind=spec.bound,
        converged=converged,
        boxes=boxes,
        where={} if where is None else where,
        method=method,
        method_gap=method_gap,
        seconds=seconds,
        rtol=rtol,
    )


def _constant(
    name: str,
    objective: Objective,
    result: BoundResult,
    polished: tuple[float, np.ndarray | None],
) -> Constant:
    """The constant from the search: certified = bound, attained = a proven value at a point.

    The attained value is the lower end of the interval enclosure of the objective at the
    best point found, so it never exceeds the true sup (by rounding either).
    """
    where_x = result.argmax
    if polished[1] is not None and polished[0] >= result.attained:
        where_x = polished[1]
    spec = SPECS[name]
    return _finish(
        spec,
        _from_search(spec, result.upper, certified=True),
        [_from_search(spec, objective.value_at(where_x), certified=False)],
        clamp=False,
        converged=result.converged,
        boxes=result.boxes,
        where={"x": [float(v) for v in np.asarray(where_x).ravel()]},
    )


def certify(
    objective: Objective,
    *,
    rtol: float = RTOL,
    budget: int = DEFAULT_BOXES["exact"],
    deadline: float | None = None,
    progress: Callable[[str], None] | None = None,
    extra_starts: int = 2,
    seed: int = 0,
    pieces: int = 1,
) -> Constant:
    """The exact search: branch and bound for the certified value, then IPOPT polish.

    ``pieces``: starting boxes along the first free coordinate (:func:`.branch_bound.maximize`).
    """
    import time

    start = time.perf_counter()
    result = maximize(
        objective,
        rtol=rtol,
        budget=budget,
        deadline=deadline,
        progress=progress,
        pieces=pieces,
    )
    rng = np.random.default_rng(seed)
    starts = [result.argmax] + [
        rng.uniform(objective.lower, objective.upper) for _ in range(extra_starts)
    ]
    polished = polish(objective, starts)
    c = _constant(objective.name, objective, result, polished)
    c.seconds = time.perf_counter() - start
    return c


def certify_matrix(
    matrix: MatrixObjective,
    scalar: Objective,
    *,
    rtol: float = RTOL,
    budget: int = DEFAULT_BOXES["exact"],
    deadline: float | None = None,
    progress: Callable[[str], None] | None = None,
    trig: TrigMass | None = None,
    tensor: TrigTensor | None = None,
) -> Constant:
    """The q-box method (:mod:`.matrix_bounds`); attained value on the scalar objective.

    ``scalar`` is the same constant as an exact-search objective (squared norm, or ±vᵀMv):
    the unit vectors at the best q are polished with IPOPT on it and its interval value at
    the polished point is the attained value. ``trig`` (λm, λM only): the certified bound
    by the ``verified PD`` method (:mod:`.verified_pd`) instead, the rest alike; ``tensor``
    (αM, c1, c2, cg): by the ``trig q-box`` method (:mod:`.trig_tensor`) instead.
    """
    import time

    start = time.perf_counter()
    if tensor is not None:
        res = certify_tensor(tensor, rtol=rtol, budget=budget, deadline=deadline, progress=progress)
        method = TENSOR_METHOD
    elif trig is None:
        res = maximize_matrix(
            matrix, rtol=rtol, budget=budget, deadline=deadline, progress=progress
        )
        method = "q-box"
    else:
        side = "lower" if matrix.name == "lambda_m" else "upper"
        rtol = rtol if trig.sums else pd_rtol(rtol)  # the floor is for URDF arms' flat λmin
        found = certify_eigenvalue(
            trig, side, rtol=rtol, budget=budget, deadline=deadline, progress=progress
        )
        res, method = as_matrix_result(found, matrix.name), PD_METHOD
    spec = SPECS[matrix.name]
    units = unit_vectors_at(matrix, res.argmax)
    angles = [sphere_angles(units[k]) for k in spec.axes]
    x0 = np.concatenate([res.argmax, *angles])
    best, where = scalar.value_at(np.clip(x0, scalar.lower, scalar.upper)), x0
    value, x = polish(scalar, [x0], exact_hessian=False)
    if x is not None and np.isfinite(value):
        proven = scalar.value_at(x)
        if proven > best:
            best, where = proven, x
    method_gap = abs(res.pointwise - res.attained) / max(abs(res.attained), 1e-300)
    # the scalar's value (squared norm, ±vᵀMv) and the matrix method's own (a norm, −λmin)
    return _finish(
        spec,
        _from_search(spec, res.upper, certified=True, root=False),
        [
            _from_search(spec, best, certified=False),
            _from_search(spec, res.attained, certified=False, root=False),
        ],
        clamp=True,
        converged=res.converged,
        boxes=res.boxes,
        where={"x": [float(v) for v in np.asarray(where).ravel()]},
        method=method,
        method_gap=float(method_gap),
        seconds=time.perf_counter() - start,
        rtol=rtol,
    )


def certify_planar(
    structure: PlanarStructure | RelativeGravity,
    scalar: Objective,
    *,
    rtol: float = RTOL,
    budget: int = DEFAULT_BOXES["exact"],
    deadline: float | None = None,
    progress: Callable[[str], None] | None = None,
) -> Constant:
    """The closed forms of :mod:`.planar_closed_form` (αM: its search over one unit vector;
    a :class:`.RelativeGravity`: cg of a relative-angle arm).

    The attained value is the scalar objective's interval value at the closed form's
    witness (a configuration and unit vectors), so certified and attained come from two
    different computations: their gap is the rounding, or αM's search tolerance.
    """
    import time

    start = time.perf_counter()
    name = scalar.name
    if isinstance(structure, RelativeGravity):  # relative angles: cg only
        form = relative_c_g_bound(structure)
    elif name == "alpha_M":
        form = alpha_m_bound(
            structure, rtol=rtol, budget=budget, deadline=deadline, progress=progress
        )
    elif name in ("lambda_m", "lambda_M"):
        form = lambda_bounds(structure)[0 if name == "lambda_m" else 1]
    else:
        form = {"c1": c1_bound, "c2": c2_bound, "c_g": c_g_bound}[name](structure)
    x = witness_point(scalar, form.q, form.units)
    spec = SPECS[name]
    return _finish(
        spec,
        form.certified,  # the closed form's bound is the constant's own form
        [_from_search(spec, scalar.value_at(x), certified=False)],
        clamp=True,
        converged=form.converged,
        boxes=form.boxes,
        where={"x": [float(v) for v in x]},
        method=form.method,
        seconds=time.perf_counter() - start,
    )


def witness_point(scalar: Objective, q: np.ndarray, units: tuple[np.ndarray, ...]) -> np.ndarray:
    """The scalar objective's box point of configuration q and unit vectors ``units``.

    A coordinate the objective holds fixed (a symmetry: absolute angles see differences
    only) is reached by shifting every angle by the same amount; angles wrap into [−π, π].
    """
    n = q.size
    fixed = np.nonzero(scalar.lower[:n] == scalar.upper[:n])[0]
    if fixed.size:
        q = q - (q[fixed[0]] - scalar.lower[fixed[0]])
    q = np.array([math.remainder(float(v), 2 * math.pi) for v in q])
    x = np.concatenate([q, *[sphere_angles(u) for u in units]])
    return np.clip(x, scalar.lower, scalar.upper)


def use_exact(model: ManipulatorModel, matrix: MatrixObjective, name: str) -> bool:
    """The exact search for two links, and for tensors whose exact box is small.

    The q-box bound of a matrix (λM, λm, cg) has no looseness of its own and beats the
    exact search from three links on; that of a tensor (αM, c1, c2) is the least
    flattening, which can be loose, so the exact search keeps those while it is cheap.
    """
    small = exact_dimensions(model, matrix, name) <= EXACT_DIMS
    return small and (model.n <= 2 or len(matrix.shape) > 2)


def exact_dimensions(model: ManipulatorModel, matrix: MatrixObjective, name: str) -> int:
    """Free coordinates of the exact search's box: q's (after symmetries) and the angles."""
    return int(np.sum(matrix.upper > matrix.lower)) + SPECS[name].units * (model.n - 1)


def eta_constant(
    alpha_m: Constant, c2: Constant, c_g: Constant, dqd: Constant, ddqd: Constant
) -> Constant:
    """η = αM‖q̈_d‖ + c2‖q̇_d‖² + cg: certified with upward rounding, attained likewise."""

    def combine(a: float, c: float, g: float, v: float, w: float) -> iv.Interval:
        am, cc, gg = iv.point(a), iv.point(c), iv.point(g)
        vv, ww = iv.point(v), iv.point(w)
        return iv.add(iv.add(iv.mul(am, ww), iv.mul(cc, iv.sq(vv))), gg)

    cert = float(combine(alpha_m.upper, c2.upper, c_g.upper, dqd.upper, ddqd.upper)[1])
    att = float(combine(alpha_m.lower, c2.lower, c_g.lower, dqd.lower, ddqd.lower)[0])
    inputs = (alpha_m, c2, c_g, dqd, ddqd)  # SPECS["eta"].inputs, in that order
    return _finish(
        SPECS["eta"],
        cert,
        [att],
        clamp=False,
        converged=all(c.converged for c in inputs),
        method="from " + ", ".join(c.symbol for c in inputs),
    )


def compute_constants(
    model: ManipulatorModel,
    trajectory: Trajectory,
    horizon: float,
    *,
    rtol: float = RTOL,
    budget: Budget | None = None,
    progress: Callable[[str], None] | None = None,
) -> Constants:
    """Every constant of P2–P4, the trajectory bounds and η (certified and attained).

    Each configuration-space constant by the exact search where its box is small
    (:data:`EXACT_DIMS`), else by the q-box method (module docstring).
    """
    import time

    budget = budget or Budget()
    limit = budget.time_limit()
    if limit is not None and budget.seconds is None:  # the default: vatc verify in all
        limit *= 1.0 - DEFAULT_RESERVE
    end = None if limit is None else time.monotonic() + limit
    scalars = objectives(model)
    # planar arms with absolute angles from three links on: closed forms (the paper arm
    # keeps the exact search and its 0.1 % gaps); everything else: exact or q-box
    structure = planar_structure(model) if model.n > 2 else None
    matrices = matrix_objectives(model) if structure is None else {}
    trig = mass_polynomial(model) if structure is None and model.n > 2 else None
    tensors = tensor_polynomials(model) if structure is None and model.n > 2 else {}
    # relative angles: cg in closed form (planar_closed_form), the rest as above
    gravity = relative_gravity(model) if structure is None and model.n > 2 else None
    trajectory_objs = trajectory_objectives(trajectory, horizon)
    # verified PD's searches cost the most: PD_TIME_SHARE fair shares each
    pd_names = {"lambda_m", "lambda_M"} if trig is not None else set()
    left = len(scalars) + len(trajectory_objs) + (PD_TIME_SHARE - 1) * len(pd_names)

    def deadline(weight: float = 1.0) -> float | None:
        """``weight`` fair shares of the time left for the next search (``--budget Ts``).

        Each search stops within one call of its enclosure after its deadline
        (:class:`.branch_bound._Pace`, verified PD's batches), and what a search leaves
        unused passes to the next ones: so the cheap ones go first (the trajectory's
        1-D searches), then the table's order (λM, cheaper than λm, before it) but c2
        last, and the searches together end about ``limit`` after the start.
        """
        nonlocal left
        share = weight / left
        left -= weight
        if end is None:
            return None
        now = time.monotonic()
        return now + max(end - now, 0.0) * share

    found = {}
    # the trajectory's sups are 1-D searches of a few hundred boxes: never looser than RTOL
    # (a URDF arm's default rtol is for its configuration searches)
    sup_rtol = min(rtol, RTOL)
    for name, obj in trajectory_objs.items():
        c = certify(
            obj,
            rtol=sup_rtol,
            budget=budget.boxes_for("exact"),
            deadline=deadline(),
            progress=progress,
            extra_starts=0,
            pieces=TIME_PIECES,
        )
        c.rtol = sup_rtol
        found[name] = _with_sampled_speed(c, trajectory, horizon, name)
        _done(progress, found[name])
    # c2 last (its array has n⁴ entries: the dearest, on URDF arms never converged): it
    # gets all the time the others leave, none is left unused at the end
    for name in sorted(scalars, key=lambda k: k == "c2"):
        obj = scalars[name]
        closed = structure if structure is not None else gravity if name == "c_g" else None
        if closed is not None:
            found[name] = certify_planar(
                closed,
                obj,
                rtol=rtol,
                budget=budget.boxes_for("q-box"),
                deadline=deadline(),
                progress=progress,
            )
            _done(progress, found[name])
            continue
        matrix = matrices[name]
        if use_exact(model, matrix, name):
            found[name] = certify(
                obj,
                rtol=rtol,
                budget=budget.boxes_for("exact"),
                deadline=deadline(),
                progress=progress,
            )
        else:
            found[name] = certify_matrix(
                matrix,
                obj,
                rtol=rtol,
                budget=budget.boxes_for("q-box"),
                deadline=deadline(PD_TIME_SHARE if name in pd_names else 1.0),
                progress=progress,
                trig=trig if name in pd_names else None,
                tensor=tensors.get(name),
            )
        _done(progress, found[name])
    for c in found.values():
        c.rtol = rtol if c.rtol is None else c.rtol  # verified PD's own is set already
    found["eta"] = eta_constant(*(found[k] for k in SPECS["eta"].inputs))
    return Constants(**found, rtol=rtol, budget=budget)


def mass_polynomial(model: ManipulatorModel) -> TrigMass | None:
    """M(q) as an exact trigonometric polynomial (``verified PD``), or None where it is not one.

    URDF serial arms are (degree ≤ 2 per joint, checked on the expression graph); planar
    arms with relative angles are one in sin/cos of sums of angles (the degree walk's
    ``sums``), where verified PD measured 10–40× faster than the q-box search
    (docs/verification.md); anything else: q-box.
    """
    b = _Builder(model)
    q = ca.SX.sym("q", model.n)
    entries = ca.reshape(b.M(q), model.n**2, 1)
    for sums in (False, True):
        try:
            return TrigMass(entries, q, b.p, b.p_value, model.n, sums=sums)
        except ValueError:
            continue
    return None


def trig_tensors(model: ManipulatorModel, *, sums: bool = False) -> dict[str, TrigTensor]:
    """αM, c1, c2 (from M) and cg (from g) as exact trig polynomials (``trig q-box``): those
    whose arrays pass the degree walk (``sums``: with sin/cos of sums of angles)."""
    b = _Builder(model)
    q = ca.SX.sym("q", model.n)
    out: dict[str, TrigTensor] = {}
    try:
        m = TrigMass(ca.reshape(b.M(q), model.n**2, 1), q, b.p, b.p_value, model.n, sums=sums)
        out.update(mass_tensors(m))
    except ValueError:
        pass
    try:
        g = TrigArray.sample(ca.Function("gravity", [q, b.p], [b.g(q)]), b.p_value, sums=sums)
        out["c_g"] = gravity_tensor(g)
    except ValueError:
        pass
    return out


#: relative-angle arms (sin/cos of sums of angles): the constants where ``trig q-box`` beat
#: the q-box method when measured (docs/verification.md)
RELATIVE_TRIG = ("alpha_M", "c1", "c2", "c_g")  # cg: where the closed form's check fails


def tensor_polynomials(model: ManipulatorModel) -> dict[str, TrigTensor]:
    """The constants :func:`compute_constants` certifies by ``trig q-box``: every one whose
    array is a trig polynomial of single angles (URDF arms), and those of
    :data:`RELATIVE_TRIG` where it takes sums of angles (relative-angle planar arms)."""
    found = trig_tensors(model)
    if found:
        return found
    relative = trig_tensors(model, sums=True)
    return {name: t for name, t in relative.items() if name in RELATIVE_TRIG}


def _done(progress: Callable[[str], None] | None, c: Constant) -> None:
    if progress is not None:
        state = "" if c.converged else ", NOT converged (budget)"
        progress(f"certified {c.symbol} = {c.certified:.7g} ({c.method}, {c.boxes} boxes{state})")


def _with_sampled_speed(c: Constant, trajectory: Trajectory, horizon: float, name: str) -> Constant:
    """The attained speed is the best of the search and Trajectory.speed_bounds."""
    sampled = trajectory.speed_bounds(horizon)[0 if name == "dqd" else 1]
    if sampled <= c.certified:  # speed_bounds may be a closed form equal to the true sup
        c.attained = max(c.attained, sampled)
    return c


def matrix_objectives(model: ManipulatorModel) -> dict[str, MatrixObjective]:
    """The configuration-space constants as norms of arrays of q (:mod:`.matrix_bounds`)."""
    n = model.n
    b = _Builder(model)
    q = ca.SX.sym("q", n)
    eye = [ca.DM.eye(n)[:, k] for k in range(n)]
    m_q = b.M(q)
    c_k = [b.C(q, e) for e in eye]  # C(q, e_k): T[k, i, j] = C(q, e_k)_ij
    # each constant's array (order SPECS[name].rank, q-box axes in SPECS[name].axes)
    parts = {
        "lambda_M": [m_q],
        "lambda_m": [-m_q],
        "alpha_M": [ca.jacobian(m_q[:, j], q).T for j in range(n)],  # D[k, i, j] = ∂_k M_ij
        "c1": c_k,
        # E[l, k, i, j] = ∂_l C(q, e_k)_ij
        "c2": [ca.jacobian(ca.reshape(ck.T, n * n, 1), q).T for ck in c_k],
        "c_g": [ca.jacobian(b.g(q), q)],
    }
    out = {}
    for name, arrays in parts.items():
        rank = SPECS[name].rank
        if rank == 2:
            entries = ca.reshape(arrays[0].T, n * n, 1)
        else:
            entries = tensor_entries(arrays)
        lower, upper = np.full(n, Q_LOWER), np.full(n, Q_UPPER)
        # symmetries (absolute angles: only differences; relative: q1 unused) fix coordinates
        f = ca.Function(f"{name}_entries", [q, b.p], [entries])
        for i in iv.invariant_coordinates(f, 0, range(n)):
            lower[i] = upper[i] = 0.0
        # T(−q) = T(q) (planar arms with absolute angles: cosines of differences): with the
        # box symmetric about 0 (and the fixed coordinates at 0), half of one coordinate
        free = np.nonzero(upper > lower)[0]
        if free.size and np.all(lower == -upper) and iv.even_in(f, 0, range(n)):
            lower[free[-1]] = 0.0
        out[name] = MatrixObjective(
            name=name,
            x=q,
            entries=entries,
            shape=(n,) * rank,
            # a quadratic form's largest eigenvalue (λM, and λm as −M's), else the 2-norm
            functional="norm" if SPECS[name].squared else "lmax",
            flattenings=((0,),) if rank == 2 else all_flattenings(rank),
            p=b.p,
            p_value=b.p_value,
            lower=lower,
            upper=upper,
        )
    return out
