"""posekit.Pose and posekit.Trajectory: group axioms, conversions (OpenCV, matrices), validation."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from posekit import Pose, Trajectory
from posekit import quat as Q
from posekit.errors import PosekitError


@pytest.mark.parametrize("shape", [(), (6,), (2, 3)])
def test_group_axioms(shape):
    rng = np.random.default_rng(200)
    a, b, c = (Pose(Q.random(shape, rng), rng.normal(size=shape + (3,))) for _ in range(3))
    p = rng.normal(size=shape + (3,))
    assert ((a @ b) @ c).allclose(a @ (b @ c), atol=1e-12)
    assert (a @ a.inverse()).allclose(Pose.identity(shape), atol=1e-12)
    assert (a.inverse() @ a).allclose(Pose.identity(shape), atol=1e-12)
    np.testing.assert_allclose((a @ b) @ p, a @ (b @ p), atol=1e-12)
    np.testing.assert_allclose(a.inverse() @ (a @ p), p, atol=1e-12)
    assert (a @ b).shape == shape


def test_composition_reads_right_to_left_like_matrices():
    rng = np.random.default_rng(201)
    a_from_b = Pose(Q.random((), rng), rng.normal(size=3))
    b_from_c = Pose(Q.random((), rng), rng.normal(size=3))
    np.testing.assert_allclose((a_from_b @ b_from_c).to_matrix(), a_from_b.to_matrix() @ b_from_c.to_matrix(),
                               atol=1e-14)
    p_c = rng.normal(size=3)
    np.testing.assert_allclose(a_from_b @ b_from_c @ p_c, a_from_b.to_matrix()[:3] @ np.append(b_from_c @ p_c, 1),
                               atol=1e-14)


def test_world_from_cam_translation_is_the_camera_centre():
    rng = np.random.default_rng(202)
    world_from_cam = Pose(Q.random(5, rng), rng.normal(size=(5, 3)))
    cam_from_world = world_from_cam.inverse()
    np.testing.assert_allclose(cam_from_world @ world_from_cam.translation, 0, atol=1e-14)


def test_matrix_round_trips():
    rng = np.random.default_rng(203)
    a = Pose(Q.random(50, rng), rng.normal(size=(50, 3)))
    T = a.to_matrix()
    assert T.shape == (50, 4, 4)
    np.testing.assert_array_equal(T[:, 3], np.broadcast_to([0, 0, 0, 1], (50, 4)))
    assert Pose.from_matrix(T).allclose(a, atol=1e-14)
    assert Pose.from_matrix(a.to_matrix3x4()).allclose(a, atol=1e-14)
    bad = T.copy()
    bad[7, 3, 0] = 0.5
    with pytest.raises(PosekitError, match=r"last row of a 4x4 pose"):
        Pose.from_matrix(bad)
    with pytest.raises(PosekitError, match=r"shape \(\.\.\., 3, 4\)"):
        Pose.from_matrix(np.eye(3))


def test_opencv_rvec_tvec_matches_rodrigues_and_project_points():
    rng = np.random.default_rng(204)
    cam_from_world = Pose(Q.random(20, rng), rng.normal(size=(20, 3)) + [0, 0, 5])
    rvec, tvec = cam_from_world.to_rvec_tvec()
    pts = rng.normal(size=(30, 3))
    K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])
    for i in range(20):
        R_cv, _ = cv2.Rodrigues(rvec[i])
        np.testing.assert_allclose(R_cv, cam_from_world.rotation_matrix[i], atol=1e-12)
        uv, _ = cv2.projectPoints(pts, rvec[i], tvec[i], K, None)
        p_cam = cam_from_world[i] @ pts
        uv_ours = (p_cam[:, :2] / p_cam[:, 2:]) * 500 + [320, 240]
        np.testing.assert_allclose(uv[:, 0], uv_ours, atol=1e-9)
    back = Pose.from_rvec_tvec(rvec[:, :, None], tvec[:, :, None])  # OpenCV's (3, 1) column form
    assert back.allclose(cam_from_world, atol=1e-13)


def test_indexing_iteration_stack_and_canonical():
    rng = np.random.default_rng(205)
    a = Pose(-np.abs(Q.random(4, rng)), rng.normal(size=(4, 3)))
    assert len(a) == 4 and a[1:3].shape == (2,) and a[2].shape == ()
    assert Pose.stack(list(a)).allclose(a, atol=1e-15)
    c = a.canonical()
    assert np.all(c.quat[:, 0] >= 0) and c.allclose(a, atol=1e-15)
    with pytest.raises(TypeError):
        len(a[0])
    assert "Pose(" in repr(a[0]) and "batch shape (4,)" in repr(a)


def test_pose_validation():
    with pytest.raises(PosekitError, match=r"norm 0 at index 1"):
        Pose([[1, 0, 0, 0], [0, 0, 0, 0]], np.zeros((2, 3)))
    with pytest.raises(PosekitError, match=r"translation: contains NaN"):
        Pose(Q.identity(2), [[0, 0, 0], [np.nan, 0, 0]])
    with pytest.raises(PosekitError, match="do not broadcast"):
        Pose(Q.identity(2), np.zeros((3, 3)))
    with pytest.raises(PosekitError, match="empty"):
        Pose.stack([])
    q = np.array([2.0, 0, 0, 0])
    np.testing.assert_array_equal(Pose(q).quat, [1, 0, 0, 0])  # normalised on construction


# ------------------------------------------------------------------------------------------------ Trajectory
def make_traj(n=10, seed=206):
    rng = np.random.default_rng(seed)
    return Trajectory(np.arange(n) / 30.0, Pose(Q.random(n, rng), rng.normal(size=(n, 3))))


def test_trajectory_views_and_slicing():
    tr = make_traj()
    assert len(tr) == 10
    np.testing.assert_array_equal(tr.quats, tr.world_from_cam.quat)
    np.testing.assert_array_equal(tr.positions, tr.world_from_cam.translation)
    sub = tr[2:5]
    assert len(sub) == 3 and sub.timestamps[0] == tr.timestamps[2]
    assert len(tr[3]) == 1 and len(tr[-1]) == 1 and tr[-1].timestamps[0] == tr.timestamps[-1]
    mask = np.zeros(10, bool)
    mask[[1, 4]] = True
    assert np.array_equal(tr[mask].timestamps, tr.timestamps[[1, 4]])
    assert tr.duration == pytest.approx(9 / 30)
    assert tr.cam_from_world.allclose(tr.world_from_cam.inverse(), atol=1e-15)
    back = Trajectory.from_cam_from_world(tr.timestamps, tr.cam_from_world)
    assert back.world_from_cam.allclose(tr.world_from_cam, atol=1e-14)


def test_trajectory_keeps_per_frame_data_through_slicing():
    tr = make_traj()
    cov = np.broadcast_to(np.eye(6), (10, 6, 6)) * np.arange(1, 11)[:, None, None]
    full = tr.replace(covariance=cov, names=[f"{i:06d}.png" for i in range(10)], extras={"rms": np.arange(10.0)})
    sub = full[[2, 5]]
    assert sub.names == ["000002.png", "000005.png"]
    np.testing.assert_array_equal(sub.extras["rms"], [2, 5])
    np.testing.assert_array_equal(sub.covariance[:, 0, 0], [3, 6])


def test_trajectory_unwrapped():
    tr = make_traj(50)
    u = tr.unwrapped()
    assert np.all(np.sum(u.quats[1:] * u.quats[:-1], axis=1) >= 0)
    assert u.world_from_cam.allclose(tr.world_from_cam, atol=1e-15)


def test_trajectory_validation():
    pose = Pose(Q.identity(3), np.zeros((3, 3)))
    with pytest.raises(PosekitError, match=r"duplicate time at index 2"):
        Trajectory([0.0, 1.0, 1.0], pose)
    with pytest.raises(PosekitError, match=r"decreasing time at index 1"):
        Trajectory([0.0, -1.0, 2.0], pose)
    with pytest.raises(PosekitError, match=r"timestamps: contains NaN"):
        Trajectory([0.0, np.nan, 2.0], pose)
    with pytest.raises(PosekitError, match=r"expected batch shape \(4,\)"):
        Trajectory([0.0, 1, 2, 3], pose)
    with pytest.raises(PosekitError, match=r"covariance: expected shape \(3, 6, 6\)"):
        Trajectory([0.0, 1, 2], pose, covariance=np.zeros((3, 3, 3)))
    with pytest.raises(PosekitError, match="names: expected 3 names"):
        Trajectory([0.0, 1, 2], pose, names=["a"])
    with pytest.raises(PosekitError, match=r"extras\['x'\]: expected first dimension 3"):
        Trajectory([0.0, 1, 2], pose, extras={"x": np.zeros(2)})
    with pytest.raises(PosekitError, match="expected a posekit.Pose"):
        Trajectory([0.0, 1, 2], np.zeros((3, 7)))
    with pytest.raises(PosekitError, match="unknown field"):
        make_traj().replace(speed=1)


# ---------------------------------------------------------------------------------------------- from the mutation run
def test_pose_messages_name_the_argument():
    with pytest.raises(PosekitError, match="^quat: "):
        Pose([1.0, 0, 0], [0.0, 0, 0])
    with pytest.raises(PosekitError, match=r"^quat and translation: batch shapes \(2,\) and \(3,\) do not broadcast$"):
        Pose(Q.identity(2), np.zeros((3, 3)))
    with pytest.raises(PosekitError, match="^points: "):
        Pose.identity().apply([1.0, 2.0])
    for bad in ("x", np.zeros((2, 4)), np.zeros((4, 3))):
        with pytest.raises(PosekitError, match="^T: "):
            Pose.from_matrix(bad)
    T = np.eye(4)
    T[3, 0] = 1e-6
    with pytest.raises(PosekitError, match=r"^T: last row of a 4x4 pose must be \[0, 0, 0, 1\], got e\.g\. \[1\.e-06"):
        Pose.from_matrix(T)
    T[3, 0] = 5e-9  # the last row is checked to 1e-9, absolutely
    with pytest.raises(PosekitError, match="^T: last row of a 4x4 pose must be"):
        Pose.from_matrix(T)
    with pytest.raises(PosekitError, match="^rvec: "):
        Pose.from_rvec_tvec("x", [0.0, 0, 0])
    with pytest.raises(PosekitError, match="^tvec: "):
        Pose.from_rvec_tvec([0.0, 0, 0], "x")
    with pytest.raises(PosekitError, match="^rvec: "):
        Pose.from_rvec_tvec([0.0, 0], [0.0, 0, 0])
    with pytest.raises(PosekitError, match="^tvec: "):
        Pose.from_rvec_tvec([0.0, 0, 0], [0.0, 0])
    with pytest.raises(PosekitError, match="^poses: cannot stack an empty sequence$"):
        Pose.stack([])
    with pytest.raises(TypeError, match="^len\\(\\) of an unbatched Pose$"):
        len(Pose.identity())
    with pytest.raises(IndexError, match="^Pose index must select along the batch dimensions only$"):
        Pose.identity(3)[0, 1]


def test_pose_single_matrices_columns_and_defaults():
    q = Q.from_axis_angle([0.0, 0, 1], 0.5)
    T = Pose(q, [1.0, 2, 3]).to_matrix()
    for m in (T, T[:3]):  # one 4x4 and one 3x4 matrix (ndim 2)
        p = Pose.from_matrix(m)
        assert p.shape == () and p.allclose(Pose(q, [1.0, 2, 3]), atol=1e-12)
    assert Pose(q, [1.0, 2, 3]).to_matrix3x4().shape == (3, 4)
    loose = T.copy()
    loose[:3, :3] *= 1.01  # 2 % off orthonormal: beyond the default 1e-3, within a given tolerance
    with pytest.raises(PosekitError, match="not a rotation matrix"):
        Pose.from_matrix(loose)
    assert Pose.from_matrix(loose, orthonormal_tol=0.05).allclose(Pose(q, [1.0, 2, 3]), atol=1e-12)
    col = Pose.from_rvec_tvec(np.array([[0.0], [0.0], [0.5]]), np.array([[1.0], [2.0], [3.0]]))  # OpenCV's (3, 1)
    assert col.shape == () and col.allclose(Pose(q, [1.0, 2, 3]), atol=1e-12)
    both = Pose.from_rvec_tvec(np.zeros((2, 3, 1)), np.ones((2, 3, 1)))
    assert both.shape == (2,)
    np.testing.assert_array_equal(both.translation, np.ones((2, 3)))
    assert Pose.identity(3).shape == (3,) and Pose.identity().shape == ()
    np.testing.assert_array_equal(Pose.identity(2).quat, [[1.0, 0, 0, 0]] * 2)
    np.testing.assert_array_equal(Pose.identity(2).translation, np.zeros((2, 3)))
    np.testing.assert_array_equal(Pose(None, [1.0, 2, 3]).quat, [1.0, 0, 0, 0])
    f32 = Pose(Q.identity(2).astype(np.float32), np.zeros((2, 3), np.float32))
    assert f32.quat.dtype == f32.translation.dtype == f32.to_matrix().dtype == np.float32
    assert Pose(Q.identity().astype(np.float32), np.zeros(3)).quat.dtype == np.float64  # the wider of the two
    assert Pose(Q.identity(), np.zeros(3, np.float32)).translation.dtype == np.float64
    a, b = Pose.identity(3), Pose(Q.from_axis_angle([1.0, 0, 0], [0.1, 0.2, 0.3]), np.ones((3, 3)))
    s = Pose.stack([a, b], axis=1)
    assert s.shape == (3, 2)
    np.testing.assert_array_equal(s.translation[:, 1], np.ones((3, 3)))
    np.testing.assert_array_equal(s.quat[:, 1], b.quat)


def test_allclose_tolerances_and_repr():
    p = Pose(Q.identity(), [1.0, 2.0, 3.0])
    assert p.allclose(Pose(Q.identity(), [1.0, 2.0, 3.0 + 5e-10]))
    assert not p.allclose(Pose(Q.identity(), [1.0, 2.0, 3.0 + 2e-9]))  # absolute: 2e-9 > 1e-9 whatever the size
    assert not p.allclose(Pose(Q.identity(), [1.0, 2.0, 3.5]), atol=0.4)
    assert not p.allclose(Pose(Q.from_axis_angle([0, 0, 1.0], 0.5), [1.0, 2.0, 3.0]), atol=0.4)  # rotation off only
    assert p.allclose(Pose(Q.from_axis_angle([0, 0, 1.0], 0.25), [1.0, 2.0, 3.0]), atol=0.25)  # <= atol
    assert repr(Pose(Q.identity(), [1.0, 2.0, 3.1234567])) == \
        "Pose(quat_wxyz=[1., 0., 0., 0.], translation=[1.      , 2.      , 3.123457])"
    turned = repr(Pose(Q.from_axis_angle([0, 0, 1.0], 1.0), np.zeros(3)))
    assert turned.startswith("Pose(quat_wxyz=[0.877583, 0.      ,")
    assert repr(Pose.identity(3)) == "Pose(batch shape (3,), dtype float64)"


def test_concatenate_and_the_pycolmap_kornia_edges():
    import pycolmap
    import torch

    from posekit.pose import concatenate

    a = Pose(Q.from_axis_angle([0, 0, 1.0], [0.1, 0.2]), [[1.0, 0, 0], [2.0, 0, 0]])
    b = Pose(Q.from_axis_angle([1.0, 0, 0], [0.3]), [[0.0, 5, 0]])
    c = concatenate([a, b])
    assert c.shape == (3,)
    np.testing.assert_array_equal(c.quat, np.concatenate([a.quat, b.quat]))
    np.testing.assert_array_equal(c.translation, [[1.0, 0, 0], [2.0, 0, 0], [0.0, 5, 0]])
    grid = concatenate([Pose.identity((2, 1)), Pose(Q.identity((2, 2)), np.ones((2, 2, 3)))], axis=1)
    assert grid.shape == (2, 3)
    np.testing.assert_array_equal(grid.translation[:, 1:], np.ones((2, 2, 3)))
    # one pose to pycolmap: pycolmap's own matrix of the Rigid3d is ours (an independent conversion)
    one = Pose(Q.from_axis_angle([1.0, 2, 3], 0.7), [0.5, -1.0, 2.0])
    rigid = one.to_pycolmap()
    np.testing.assert_allclose(np.asarray(rigid.matrix()), one.to_matrix3x4(), atol=1e-12)
    assert Pose.from_pycolmap(rigid).allclose(one, atol=1e-12)
    with pytest.raises(PosekitError, match=r"^to_pycolmap: needs a pose or a 1-D batch, got batch shape \(2, 1\)$"):
        Pose.identity((2, 1)).to_pycolmap()
    with pytest.raises(PosekitError, match=r"^rigid\[1\]: expected pycolmap.Rigid3d or Rotation3d, got str$"):
        Pose.from_pycolmap([pycolmap.Rigid3d(), "x"])
    with pytest.raises(PosekitError, match="^se3: expected kornia Se3 or a torch tensor, got str$"):
        Pose.from_kornia("x")
    se3 = Pose(one.quat.astype(np.float32), one.translation.astype(np.float32)).to_kornia()
    assert se3.so3.q.data.dtype == torch.float64 and se3.t.dtype == torch.float64
