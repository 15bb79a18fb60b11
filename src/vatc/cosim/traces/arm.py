"""The arm in the traces: a planar arm as 2D line strips, a URDF arm in 3D (line strips,
joint origins, body frames) with its own meshes (rerun's URDF loader).

Forward kinematics of the 2D drawing: link i points along its absolute angle φ_i (the
model's ``link_angles``, so the description's angle convention holds), measured from the zero
axis; gravity points at ``gravity_angle`` from that axis and is drawn downwards on screen. A
URDF (spatial) arm is drawn from the model's own forward kinematics, in the URDF base frame
(z up, as gravity is −z of the root). Entity paths and colours: :mod:`.schema`.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

import numpy as np

from vatc.control import Trajectory
from vatc.cosim.traces.schema import (
    ARM,
    AXES,
    BASE,
    GHOST,
    JOINTS,
    LINKS,
    TIMELINE,
    Bounds,
    entity,
)
from vatc.model import ArmDescription, ManipulatorModel, SpatialArmDescription
from vatc.model.urdf import PACKAGE_SCHEME, resolve_package

if TYPE_CHECKING:  # rerun is imported lazily at run time (its import is slow)
    import rerun

_Description = TypeVar("_Description", ArmDescription, SpatialArmDescription)


def _described_as(model: ManipulatorModel, kind: type[_Description]) -> _Description:
    """``model.description``, checked to be a planar (``ArmDescription``) or a URDF arm."""
    d = model.description
    if not isinstance(d, kind):
        raise TypeError(f"arm {d.name!r}: a {kind.__name__} expected, got a {type(d).__name__}")
    return d


def is_spatial(model: ManipulatorModel) -> bool:
    """Whether the model is a URDF (spatial) arm, drawn in 3D."""
    return isinstance(model.description, SpatialArmDescription)


def reach(model: ManipulatorModel) -> float:
    """The arm's reach Σ l_i (m): the half-width of the animation's view."""
    d = model.description
    if isinstance(d, SpatialArmDescription):
        from vatc.model.spatial import reach as spatial_reach

        return spatial_reach(d)
    return float(sum(link.l for link in d.links))


def arm_points(model: ManipulatorModel, q: np.ndarray) -> np.ndarray:
    """Joint positions (K, n + 1, 2) of the arm at the angles q (K, n), base at the origin.

    Screen coordinates of rerun's 2D view (y points down), so that gravity points down.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    d = _described_as(model, ArmDescription)
    phi = model.link_angles(q.T)  # absolute link angles, as the dynamics use them
    gravity_angle = d.gravity_angle
    pts = np.zeros((q.shape[0], d.n + 1, 2))
    for i, link in enumerate(d.links):
        pts[:, i + 1, 0] = pts[:, i, 0] + link.l * np.sin(phi[i] - gravity_angle)
        pts[:, i + 1, 1] = pts[:, i, 1] + link.l * np.cos(phi[i] - gravity_angle)
    return pts


def view_bounds(
    model: ManipulatorModel,
    trajectory: Trajectory,
    horizon: float,
    q0: Sequence[float],
    samples: int = 401,
) -> Bounds:
    """What the 2D view shows of a planar arm: the box around the base, the initial pose q0
    and the reference poses q_d(t) over [0, horizon] (the arm stays near them when it tracks),
    with a margin of a tenth of the reach, and never less than half the reach across.

    The reach's whole disk would leave the arm small in one corner of its panel (a hanging
    arm swinging ±1 rad covers a fifth of it); an arm that leaves the box is still drawn,
    and the view can be zoomed out.
    """
    t = np.linspace(0.0, horizon, samples)
    q_ref = np.array(trajectory.function.map(samples)(t.reshape(1, -1))[0]).T
    points = arm_points(model, np.vstack([q_ref, np.atleast_2d(np.asarray(q0, dtype=float))]))
    lo, hi = points.reshape(-1, 2).min(axis=0), points.reshape(-1, 2).max(axis=0)
    length = reach(model)
    half = np.maximum((hi - lo) / 2 + 0.1 * length, 0.25 * length)
    mid = (hi + lo) / 2
    (x0, y0), (x1, y1) = mid - half, mid + half
    return (float(x0), float(x1)), (float(y0), float(y1))


def send_base(stream: rerun.RecordingStream, prefix: str, model: ManipulatorModel) -> None:
    """The arm's base (``P/arm/base``), a static point at the origin (2D or 3D)."""
    import rerun as rr

    spatial = is_spatial(model)
    base = rr.Points3D if spatial else rr.Points2D
    stream.log(
        entity(prefix, ARM, "base"),
        base([[0.0] * (3 if spatial else 2)], radii=[0.05], colors=[BASE]),
        static=True,
    )


def send_arm_strips(
    stream: rerun.RecordingStream,
    prefix: str,
    index: list,
    strips: np.ndarray,
    ghost: np.ndarray,
    archetype: type[rerun.LineStrips2D] | type[rerun.LineStrips3D],
    width: float,
) -> None:
    """The arm (``P/arm/links``) and its reference ghost (``P/arm/reference``) as line strips
    of ``archetype`` (LineStrips2D or LineStrips3D), one strip per row of ``index``."""
    for part, points, colour_ in (("links", strips, LINKS), ("reference", ghost, GHOST)):
        path = entity(prefix, ARM, part)
        stream.send_columns(path, indexes=index, columns=archetype.columns(strips=points))
        stream.log(path, archetype.from_fields(colors=[colour_], radii=[width]), static=True)


@contextlib.contextmanager
def loadable_urdf(urdf: str | Path) -> Iterator[Path]:
    """A copy of the URDF (in a temporary folder, removed after the block) whose file
    references are absolute paths, for rerun's URDF loader.

    The loader resolves ``package://NAME/...`` only through ``ROS_PACKAGE_PATH`` or
    ``AMENT_PREFIX_PATH``; vatc's own package roots (:func:`vatc.model.urdf.resolve_package`,
    the ones the model was loaded from) are given to it this way instead of through the
    process environment. A reference no root has, or a relative one, is taken relative to the
    URDF's own folder, as the loader itself does (the copy lives elsewhere).
    """
    from lxml import etree

    from vatc.outputs import temporary_folder

    source = Path(urdf)
    tree = etree.parse(str(source))
    for element in tree.getroot().iter(etree.Element):  # elements only (no comments)
        reference = element.get("filename")
        if reference:
            element.set("filename", _absolute(reference, source.parent))
    with temporary_folder("vatc-urdf-") as folder:
        copy = folder / source.name
        tree.write(str(copy), xml_declaration=True, encoding="utf-8")
        yield copy


def _absolute(reference: str, folder: Path) -> str:
    """``reference`` (a URDF's ``filename``) as an absolute path, as rerun's loader finds it."""
    if reference.startswith(PACKAGE_SCHEME):
        found = resolve_package(reference)
        return str(found if found is not None else folder / reference[len(PACKAGE_SCHEME) :])
    if "://" in reference or Path(reference).is_absolute():
        return reference
    return str(folder / reference)


def send_urdf_meshes(
    stream: rerun.RecordingStream,
    prefix: str,
    model: ManipulatorModel,
    index: list,
    q: np.ndarray,
    trees: dict,
) -> bool:
    """The URDF's own link meshes under ``P/arm/robot``, their chain joints driven by q(t).

    Through rerun's URDF loader (``rerun.urdf.UrdfTree``, rerun >= 0.28): the model's geometry
    and static transforms once, then each chain joint's transform in columns, a locked joint's
    at its value. ``package://`` meshes are found as the model's URDF was
    (:func:`loadable_urdf`). False (nothing sent) where this rerun has no URDF loader or the
    file does not load; the joint frames and line strips are drawn either way. ``trees``
    (prefix -> tree) holds the trees already logged: their geometry is not sent again.
    """
    import rerun as rr

    tree_api = getattr(getattr(rr, "urdf", None), "UrdfTree", None)
    d = _described_as(model, SpatialArmDescription)
    if tree_api is None or not d.urdf:
        return False
    try:
        tree = trees.get(prefix)
        if tree is None:
            with loadable_urdf(d.urdf) as urdf:  # the meshes are read here, once
                tree = tree_api.from_file_path(
                    urdf, entity(prefix, ARM, "robot")[1:], frame_prefix=f"{prefix or 'run'}/"
                )
            # each real stream of the recording (file, live): the loader takes no wrapper
            for one in getattr(stream, "streams", [stream]):
                tree.log_to_recording(one)
            _in_frame(stream, prefix, f"{prefix or 'run'}/{d.base_link or tree.root_link().name}")
            for name, value in d.locked:
                stream.log(
                    entity(prefix, ARM, "robot", "joints", name),
                    tree.get_joint_by_name(name).compute_transform(value, clamp=False),
                    static=True,
                )
            trees[prefix] = tree
        for k, joint in enumerate(d.joints):
            columns = tree.get_joint_by_name(joint.name).compute_transform_columns(
                q[:, k], clamp=False
            )
            stream.send_columns(
                entity(prefix, ARM, "robot", "joints", joint.name), indexes=index, columns=columns
            )
    except (RuntimeError, ValueError, OSError, AttributeError, SyntaxError) as err:
        print(f"vatc cosim: warning: no URDF meshes in the traces: {err}", file=sys.stderr)
        return False
    return True


#: the arm's own drawings of a URDF arm (forward kinematics in the base link's frame)
DRAWINGS_3D = ("base", "links", "reference", "joints", "frames")


def _in_frame(stream: rerun.RecordingStream, prefix: str, frame: str) -> None:
    """Put the 3D drawings in the URDF base link's frame (``frame``, as the loader names it).

    The loader's transforms connect named frames (``run/panda_link0``, …); the drawings
    would otherwise sit in implicit frames of their entity paths (``tf#/arm/links``) that no
    transform connects to the view's target frame: rerun would draw them but warn, one
    report per entity. rerun without ``CoordinateFrame`` has no named frames to connect.
    """
    import rerun as rr

    coordinate_frame = getattr(rr, "CoordinateFrame", None)
    if coordinate_frame is None:
        return
    for part in DRAWINGS_3D:
        stream.log(entity(prefix, ARM, part), coordinate_frame(frame), static=True)


def send_arm_3d(
    stream: rerun.RecordingStream,
    prefix: str,
    model: ManipulatorModel,
    ns: np.ndarray,
    q: np.ndarray,
    q_ref: np.ndarray,
    trees: dict | None = None,
) -> None:
    """A spatial arm in 3D along the run: links (base → joints → tip) as a line strip, the
    joint origins as points, each body frame as three axes (x red, y green, z blue), and the
    reference pose q_d as a grey ghost; in columns over the time stamps ``ns``. ``trees``
    keeps the URDF meshes logged per prefix, so that a run streamed in chunks sends them once.
    """
    import rerun as rr

    from vatc.model.spatial import forward_kinematics

    fk = forward_kinematics(_described_as(model, SpatialArmDescription)).map(len(ns))
    points, frames = (np.array(x) for x in fk(q.T))
    ghost, _ = (np.array(x) for x in fk(q_ref.T))
    n = model.n
    strips = points.reshape(3, len(ns), n + 2).transpose(1, 2, 0)  # (K, n + 2, 3)
    ghost_strips = ghost.reshape(3, len(ns), n + 2).transpose(1, 2, 0)
    rot = frames.reshape(3, len(ns), n, 3).transpose(1, 2, 0, 3)  # (K, n, 3 rows, 3 cols)
    size = 0.08 * reach(model)
    origins = strips[:, 1 : n + 1]
    width = 0.006 * reach(model)
    index = [rr.TimeColumn(TIMELINE, duration=ns)]
    send = stream.send_columns
    send_arm_strips(stream, prefix, index, strips, ghost_strips, rr.LineStrips3D, width)
    send(
        entity(prefix, ARM, "joints"),
        indexes=index,
        columns=rr.Points3D.columns(positions=origins.reshape(-1, 3)).partition([n] * len(ns)),
    )
    # body frames: n arrows per axis, from each joint origin along the columns of R_k
    vectors = (rot.transpose(0, 1, 3, 2) * size).reshape(len(ns), 3 * n, 3)  # x, y, z per body
    starts = np.repeat(origins, 3, axis=1)
    send(
        entity(prefix, ARM, "frames"),
        indexes=index,
        columns=rr.Arrows3D.columns(
            vectors=vectors.reshape(-1, 3), origins=starts.reshape(-1, 3)
        ).partition([3 * n] * len(ns)),
    )
    send_urdf_meshes(stream, prefix, model, index, q, {} if trees is None else trees)
    stream.log(
        entity(prefix, ARM, "frames"),
        rr.Arrows3D.from_fields(colors=AXES * n, radii=[0.2 * width]),
        static=True,
    )
    stream.log(
        entity(prefix, ARM, "joints"),
        rr.Points3D.from_fields(colors=[JOINTS], radii=[1.5 * width]),
        static=True,
    )
