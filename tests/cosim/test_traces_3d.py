"""The 3D drawing of a URDF arm: forward kinematics against Pinocchio, rows in a real .rrd."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vatc.cosim import traces
from vatc.model import model_of
from vatc.model.spatial import SpatialArmDescription, forward_kinematics
from vatc.model.urdf import resolve_urdf

pin = pytest.importorskip("pinocchio")

UR5 = {
    "urdf": "package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf",
    "base_link": "base_link",
    "tip_link": "tool0",
    "unknown": ["m6"],
}


@pytest.fixture(scope="module")
def ur5():
    return SpatialArmDescription.from_mapping(UR5)


def test_forward_kinematics_matches_pinocchio(ur5):
    """Joint origins, body frames and the tip (tool0) in the base frame, as Pinocchio has them."""
    pm = pin.buildModelFromUrdf(str(resolve_urdf(UR5["urdf"])))
    pd = pm.createData()
    fk = forward_kinematics(ur5)
    rng = np.random.default_rng(3)
    for _ in range(10):
        q = rng.uniform(-np.pi, np.pi, ur5.n)
        pin.framesForwardKinematics(pm, pd, q)
        base = pd.oMf[pm.getFrameId("base_link")]
        points, frames = (np.array(x) for x in fk(q))
        for k in range(1, ur5.n + 1):
            pose = base.actInv(pd.oMi[k])
            np.testing.assert_allclose(points[:, k], pose.translation, atol=1e-12)
            np.testing.assert_allclose(frames[:, 3 * (k - 1) : 3 * k], pose.rotation, atol=1e-12)
        tip = base.actInv(pd.oMf[pm.getFrameId("tool0")])
        np.testing.assert_allclose(points[:, -1], tip.translation, atol=1e-12)
        np.testing.assert_allclose(points[:, 0], 0.0)


def test_arm_3d_in_rrd(ur5, tmp_path, rrd_rows):
    """One row per sample for links, ghost, joints and frames; the blueprint shows 3D."""
    model = model_of(ur5)
    t = np.linspace(0.0, 1.0, 11)
    q = np.outer(t, np.ones(ur5.n))
    rrd = tmp_path / "arm.rrd"
    trees: dict = {}
    with traces.Recording(rrd=rrd) as rec:
        # in two chunks, as a live run sends them: the meshes go once
        for part in (slice(0, 6), slice(6, None)):
            ns = traces.sim_time_ns(t[part])
            traces.send_arm_3d(rec.stream, "", model, ns, q[part], 0.5 * q[part], trees)
    rows = rrd_rows(rrd)
    for part in ("links", "reference", "joints", "frames"):
        assert rows[f"/arm/{part}"] == len(t)
    # the URDF's meshes through rerun's loader, each chain joint driven along the run
    import rerun as rr

    if hasattr(getattr(rr, "urdf", None), "UrdfTree"):
        for joint in ur5.joints:
            assert rows[f"/arm/robot/joints/{joint.name}"] == len(t)
        assert list(trees) == [""]
        from rerun.chunk import RrdReader

        meshes = [c for c in RrdReader(rrd).stream() if "visual_geometries" in c.entity_path]
        assert len({c.entity_path for c in meshes}) == 7  # base_link + the six moving links
        assert len(meshes) == 3 * 7  # logged once, not once per chunk
        # issue 22: the drawings live in the loader's frame of the base link, which its
        # transforms connect to every link (else rerun warns: no transform path to the
        # view's target frame, one report per entity)
        frames, parents = {}, set()
        for c in RrdReader(rrd).stream():
            batch = c.to_record_batch()
            if c.entity_path.startswith("/arm/") and "CoordinateFrame:frame" in batch.schema.names:
                frames[c.entity_path] = batch.column("CoordinateFrame:frame").to_pylist()
            if "Transform3D:parent_frame" in batch.schema.names:
                parents |= {f[0] for f in batch.column("Transform3D:parent_frame").to_pylist()}
        drawings = {f"/arm/{part}" for part in ("base", "links", "reference", "joints", "frames")}
        assert {k: v for k, v in frames.items() if k in drawings} == {
            path: [["run/base_link"]] for path in drawings
        }
        assert "run/base_link" in parents
    assert traces.is_spatial(model)
    assert 0.9 < traces.reach(model) < 1.5  # UR5: about 1 m from the base to tool0
    arm, _, _ = traces.run_views("", ur5.n, traces.reach(model), spatial=True)
    assert type(arm).__name__ == "Spatial3DView"
    assert type(traces.run_views("", 2, 2.0)[0]).__name__ == "Spatial2DView"


def test_rerun_joint_transforms_match_the_model(ur5):
    """rerun's URDF joints at q_k: the model's origin · Rot(a_k, q_k) (UR5: no fixed joints
    between chain joints, so each ChainJoint.origin is the URDF joint origin itself)."""
    import rerun as rr

    tree_api = getattr(getattr(rr, "urdf", None), "UrdfTree", None)
    if tree_api is None:
        pytest.skip("this rerun has no URDF loader")
    from vatc.model.urdf import _rotation

    tree = tree_api.from_file_path(ur5.urdf)
    for k, joint in enumerate(ur5.joints):
        value = 0.3 + 0.4 * k
        tf = tree.get_joint_by_name(joint.name).compute_transform(value, clamp=False)
        x, y, z, w = np.array(tf.quaternion.as_arrow_array().to_pylist()[0])
        rot = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
            ]
        )
        origin = np.array(joint.origin)
        expected = origin[:3, :3] @ _rotation(np.array(joint.axis), value)
        np.testing.assert_allclose(rot, expected, atol=1e-6)
        translation = np.array(tf.translation.as_arrow_array().to_pylist()[0])
        np.testing.assert_allclose(translation, origin[:3, 3], atol=1e-9)


def test_urdf_meshes_without_changing_the_environment(ur5, tmp_path, monkeypatch):
    """rerun's loader finds the package:// meshes with no AMENT_PREFIX_PATH set, and the
    process environment is read-only meanwhile: the paths go in a copy of the URDF."""
    import os
    import types

    import rerun as rr

    if not hasattr(getattr(rr, "urdf", None), "UrdfTree"):
        pytest.skip("this rerun has no URDF loader")
    from rerun.chunk import RrdReader

    from vatc.cosim.traces.arm import loadable_urdf

    for name in ("AMENT_PREFIX_PATH", "ROS_PACKAGE_PATH"):
        monkeypatch.delenv(name, raising=False)
    with loadable_urdf(ur5.urdf) as copy:
        text = copy.read_text(encoding="utf-8")
        folder = copy.parent
    assert not folder.exists()  # removed after the block
    meshes = [ln.split('filename="', 1)[1].split('"', 1)[0] for ln in text.splitlines()
              if 'filename="' in ln and "<mesh" in ln]  # fmt: skip
    assert len(meshes) == 14 and all(Path(m).is_absolute() and Path(m).is_file() for m in meshes)
    model = model_of(ur5)
    rrd = tmp_path / "arm.rrd"
    monkeypatch.setattr(os, "environ", types.MappingProxyType(dict(os.environ)))  # no writes
    q = np.zeros((3, ur5.n))
    with traces.Recording(rrd=rrd) as rec:
        traces.send_arm_3d(rec.stream, "", model, traces.sim_time_ns([0.0, 0.1, 0.2]), q, q, {})
    monkeypatch.undo()
    assert "AMENT_PREFIX_PATH" not in os.environ
    meshes_sent = {
        c.entity_path
        for c in RrdReader(rrd).stream()
        if "visual_geometries" in c.entity_path
        and "Asset3D:blob" in c.to_record_batch().schema.names
    }
    assert len(meshes_sent) == 7  # base_link and the six moving links: the mesh files read
