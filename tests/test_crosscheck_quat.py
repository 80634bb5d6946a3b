"""posekit.quat and posekit.Pose against pycolmap (Rotation3d, Rigid3d) and kornia (float64).

10,000 random rotations plus adversarial ones (identity, exactly 180 degrees about each axis and random axes,
1e-8 and 1e-12 rad), each with both signs. pycolmap agrees to 1e-12 up to the sign of q. kornia's conversions
are compared with ``eps=0`` where they take one; remaining gaps are stated beside each assertion.
"""

from __future__ import annotations

import numpy as np
import pycolmap
import pytest
import torch
from kornia.geometry import conversions as KC
from kornia.geometry.quaternion import Quaternion

from posekit import Pose
from posekit import quat as Q


def rotations(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    axes = np.concatenate([np.eye(3), rng.normal(size=(30, 3))])
    adv = [Q.identity((1,))]
    for ang in [np.pi, 1e-8, 1e-12]:
        adv.append(Q.from_axis_angle(axes, np.full(len(axes), ang)))
    q = np.concatenate([Q.random(10000, rng)] + adv)
    return np.concatenate([q, -q])


def up_to_sign(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.minimum(np.abs(a - b).max(axis=-1), np.abs(a + b).max(axis=-1))


@pytest.fixture(scope="module")
def q():
    return rotations(100)


@pytest.fixture(scope="module")
def colmap_rots(q):
    return [pycolmap.Rotation3d(x) for x in Q.to_xyzw(q)]


def test_pycolmap_matrix(q, colmap_rots):
    R = np.stack([r.matrix() for r in colmap_rots])
    assert np.abs(Q.to_matrix(q) - R).max() < 1e-12
    # orthonormal to 1e-12
    eye = np.einsum("nji,njk->nik", Q.to_matrix(q), Q.to_matrix(q))
    assert np.abs(eye - np.eye(3)).max() < 1e-12


def test_pycolmap_from_matrix(q, colmap_rots):
    R = Q.to_matrix(q)
    theirs = Q.from_xyzw(np.stack([pycolmap.Rotation3d(m).quat for m in R]))
    assert up_to_sign(Q.from_matrix(R), theirs).max() < 1e-12
    assert up_to_sign(Q.from_matrix(R), q).max() < 1e-12


def test_pycolmap_multiply_inverse_rotate_angle(q, colmap_rots):
    rng = np.random.default_rng(101)
    perm = rng.permutation(len(q))
    ours = Q.multiply(q, q[perm])
    theirs = Q.from_xyzw(np.stack([(colmap_rots[i] * colmap_rots[j]).quat for i, j in enumerate(perm)]))
    assert up_to_sign(ours, theirs).max() < 1e-12
    inv = Q.from_xyzw(np.stack([r.inverse().quat for r in colmap_rots]))
    assert up_to_sign(Q.inverse(q), inv).max() < 1e-12
    v = rng.normal(size=(len(q), 3))
    theirs_v = np.stack([r * x for r, x in zip(colmap_rots, v)])
    assert np.abs(Q.rotate(q, v) - theirs_v).max() < 1e-12
    ang = np.array([r.angle() for r in colmap_rots])
    assert np.abs(Q.angle(q) - ang).max() < 1e-12
    ang_to = np.array([colmap_rots[i].angle_to(colmap_rots[j]) for i, j in enumerate(perm)])
    assert np.abs(Q.angle_between(q, q[perm]) - ang_to).max() < 1e-12


def test_pycolmap_rigid3d_round_trip_compose_and_apply():
    rng = np.random.default_rng(102)
    n = 2000
    a = Pose(Q.random(n, rng), rng.normal(size=(n, 3)))
    b = Pose(Q.random(n, rng), rng.normal(size=(n, 3)))
    ra, rb = a.to_pycolmap(), b.to_pycolmap()
    assert Pose.from_pycolmap(ra).allclose(a, atol=1e-15)
    ab = Pose.from_pycolmap([x * y for x, y in zip(ra, rb)])
    assert (a @ b).allclose(ab, atol=1e-12)
    inv = Pose.from_pycolmap([x.inverse() for x in ra])
    assert a.inverse().allclose(inv, atol=1e-12)
    p = rng.normal(size=(n, 3))
    theirs = np.stack([x * y for x, y in zip(ra, p)])
    assert np.abs(a @ p - theirs).max() < 1e-12
    mats = np.stack([x.matrix() for x in ra])
    assert np.abs(a.to_matrix3x4() - mats).max() < 1e-12
    # a single Rotation3d (no translation)
    single = Pose.from_pycolmap(pycolmap.Rotation3d(Q.to_xyzw(a.quat[0])))
    assert single.shape == () and np.all(single.translation == 0)


def test_kornia_rotation_matrix_conversions(q):
    tq = torch.from_numpy(q.copy())
    R_k = KC.quaternion_to_rotation_matrix(tq).numpy()
    assert np.abs(Q.to_matrix(q) - R_k).max() < 1e-12
    R = Q.to_matrix(q)
    q_k = KC.rotation_matrix_to_quaternion(torch.from_numpy(R), eps=0.0).numpy()
    # kornia's branch selection is not Shepperd's largest-diagonal rule; on these inputs it still reaches 1e-12
    # except where it divides by a tiny diagonal term: compare where kornia's own output is unit to 1e-9.
    unit = np.abs(np.linalg.norm(q_k, axis=1) - 1) < 1e-9
    assert unit.mean() > 0.99
    assert up_to_sign(Q.from_matrix(R)[unit], q_k[unit]).max() < 1e-10


def test_kornia_axis_angle_and_log_exp(q):
    c = Q.canonical(q)
    tq = torch.from_numpy(c.copy())
    rv_k = KC.quaternion_to_axis_angle(tq).numpy()
    rv = Q.to_rotvec(c)
    assert np.abs(rv - rv_k).max() < 1e-12
    back_k = KC.axis_angle_to_quaternion(torch.from_numpy(rv.copy())).numpy()
    assert up_to_sign(Q.from_rotvec(rv), back_k).max() < 1e-12
    # kornia's log/exp work on the vector part only: log(q) = theta/2 * axis
    log_k = KC.quaternion_exp_to_log(tq, eps=0.0).numpy()
    ok = np.linalg.norm(c[:, 1:], axis=1) > 0  # kornia divides by |v| (eps=0): identity gives NaN there
    assert np.abs(Q.log(c)[ok, 1:] - log_k[ok]).max() < 1e-12
    exp_k = KC.quaternion_log_to_exp(torch.from_numpy(Q.log(c)[:, 1:].copy()), eps=0.0).numpy()
    assert up_to_sign(Q.exp(Q.log(c))[ok], exp_k[ok]).max() < 1e-12


def test_kornia_quaternion_class(q):
    rng = np.random.default_rng(103)
    perm = rng.permutation(len(q))
    ka, kb = Quaternion(torch.from_numpy(q.copy())), Quaternion(torch.from_numpy(q[perm].copy()))
    assert np.abs(Q.multiply(q, q[perm]) - (ka * kb).data.numpy()).max() < 1e-12
    assert np.abs(Q.conjugate(q) - ka.conj().data.numpy()).max() < 1e-15
    assert np.abs(Q.inverse(q) - ka.inv().data.numpy()).max() < 1e-12
    assert np.abs(Q.to_matrix(q) - ka.matrix().numpy()).max() < 1e-12


def test_kornia_se3_round_trip():
    rng = np.random.default_rng(104)
    a = Pose(Q.random(100, rng), rng.normal(size=(100, 3)))
    se3 = a.to_kornia()
    assert se3.so3.q.data.dtype == torch.float64
    assert Pose.from_kornia(se3).allclose(a, atol=1e-15)
    T = se3.matrix().detach().numpy()
    assert np.abs(T - a.to_matrix()).max() < 1e-12
    p = rng.normal(size=(100, 3))
    assert np.abs((se3 * torch.from_numpy(p)).detach().numpy() - a @ p).max() < 1e-12
    assert Pose.from_kornia(torch.from_numpy(a.to_matrix())).allclose(a, atol=1e-12)
