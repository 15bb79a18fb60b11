"""A serial chain read from a URDF file: joint frames, axes and lumped inertial parameters.

The URDF is parsed by `yourdfpy <https://github.com/clemense/yourdfpy>`_ (why: see
``docs/model.md``); this module only walks the parsed tree and reduces it to plain numbers:

- the chain is the path of joints from ``base_link`` to ``tip_link``; its revolute and
  continuous joints are the coordinates q (in the order of the path);
- every other joint reached from ``base_link`` is rigid: ``fixed`` joints, and joints locked at
  the value given in ``locked`` (any movable type, e.g. a Panda's prismatic fingers);
- each moving body k (the child link of the k-th chain joint) carries the inertia of every
  link rigidly attached to it (fixed and locked joints, side branches, the links past the
  tip), expressed as the ten standard parameters about the body frame (the joint frame):
  m, m·c (first moment), I (inertia tensor about the frame origin, not about the centre of
  mass);
- links that hang rigidly below ``base_link`` (before the first chain joint) do not move and are
  dropped; so is everything outside the subtree of ``base_link`` (the base is fixed to the
  world); a movable joint on the way from the URDF's root to ``base_link`` must be locked, as
  it sets the direction of gravity in the base frame.

Errors (a prismatic, floating or planar joint on the chain, an unlocked movable joint off the
chain, a mimic joint on the chain, a closed chain, an unknown link or joint, a file that does
not parse) raise :class:`~vatc.errors.VatcInputError` naming the file and the element.

``package://NAME/path`` references (used by the ROS world and by the robots of the
``example-robot-data`` package, inside their URDF files too) are resolved to
``<prefix>/share/NAME/path`` for the prefixes of the running Python (``sys.prefix``, the
``cmeel.prefix`` folders of site-packages) and of ``AMENT_PREFIX_PATH``; :func:`resolve_urdf`.
"""

from __future__ import annotations

import os
import site
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vatc.errors import VatcInputError

PACKAGE_SCHEME = "package://"
REVOLUTE = ("revolute", "continuous")
#: The ten standard inertial parameters of one body, in this order (URDF's inertia order).
INERTIAL_FIELDS = ("m", "mc_x", "mc_y", "mc_z", "I_xx", "I_xy", "I_xz", "I_yy", "I_yz", "I_zz")
#: A ``yourdfpy.Joint`` (yourdfpy has no type hints).
UrdfJoint = Any


@dataclass(frozen=True)
class ChainJoint:
    """One revolute joint of the chain, with the rigid transform that leads to it.

    ``origin``: the 4×4 homogeneous transform (as nested tuples) from the previous body frame
    (the base frame for the first joint) to this joint's frame at q = 0, including every fixed
    or locked joint passed on the way. ``axis``: the unit rotation axis in the joint frame.
    ``child``: the URDF link that is body k; ``inertial``: the ten parameters of body k
    (:data:`INERTIAL_FIELDS`) about its frame, in its frame, every rigidly attached link lumped.
    """

    name: str
    child: str
    origin: tuple[tuple[float, ...], ...]
    axis: tuple[float, float, float]
    inertial: tuple[float, ...]


@dataclass(frozen=True)
class Chain:
    """The reduced chain: joints in order, the tip's transform, gravity's direction in the base.

    ``tip``: transform from the last body frame to ``tip_link``; ``down``: the unit vector of
    gravity (−z of the URDF root) in base-frame coordinates.
    """

    joints: tuple[ChainJoint, ...]
    tip: tuple[tuple[float, ...], ...]
    down: tuple[float, float, float]


def package_roots() -> list[Path]:
    """The ``share`` folders searched for ``package://NAME/...`` (existing ones, in order)."""
    prefixes = [Path(sys.prefix)]
    for sp in [*site.getsitepackages(), site.getusersitepackages(), *sys.path]:
        prefixes.append(Path(sp) / "cmeel.prefix")
    prefixes += [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    roots, seen = [], set()
    for prefix in prefixes:
        share = prefix / "share"
        key = str(share)
        if key not in seen and share.is_dir():
            seen.add(key)
            roots.append(share)
    return roots


def resolve_package(reference: str) -> Path | None:
    """The file of a ``package://NAME/path`` reference, or ``None`` if no prefix has it."""
    rest = reference[len(PACKAGE_SCHEME) :]
    for root in package_roots():
        candidate = root / rest
        if candidate.is_file():
            return candidate
    return None


def resolve_urdf(reference: str, relative_to: Path | None = None) -> Path:
    """The URDF file of a scenario's ``urdf`` value.

    ``package://NAME/path`` (an installed package's share folder, e.g.
    ``package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf``) or a path;
    a relative path is taken relative to ``relative_to`` (the scenario file's folder).
    """
    if not isinstance(reference, str) or not reference:
        raise VatcInputError("model.urdf", "a file path or package://NAME/path", reference)
    if reference.startswith(PACKAGE_SCHEME):
        found = resolve_package(reference)
        if found is None:
            package = reference[len(PACKAGE_SCHEME) :].split("/", 1)[0]
            hint = (
                " (pip install example-robot-data, or pip install 'vatc[robots]')"
                if package == "example-robot-data"
                else ""
            )
            raise VatcInputError(
                "model.urdf",
                f"a file of an installed package {package}{hint}",
                reference,
            )
        return found
    path = Path(reference).expanduser()
    if not path.is_absolute() and relative_to is not None:
        path = relative_to / path
    if not path.is_file():
        raise VatcInputError("model.urdf", "an existing URDF file", str(path))
    return path


def _load(path: Path):  # -> yourdfpy.URDF
    """Parse strictly: malformed XML is an error (yourdfpy alone would recover from it)."""
    import logging

    import yourdfpy
    from lxml import etree

    try:
        root = etree.parse(str(path), etree.XMLParser(remove_blank_text=True)).getroot()
    except (OSError, etree.XMLSyntaxError) as err:
        raise _bad("urdf", "a well-formed URDF (XML) file", str(err), str(path)) from None
    if root.tag != "robot":
        raise _bad("urdf", "a <robot> root element", f"<{root.tag}>", str(path))
    logging.getLogger("yourdfpy").setLevel(logging.CRITICAL)
    try:
        urdf = yourdfpy.URDF.load(
            str(path),
            build_scene_graph=False,
            build_collision_scene_graph=False,
            load_meshes=False,
            load_collision_meshes=False,
        )
    except (KeyError, AttributeError, ValueError, TypeError) as err:
        # a missing attribute (<joint> without name, <parent> without link, a non-number)
        what = "a valid URDF (every <link>/<joint> complete)"
        raise _bad("urdf", what, f"{type(err).__name__}: {err}", str(path)) from None
    for joint in urdf.robot.joints:
        if joint.type not in (*REVOLUTE, "prismatic", "fixed", "floating", "planar"):
            raise _bad(
                f"joint {joint.name!r}",
                "type revolute, continuous, prismatic, fixed, floating or planar",
                joint.type,
                str(path),
            )
    return urdf


def _bad(element: str, expected: str, got: object, source: str) -> VatcInputError:
    """An error in the URDF file ``source`` itself, naming the file and the element."""
    return VatcInputError(f"{source}: {element}", expected, got)


def _matrix(origin) -> np.ndarray:
    return np.eye(4) if origin is None else np.asarray(origin, dtype=float)


def _axis(joint: UrdfJoint, source: str) -> np.ndarray:
    axis = np.array([1.0, 0.0, 0.0]) if joint.axis is None else np.asarray(joint.axis, float)
    if axis.shape != (3,):
        raise _bad(f"joint {joint.name!r}.axis", "three numbers x y z", axis.tolist(), source)
    norm = float(np.linalg.norm(axis))
    if not np.isfinite(norm) or norm < 1e-12:
        raise _bad(f"joint {joint.name!r}.axis", "a non-zero axis", list(axis), source)
    return axis / norm


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues' formula: rotation by ``angle`` about the unit ``axis``."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


def _joint_motion(joint, value: float, source: str) -> np.ndarray:
    """The 4×4 motion of a joint at ``value`` (after its origin): rotation or translation."""
    motion = np.eye(4)
    if joint.type in REVOLUTE:
        motion[:3, :3] = _rotation(_axis(joint, source), value)
    elif joint.type == "prismatic":
        motion[:3, 3] = _axis(joint, source) * value
    return motion


def _link_inertial(link) -> np.ndarray:
    """The ten parameters of one URDF link about its own frame (zeros without <inertial>)."""
    inertial = link.inertial
    if inertial is None or inertial.mass is None:
        return np.zeros(10)
    return _params(float(inertial.mass), _matrix(inertial.origin), inertial.inertia)


def _params(mass: float, frame: np.ndarray, inertia_com) -> np.ndarray:
    """Ten parameters about the origin of the frame in which the COM frame sits at ``frame``."""
    rot, c = frame[:3, :3], frame[:3, 3]
    i_com = np.zeros((3, 3)) if inertia_com is None else np.asarray(inertia_com, float)
    i_o = rot @ i_com @ rot.T + mass * (np.dot(c, c) * np.eye(3) - np.outer(c, c))
    return np.array(
        [mass, *(mass * c), i_o[0, 0], i_o[0, 1], i_o[0, 2], i_o[1, 1], i_o[1, 2], i_o[2, 2]]
    )


def transform_params(params: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """Ten parameters (about a child frame) re-expressed about a parent frame.

    ``frame`` is the child frame's pose in the parent frame. With h = m c and I_o about the
    child origin: h' = R h + m p, I' = R I_o Rᵀ + m(|p|² 1 − p pᵀ) − (S(p) S(R h) + S(R h) S(p)).
    """
    m, h = params[0], params[1:4]
    i_o = np.array(
        [
            [params[4], params[5], params[6]],
            [params[5], params[7], params[8]],
            [params[6], params[8], params[9]],
        ]
    )
    rot, p = frame[:3, :3], frame[:3, 3]
    rh = rot @ h
    sp, sh = _skew(p), _skew(rh)
    i_new = rot @ i_o @ rot.T - m * (sp @ sp) - (sp @ sh + sh @ sp)
    h_new = rh + m * p
    return np.array(
        [m, *h_new, i_new[0, 0], i_new[0, 1], i_new[0, 2], i_new[1, 1], i_new[1, 2], i_new[2, 2]]
    )


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def _nested(matrix: np.ndarray) -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(float(x) for x in row) for row in matrix)


def _triple(vector: np.ndarray) -> tuple[float, float, float]:
    """A 3-vector as plain floats."""
    x, y, z = (float(c) for c in vector)
    return x, y, z


def load_chain(
    path: Path, base_link: str, tip_link: str, locked: Mapping[str, float] | None = None
) -> Chain:
    """Reduce the URDF at ``path`` to the revolute chain ``base_link`` → ``tip_link``: the
    names checked, the tree read (:class:`_Tree`), gravity in the base frame, the movable
    joints selected, every other link lumped into the body it is rigidly attached to."""
    urdf = _load(path)
    locked = dict(locked or {})
    _check_names(urdf, path, base_link, tip_link, locked)
    tree = _Tree(urdf, path, locked)
    down = tree.gravity(base_link)
    movable = tree.movable(base_link, tip_link)
    lumped, offsets, tip = tree.lump(base_link, tip_link, movable)
    return Chain(
        joints=tuple(
            ChainJoint(
                name=j.name,
                child=j.child,
                origin=_nested(offsets[k]),
                axis=_triple(_axis(j, tree.source)),
                inertial=tuple(float(x) for x in lumped[k]),
            )
            for k, j in enumerate(movable)
        ),
        tip=_nested(tip),
        down=_triple(down),
    )


def _check_names(urdf, path: Path, base_link: str, tip_link: str, locked: Mapping) -> None:
    """``base_link``, ``tip_link`` are links and the ``locked`` names are joints."""
    for field_name, link in (("model.base_link", base_link), ("model.tip_link", tip_link)):
        if link not in urdf.link_map:
            names = ", ".join(sorted(urdf.link_map)[:12])
            raise VatcInputError(field_name, f"a link of {path.name} ({names}, ...)", link)
    for name in locked:
        if name not in urdf.joint_map:
            joints = ", ".join(urdf.joint_map)
            raise VatcInputError(
                "model.locked", f"joints of {path.name} ({joints})", name, str(path)
            )


class _Tree:
    """The URDF's kinematic tree (each link's parent joint, each link's child joints) with
    the ``locked`` joint values; the steps of :func:`load_chain`."""

    def __init__(self, urdf, path: Path, locked: dict[str, float]) -> None:
        self.path = path
        self.source = str(path)
        self.locked = locked
        self.links = urdf.link_map
        self.joints = urdf.joint_map
        self.parent_joint: dict[str, UrdfJoint] = {}
        self.children: dict[str, list[UrdfJoint]] = {}
        for joint in urdf.robot.joints:
            for end in (joint.parent, joint.child):
                if end not in self.links:
                    raise _bad(f"joint {joint.name!r}", "links that exist", end, self.source)
            if joint.child in self.parent_joint:
                other = self.parent_joint[joint.child].name
                raise _bad(
                    f"link {joint.child!r}",
                    f"one parent joint (a tree); joints {other!r} and {joint.name!r} both end "
                    "there (a closed chain)",
                    joint.child,
                    self.source,
                )
            self.parent_joint[joint.child] = joint
        for joint in urdf.robot.joints:
            self.children.setdefault(joint.parent, []).append(joint)

    def path_up(self, link: str) -> list[UrdfJoint]:
        """Joints from the root down to ``link``."""
        out, seen = [], {link}
        while link in self.parent_joint:
            joint = self.parent_joint[link]
            out.append(joint)
            link = joint.parent
            if link in seen:
                raise _bad(f"link {link!r}", "a tree (no cycle)", joint.name, self.source)
            seen.add(link)
        return out[::-1]

    def rigid(self, joint: UrdfJoint) -> np.ndarray | None:
        """The transform parent → child of a joint that does not move here (None: it moves)."""
        if joint.type == "fixed":
            return _matrix(joint.origin)
        if joint.name not in self.locked:
            return None
        value = self.locked[joint.name]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise VatcInputError(f"model.locked.{joint.name}", "a number", value)
        if joint.type in ("floating", "planar"):
            what = "a 1-dof joint (not floating or planar)"
            raise VatcInputError(f"model.locked.{joint.name}", what, value)
        return _matrix(joint.origin) @ _joint_motion(joint, float(value), self.source)

    def gravity(self, base_link: str) -> np.ndarray:
        """−z of the root in the base frame (movable joints above the base must be locked)."""
        to_base = np.eye(4)
        for joint in self.path_up(base_link):
            t = self.rigid(joint)
            if t is None:
                raise _bad(
                    f"joint {joint.name!r}",
                    f"fixed, or locked (model.locked): it is between the root and {base_link!r}",
                    joint.type,
                    self.source,
                )
            to_base = to_base @ t
        return to_base[:3, :3].T @ np.array([0.0, 0.0, -1.0])

    def movable(self, base_link: str, tip_link: str) -> list[UrdfJoint]:
        """The joints between base and tip that move: revolute, no mimic, at least one."""
        chain = self.path_up(tip_link)
        above = {j.name for j in self.path_up(base_link)}
        if base_link != tip_link and not any(j.parent == base_link for j in chain):
            raise VatcInputError(
                "model.tip_link", f"a link below base_link {base_link!r}", tip_link
            )
        chain = [j for j in chain if j.name not in above]
        movable = [j for j in chain if j.name not in self.locked and j.type != "fixed"]
        for joint in movable:
            if joint.type not in REVOLUTE:
                raise _bad(
                    f"joint {joint.name!r}",
                    "revolute or continuous joints on the chain (lock it with model.locked to "
                    "keep it rigid)",
                    joint.type,
                    self.source,
                )
            if joint.mimic is not None:
                raise _bad(
                    f"joint {joint.name!r}",
                    "no <mimic> on the chain (lock it)",
                    "mimic",
                    self.source,
                )
        if not movable:
            raise VatcInputError(
                "model.tip_link",
                f"a link with revolute joints between it and {base_link!r}",
                tip_link,
                self.source,
            )
        return movable

    def lump(
        self, base_link: str, tip_link: str, movable: list[UrdfJoint]
    ) -> tuple[list[np.ndarray], list[np.ndarray], np.ndarray]:
        """(inertial parameters of each body, body k-1 frame → joint k, the tip's pose in the
        last body): every link lumped into the body it is rigidly attached to (a walk of the
        base's subtree)."""
        names = [j.name for j in movable]
        n = len(movable)
        lumped = [np.zeros(10) for _ in range(n)]
        offsets: list[np.ndarray] = [np.eye(4) for _ in range(n)]
        tip = np.eye(4)
        stack = [(base_link, -1, np.eye(4))]  # (link, body index, pose in that body's frame)
        while stack:
            link, body, pose = stack.pop()
            if body >= 0:
                lumped[body] += transform_params(_link_inertial(self.links[link]), pose)
            if link == tip_link:
                tip = pose
            for joint in self.children.get(link, []):
                if joint.name in names:
                    k = names.index(joint.name)
                    offsets[k] = pose @ _matrix(joint.origin)
                    stack.append((joint.child, k, np.eye(4)))
                    continue
                t = self.rigid(joint)
                if t is None:
                    raise _bad(
                        f"joint {joint.name!r}",
                        f"fixed, or locked at a value (model.locked = {{{joint.name} = ...}}): "
                        f"it is not on the chain {base_link} -> {tip_link}",
                        joint.type,
                        self.source,
                    )
                stack.append((joint.child, body, pose @ t))
        return lumped, offsets, tip
