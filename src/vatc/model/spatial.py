"""A spatial serial manipulator read from URDF: its description and its M(q), P(q) in CasADi.

:class:`SpatialArmDescription` is the plain-data twin of the planar
:class:`~vatc.model.description.ArmDescription` (same methods: ``n``, ``unknown``,
``parameter_names``, ``theta``, ``with_parameters``, ...), so :class:`ManipulatorModel` and
every stage downstream take either. Its numbers come from :func:`vatc.model.urdf.load_chain`.

Parameters (P5). Body k (the link moved by the k-th chain joint, rigidly attached links
lumped) has the ten standard inertial parameters about its own frame: ``m{k}``, the first
moment ``mc{k}_x``, ``mc{k}_y``, ``mc{k}_z`` (= m·c) and the inertia tensor about the frame
origin ``I{k}_xx``, ``I{k}_xy``, ``I{k}_xz``, ``I{k}_yy``, ``I{k}_yz``, ``I{k}_zz``. The
dynamics are linear in all of them, so any subset may be unknown. ``unknown`` may also name a
URDF link: ``"wrist_3_link"`` (its ten) or ``"wrist_3_link.I_zz"`` (one).

Dynamics. The kinetic energy of body k is T_k = ½ m |v|² − vᵀ S(m c) ω + ½ ωᵀ I_o ω (v, ω
its body-frame velocities), so M = Σ_k J_kᵀ I_k J_k (eq. (1)); it is computed by the
composite-rigid-body algorithm from relative poses (:func:`mass_matrix_and_potential`), with
P = −Σ_k g·(m p_k + R_k h). τ = M q̈ + C q̇ + g by the recursive Newton–Euler algorithm
(:func:`inverse_dynamics`).
C by Christoffel symbols and g = ∂P/∂q follow in :class:`ManipulatorModel`, as for the
planar arms.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from vatc.errors import VatcInputError
from vatc.model.description import ArmDescription, ParameterSplit
from vatc.model.urdf import INERTIAL_FIELDS, Chain, ChainJoint, load_chain, resolve_urdf
from vatc.validate import number

_KEYS = {"urdf", "base_link", "tip_link", "locked", "gravity", "unknown", "name"}
#: FMI units of the ten parameters
UNITS = {"m": "kg", "mc": "kg.m", "I": "kg.m2"}


def parameter_name(field: str, k: int) -> str:
    """``m`` → ``m3``, ``mc_x`` → ``mc3_x``, ``I_zz`` → ``I3_zz`` for body 3."""
    if field == "m":
        return f"m{k}"
    head, tail = field.split("_")
    return f"{head}{k}_{tail}"


def split_parameter(name: str) -> tuple[str, int] | None:
    """(field, body) of a spatial parameter name, e.g. ``"mc3_x"`` → ("mc_x", 3); or None."""
    head, _, tail = name.partition("_")
    for prefix in ("mc", "m", "I"):
        if head.startswith(prefix) and head[len(prefix) :].isdigit():
            k = int(head[len(prefix) :])
            field = prefix if not tail else f"{prefix}_{tail}"
            if field in INERTIAL_FIELDS and k >= 1:
                return field, k
    return None


def spatial_parameter_info(name: str) -> tuple[str, str] | None:
    """(FMI unit, text) of a first-moment or inertia parameter (``mc3_x``, ``I3_zz``), else None.

    For the FMU variable tables; ``m{k}`` is a mass for planar and spatial arms alike.
    """
    parsed = split_parameter(name)
    if parsed is None or parsed[0] == "m":
        return None
    field, k = parsed
    head, _, axis = field.partition("_")
    what = {"mc": "first moment m*c", "I": "inertia about the frame origin"}[head]
    return UNITS[head], f"{what} {axis} of body {k} in its frame"


@dataclass(frozen=True)
class SpatialArmDescription(ParameterSplit):
    """A serial arm of revolute joints from a URDF, with its parameters and unknowns."""

    joints: tuple[ChainJoint, ...]
    tip: tuple[tuple[float, ...], ...]
    down: tuple[float, float, float]
    unknown: tuple[str, ...]
    gravity: float = 9.81
    name: str = "urdf-arm"
    urdf: str = ""
    base_link: str = ""
    tip_link: str = ""
    locked: tuple[tuple[str, float], ...] = ()
    #: URDF joint angles are measured from the previous link: relative coordinates.
    angles: str = "relative"
    #: no planar gravity angle: gravity is −z of the URDF root (``down`` in the base frame)
    gravity_angle: float = 0.0

    def __post_init__(self) -> None:
        unknown = tuple(self.unknown)
        names = set(self.parameter_names())
        for p in unknown:
            if p not in names:
                raise VatcInputError(
                    "unknown",
                    f"parameter names m{{k}}, mc{{k}}_x, I{{k}}_zz, ... for k = 1..{self.n}, "
                    "or a URDF link name (optionally .m, .mc_x, .I_zz, ...)",
                    p,
                )
        if len(set(unknown)) != len(unknown):
            raise VatcInputError("unknown", "each parameter named once", list(unknown))
        if not unknown:
            raise VatcInputError("unknown", "at least one unknown parameter", [])
        object.__setattr__(self, "unknown", unknown)

    # -- the ArmDescription interface ----------------------------------------------------
    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.joints)

    @property
    def n_theta(self) -> int:
        """Number of unknown parameters l."""
        return len(self.unknown)

    @property
    def spatial(self) -> bool:
        """A spatial arm (the planar description says False)."""
        return True

    def parameter_names(self) -> tuple[str, ...]:
        """m1, mc1_x, ..., I1_zz, m2, ...: ten per body."""
        return tuple(parameter_name(f, k) for k in range(1, self.n + 1) for f in INERTIAL_FIELDS)

    def parameter_values(self) -> dict[str, float]:
        """Every parameter by name, with its value (lumped from the URDF)."""
        return dict(
            zip(
                self.parameter_names(),
                (x for joint in self.joints for x in joint.inertial),
                strict=True,
            )
        )

    def with_parameters(self, **values: float) -> SpatialArmDescription:
        """A copy with some of the ten parameters of some bodies changed by name.

        The result must be a physically consistent body: m > 0 where it was, and the inertia
        about the centre of mass positive semi-definite.
        """
        params = self.parameter_values()
        for name, value in values.items():
            if name not in params:
                raise VatcInputError(
                    "parameter", f"a name like m1, mc1_x, I1_zz up to body {self.n}", name
                )
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise VatcInputError(name, "a number", value)
            if not math.isfinite(value):
                raise VatcInputError(name, "a finite number", value)
            params[name] = float(value)
        joints = []
        for k, joint in enumerate(self.joints, start=1):
            body = tuple(params[parameter_name(f, k)] for f in INERTIAL_FIELDS)
            _check_body(body, k)
            joints.append(dataclasses.replace(joint, inertial=body))
        return dataclasses.replace(self, joints=tuple(joints))

    @classmethod
    def from_mapping(
        cls, data: Mapping, source: str | None = None, relative_to: Path | None = None
    ) -> SpatialArmDescription:
        """From a scenario's ``[model]`` table with ``urdf`` (paths relative to ``relative_to``).

        Keys: ``urdf``, ``base_link``, ``tip_link``, ``locked`` (joint = value), ``gravity``
        (m/s², along −z of the URDF root), ``unknown``, ``name``.
        """
        try:
            return _from_mapping(cls, data, relative_to)
        except VatcInputError as err:
            raise (err.with_source(source) if source and not err.source else err) from None

    def to_chain(self) -> Chain:
        return Chain(joints=self.joints, tip=self.tip, down=self.down)


def _check_body(body: Sequence[float], k: int) -> None:
    m, h = body[0], np.array(body[1:4])
    if m < 0:
        raise VatcInputError(f"m{k}", "a non-negative mass", m)
    if m == 0:
        if np.any(h != 0):
            raise VatcInputError(f"mc{k}_x", "a zero first moment for a massless body", list(h))
        return
    i_o = np.array(
        [[body[4], body[5], body[6]], [body[5], body[7], body[8]], [body[6], body[8], body[9]]]
    )
    c = h / m
    i_com = i_o - m * (np.dot(c, c) * np.eye(3) - np.outer(c, c))
    lowest = float(np.linalg.eigvalsh(i_com).min())
    if lowest < -1e-9 * max(1.0, float(np.abs(i_com).max())):
        raise VatcInputError(
            f"I{k}",
            f"an inertia of body {k} positive semi-definite about its centre of mass "
            f"(smallest eigenvalue {lowest:.3g} kg m2)",
            [round(x, 9) for x in body[4:]],
        )


def _expand_unknown(raw: Sequence, joints: Sequence[ChainJoint]) -> tuple[str, ...]:
    """Link names (``"link"`` or ``"link.I_zz"``) → canonical names; others as given."""
    by_link = {j.child: k for k, j in enumerate(joints, start=1)}
    out: list[str] = []
    for item in raw:
        if not isinstance(item, str):
            raise VatcInputError("model.unknown", "parameter names (strings)", item)
        link, dot, field = item.partition(".")
        if link in by_link:
            k = by_link[link]
            if not dot:
                out += [parameter_name(f, k) for f in INERTIAL_FIELDS]
                continue
            if field not in INERTIAL_FIELDS:
                raise VatcInputError(
                    "model.unknown", f"{link}.<one of {', '.join(INERTIAL_FIELDS)}>", item
                )
            out.append(parameter_name(field, k))
        else:
            out.append(item)
    return tuple(out)


def _from_mapping(cls, data: Mapping, relative_to: Path | None) -> SpatialArmDescription:
    for key in data:
        if key not in _KEYS:
            raise VatcInputError(f"model.{key}", "one of " + ", ".join(sorted(_KEYS)), key)
    for key in ("urdf", "base_link", "tip_link", "unknown"):
        if key not in data:
            raise VatcInputError(f"model.{key}", "a value (missing)")
    for key in ("base_link", "tip_link"):
        if not isinstance(data[key], str):
            raise VatcInputError(f"model.{key}", "a link name", data[key])
    locked = data.get("locked", {})
    if not isinstance(locked, Mapping):
        raise VatcInputError("model.locked", "a table of joint = value", locked)
    # the numbers first (the one validator of every scenario number), then the URDF
    locked = {str(k): number(v, f"model.locked.{k}") for k, v in locked.items()}
    gravity = number(data.get("gravity", 9.81), "model.gravity", nonneg=True)
    path = resolve_urdf(data["urdf"], relative_to)
    chain = load_chain(path, data["base_link"], data["tip_link"], locked)
    raw_unknown = data["unknown"]
    if not isinstance(raw_unknown, Sequence) or isinstance(raw_unknown, str):
        raise VatcInputError("model.unknown", "an array of parameter names", raw_unknown)
    try:
        return cls(
            joints=chain.joints,
            tip=chain.tip,
            down=chain.down,
            unknown=_expand_unknown(raw_unknown, chain.joints),
            gravity=float(gravity),
            name=str(data.get("name", path.stem)),
            urdf=str(path),
            base_link=data["base_link"],
            tip_link=data["tip_link"],
            locked=tuple(sorted(locked.items())),
        )
    except VatcInputError as err:
        field_name = err.field if err.field.startswith("model.") else f"model.{err.field}"
        raise VatcInputError(field_name, err.expected, err.got) from None


# -- kinematics and energies in CasADi -------------------------------------------------------
def _rot(axis: Sequence[float], c: ca.SX, s: ca.SX) -> ca.SX:
    """Rotation about a constant unit axis a by the angle of cosine c and sine s.

    R = c 1 + s S(a) + (1 − c) a aᵀ written entry by entry with the zero terms left out, so
    an axis-aligned joint gives the textbook [[c, −s, 0], [s, c, 0], [0, 0, 1]] (tighter
    interval enclosures, smaller expressions).
    """
    a = np.asarray(axis, dtype=float)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    aa = np.outer(a, a)
    entries = []
    for i in range(3):
        row = []
        for j in range(3):
            if i == j and aa[i, i] == 1.0:
                row.append(ca.SX(1.0))
                continue
            e = c if i == j else ca.SX(0.0)
            if k[i, j] != 0:
                e = e + k[i, j] * s
            if aa[i, j] != 0:
                e = e + aa[i, j] * (1 - c)
            row.append(e)
        entries.append(ca.horzcat(*row))
    return ca.vertcat(*entries)


def _skew(v: ca.SX) -> ca.SX:
    return ca.vertcat(
        ca.horzcat(0, -v[2], v[1]), ca.horzcat(v[2], 0, -v[0]), ca.horzcat(-v[1], v[0], 0)
    )


def _body(params: Mapping[str, ca.SX], k: int) -> tuple[ca.SX, ca.SX, ca.SX]:
    """(m, h = m c, I_o) of body k from the parameter symbols."""
    p = {f: params[parameter_name(f, k)] for f in INERTIAL_FIELDS}
    h = ca.vertcat(p["mc_x"], p["mc_y"], p["mc_z"])
    i_o = ca.vertcat(
        ca.horzcat(p["I_xx"], p["I_xy"], p["I_xz"]),
        ca.horzcat(p["I_xy"], p["I_yy"], p["I_yz"]),
        ca.horzcat(p["I_xz"], p["I_yz"], p["I_zz"]),
    )
    return p["m"], h, i_o


def _local(description: SpatialArmDescription, q: ca.SX) -> list[tuple[ca.SX, ca.DM]]:
    """[(R, t)] of body k in the frame of body k − 1: R⁰_k Rot(a_k, q_k), t⁰_k."""
    out = []
    for k, joint in enumerate(description.joints):
        origin = np.array(joint.origin)
        rot = ca.mtimes(ca.DM(origin[:3, :3]), _rot(joint.axis, ca.cos(q[k]), ca.sin(q[k])))
        out.append((rot, ca.DM(origin[:3, 3])))
    return out


def body_poses(description: SpatialArmDescription, q: ca.SX) -> list[tuple[ca.SX, ca.SX]]:
    """[(R_k, p_k)] of every body frame in base coordinates, k = 1..n (forward kinematics)."""
    rot, pos = ca.SX.eye(3), ca.SX.zeros(3)
    poses = []
    for local_rot, t in _local(description, q):
        pos = pos + ca.mtimes(rot, t)
        rot = ca.mtimes(rot, local_rot)
        poses.append((rot, pos))
    return poses


def mass_matrix_and_potential(
    description: SpatialArmDescription, q: ca.SX, params: Mapping[str, ca.SX]
) -> tuple[ca.SX, ca.SX]:
    """M(q) by the composite-rigid-body algorithm and the potential energy P(q), both linear in
    the parameters.

    ``params`` maps every name of :meth:`SpatialArmDescription.parameter_names` to its symbol.
    Composite bodies, from the tip down: the subtree of body k as ten parameters about frame k,
    (m, h, I_o)_k += (m, R h + m t, R I_o Rᵀ − m S(t)² − S(t)S(R h) − S(R h)S(t))_{k+1}, with
    (R, t) body k+1's pose in frame k (:func:`vatc.model.urdf.transform_params`). M_kk =
    a_kᵀ I_o,k a_k; the momentum of the subtree turning about axis k, (I_o a_k, a_k × h) in
    frame k, carried to frame j < k gives M_jk = a_jᵀ n_j. Every pose is relative, so M never
    sees q_1 nor the base orientation (as physics says): a smaller graph and tighter interval
    enclosures than the Jacobian form Σ m J_vᵀJ_v + ... (1181 against 3304 instructions for
    the Panda). Gravity is carried into each body frame, d_k = R_kᵀ d_{k−1}, so an axis along
    gravity drops out of P too.
    """
    n = description.n
    local = _local(description, q)
    axes = [ca.DM(joint.axis) for joint in description.joints]
    composite = [list(_body(params, k + 1)) for k in range(n)]
    for k in range(n - 1, 0, -1):
        m, h, i_o = composite[k]
        rot, t = local[k]
        rh = ca.mtimes(rot, h)
        st, sh = _skew(t), _skew(rh)
        inertia = (
            ca.mtimes(ca.mtimes(rot, i_o), rot.T)
            - m * ca.mtimes(st, st)
            - (ca.mtimes(st, sh) + ca.mtimes(sh, st))
        )
        parent = composite[k - 1]
        composite[k - 1] = [parent[0] + m, parent[1] + rh + m * t, parent[2] + inertia]
    M = ca.SX.zeros(n, n)
    for k in range(n):
        _, h, i_o = composite[k]
        moment, force = ca.mtimes(i_o, axes[k]), ca.cross(axes[k], h)
        M[k, k] = ca.dot(axes[k], moment)
        for j in range(k - 1, -1, -1):
            rot, t = local[j + 1]
            force = ca.mtimes(rot, force)
            moment = ca.mtimes(rot, moment) + ca.cross(t, force)
            M[j, k] = M[k, j] = ca.dot(axes[j], moment)
    # P = −Σ_k g·(m_k p_k + R_k h_k) with g carried into the body frames
    down = ca.DM(description.down) * description.gravity
    potential, height = 0, 0
    for k, (local_rot, t) in enumerate(local):
        height = height + ca.dot(down, t)  # g·p_k = Σ_{j<=k} d_{j-1}·t⁰_j
        down = ca.mtimes(local_rot.T, down)  # d_k = R_kᵀ d_{k-1}, in body k's frame
        h = ca.vertcat(*(params[parameter_name(f, k + 1)] for f in ("mc_x", "mc_y", "mc_z")))
        potential += -(params[f"m{k + 1}"] * height + ca.dot(down, h))
    return M, potential


def arm_from_mapping(
    data: Mapping, source: str | None = None, relative_to: Path | None = None
) -> ArmDescription | SpatialArmDescription:
    """A scenario's ``[model]`` table: a URDF arm when it names ``urdf``, else a planar one."""
    if isinstance(data, Mapping) and "urdf" in data:
        return SpatialArmDescription.from_mapping(data, source, relative_to)
    return ArmDescription.from_mapping(data, source)


def inverse_dynamics(
    description: SpatialArmDescription,
    q: ca.SX,
    dq: ca.SX,
    ddq: ca.SX,
    params: Mapping[str, ca.SX],
    gravity: bool = True,
) -> ca.SX:
    """τ = M(q) q̈ + C(q, q̇) q̇ + g(q) by the recursive Newton–Euler algorithm, in body frames.

    The same vector as the Lagrangian's (tested against it and against Pinocchio), in O(n)
    operations instead of the O(n³) of M q̈ + C q̇: the controller's Λ_d and Φ_d, the
    simulator's and the plant FMU's bias terms use it. ``gravity=False`` leaves g out. The base
    accelerates at −g (so gravity enters every body through its acceleration); each body's
    wrench about its frame origin is f = m a + ω̇ × h + ω × (ω × h),
    n = I_o ω̇ + ω × (I_o ω) + h × a, with h = m c.
    """
    local = _local(description, q)
    omega, domega = ca.SX.zeros(3), ca.SX.zeros(3)
    acc = -ca.DM(description.down) * description.gravity if gravity else ca.SX.zeros(3)
    wrenches = []
    for k, ((rot, t), joint) in enumerate(zip(local, description.joints, strict=True)):
        axis = ca.DM(joint.axis)
        acc = ca.mtimes(rot.T, acc + ca.cross(domega, t) + ca.cross(omega, ca.cross(omega, t)))
        omega_in = ca.mtimes(rot.T, omega)
        omega = omega_in + axis * dq[k]
        domega = ca.mtimes(rot.T, domega) + axis * ddq[k] + ca.cross(omega_in, axis * dq[k])
        m, h, i_o = _body(params, k + 1)
        force = m * acc + ca.cross(domega, h) + ca.cross(omega, ca.cross(omega, h))
        moment = ca.mtimes(i_o, domega) + ca.cross(omega, ca.mtimes(i_o, omega)) + ca.cross(h, acc)
        wrenches.append((force, moment))
    tau = [None] * description.n
    force, moment = ca.SX.zeros(3), ca.SX.zeros(3)
    for k in range(description.n - 1, -1, -1):
        if k + 1 < description.n:
            rot, t = local[k + 1]
            child_force = ca.mtimes(rot, force)
            force = wrenches[k][0] + child_force
            moment = wrenches[k][1] + ca.mtimes(rot, moment) + ca.cross(t, child_force)
        else:
            force, moment = wrenches[k]
        tau[k] = ca.dot(ca.DM(description.joints[k].axis), moment)
    return ca.vertcat(*tau)


def forward_kinematics(description: SpatialArmDescription) -> ca.Function:
    """Function ``q -> (points, frames)`` for drawing the arm.

    ``points`` (3, n + 2): the base origin, the origins of the n joint frames and the tip link;
    ``frames`` (3, 3n): the rotation matrices R_1 ... R_n of the body frames, side by side;
    all in base coordinates (m).
    """
    q = ca.SX.sym("q", description.n)
    poses = body_poses(description, q)
    last_rot, last_pos = poses[-1]
    tip = np.array(description.tip)
    tip_pos = last_pos + ca.mtimes(last_rot, ca.DM(tip[:3, 3]))
    points = ca.horzcat(ca.SX.zeros(3), *[p for _, p in poses], tip_pos)
    frames = ca.horzcat(*[r for r, _ in poses])
    return ca.Function("forward_kinematics", [q], [points, frames], ["q"], ["points", "frames"])


def reach(description: SpatialArmDescription) -> float:
    """An upper bound on the distance of any point of the chain from the base (m)."""
    lengths = [float(np.linalg.norm(np.array(j.origin)[:3, 3])) for j in description.joints]
    return float(sum(lengths) + np.linalg.norm(np.array(description.tip)[:3, 3]))


#: any arm vatc models: planar (TOML links) or spatial (URDF)
Arm = ArmDescription | SpatialArmDescription
