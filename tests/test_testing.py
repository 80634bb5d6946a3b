"""posekit.testing: the assertions pass on equal input, fail with numpy.testing-style messages that name the worst
element, its error and the limit, and refuse bad input; the plugin's fixture renders a scene once per session."""

from __future__ import annotations

import re

import numpy as np
import pytest

from posekit import Pose, Trajectory
from posekit import quat as Q
from posekit.errors import PosekitError
from posekit.testing import assert_poses_close, assert_rotations_close, assert_trajectories_close

pytest_plugins = ["posekit.testing.plugin"]


def _turn(q, deg, axis=(0.0, 0.0, 1.0)):
    return Q.multiply(Q.from_axis_angle(axis, deg, degrees=True), q)


# ---------------------------------------------------------------------------------------------- rotations
def test_rotations_close_is_sign_insensitive_and_broadcasts():
    q = Q.random((3, 4), rng=1)
    assert_rotations_close(q, -q, atol_deg=1e-9)
    assert_rotations_close(np.broadcast_to(q[0, 0], (5, 4)), q[0, 0], atol_deg=1e-9)
    assert_rotations_close(_turn(q, 0.05), q, atol_deg=0.051)


def test_rotations_close_names_the_worst_element():
    q = Q.random((3, 4), rng=2)
    off = q.copy()
    off[1, 2] = _turn(q[1, 2], 0.7)
    off[2, 0] = _turn(q[2, 0], 0.3)
    with pytest.raises(AssertionError) as exc:
        assert_rotations_close(off, q, atol_deg=0.1, err_msg="frame poses")
    msg = str(exc.value)
    assert msg.splitlines()[0] == "Rotations not close to tolerance atol_deg=0.1 (angle between them, sign-insensitive)"
    assert "frame poses" in msg and "Mismatched elements: 2 / 12 (16.7%)" in msg
    assert re.search(r"Worst: index \(1, 2\): 0\.7(0000\d*)? deg > limit 0\.1 deg", msg), msg


def test_rotations_close_bad_input():
    q = Q.random(4, rng=3)
    with pytest.raises(PosekitError, match=r"actual: expected unit quaternions \[w, x, y, z\]; norm 0 at index 1"):
        assert_rotations_close(np.array([[1.0, 0, 0, 0], [0, 0, 0, 0]]), q[:2])
    with pytest.raises(PosekitError, match=r"desired: contains NaN or infinity at index 0"):
        assert_rotations_close(q[:1], np.full((1, 4), np.nan))
    with pytest.raises(PosekitError, match=r"shapes \(4, 4\) and \(3, 4\) do not broadcast"):
        assert_rotations_close(q, q[:3])
    with pytest.raises(PosekitError, match=r"atol_deg: expected a finite number >= 0, got -1"):
        assert_rotations_close(q, q, atol_deg=-1)
    with pytest.raises(PosekitError, match=r"actual: expected quaternions \[w, x, y, z\] of shape \(\.\.\., 4\)"):
        assert_rotations_close(np.eye(3), q)


# ---------------------------------------------------------------------------------------------- poses
def test_poses_close_names_the_worst_rotation_and_translation():
    rng = np.random.default_rng(4)
    p = Pose(Q.random(6, rng), rng.normal(size=(6, 3)))
    assert_poses_close(p, Pose(-p.quat, p.translation), atol_deg=1e-9, atol_m=1e-12)
    t = p.translation.copy()
    t[3] += [0.0, 0.004, 0.003]  # 5 mm
    q = p.quat.copy()
    q[1] = _turn(q[1], 0.2)
    with pytest.raises(AssertionError) as exc:
        assert_poses_close(Pose(q, t), p, atol_deg=0.1, atol_m=0.001)
    msg = str(exc.value)
    assert "Mismatched elements: 2 / 6 (33.3%)" in msg
    assert re.search(r"Worst rotation: index 1: 0\.2\d* deg > limit 0\.1 deg \(1 off\)", msg), msg
    assert re.search(r"Worst translation: index 3: 0\.005\d* m > limit 0\.001 m \(1 off\)", msg), msg
    with pytest.raises(PosekitError, match="desired: expected a posekit.Pose, got ndarray"):
        assert_poses_close(p, p.quat)


# ---------------------------------------------------------------------------------------------- trajectories
def _ref(n=12):
    rng = np.random.default_rng(5)
    names = [f"images/{i:06d}.png" for i in range(n)]
    return Trajectory(np.arange(n) / 30.0, Pose(Q.random(n, rng), rng.normal(size=(n, 3))), names=names)


def test_trajectories_close_after_alignment():
    ref = _ref()
    world = Pose(Q.from_axis_angle([1, 0, 0], 20, degrees=True), [0.5, 0.0, -1.0])
    moved = ref.replace(world_from_cam=world @ ref.world_from_cam)
    assert_trajectories_close(moved, ref, align="se3", ape_rot_deg=1e-6, ape_trans_m=1e-9)
    with pytest.raises(AssertionError, match=r"Worst translation: frame \d+ .* > limit 0\.01 m \(12 off\)"):
        assert_trajectories_close(moved, ref, ape_trans_m=0.01)
    spun = ref.replace(world_from_cam=Pose(_turn(ref.quats, 15), np.zeros((12, 3))))  # orientations only
    assert_trajectories_close(spun, ref, align="so3", ape_rot_deg=1e-6)


def test_trajectories_close_names_the_worst_frame():
    ref = _ref()
    q = ref.quats.copy()
    q[7] = _turn(q[7], 0.4)
    q[2] = _turn(q[2], 0.2)
    with pytest.raises(AssertionError) as exc:
        assert_trajectories_close(ref.replace(world_from_cam=Pose(q, ref.positions)), ref, ape_rot_deg=0.1,
                                  ape_trans_m=1e-9)
    msg = str(exc.value)
    assert "Mismatched elements: 2 / 12 (16.7%)" in msg
    assert re.search(r"Worst rotation: frame 7 \(t = 0\.233333 s, images/000007\.png\): APE 0\.4\d* deg > limit "
                     r"0\.1 deg \(2 off\)", msg), msg
    assert "Worst translation" not in msg


def test_trajectories_close_counts_missing_frames():
    ref = _ref()
    with pytest.raises(AssertionError, match=r"Matched reference frames: 6 / 12 \(50%\) < min_estimated 1"):
        assert_trajectories_close(ref[:6], ref, ape_rot_deg=0.1)
    assert_trajectories_close(ref[:6], ref, ape_rot_deg=0.1, min_estimated=0.5)
    with pytest.raises(PosekitError, match="give ape_rot_deg, ape_trans_m or both"):
        assert_trajectories_close(ref, ref)
    with pytest.raises(PosekitError, match=r"align: expected one of none, se3, sim3, so3, got 'affine'"):
        assert_trajectories_close(ref, ref, align="affine", ape_rot_deg=1)
    with pytest.raises(PosekitError, match=r"est: expected a posekit\.Trajectory, got list"):
        assert_trajectories_close([], ref, ape_rot_deg=1)


# ---------------------------------------------------------------------------------------------- the plugin
def test_posekit_scene_renders_once_per_session(posekit_scene, posekit_scene_cache):
    a = posekit_scene("charuco_default", frames=6, size=(320, 240))
    b = posekit_scene("charuco_default", frames=6, size=(320, 240))
    assert a == b and a.parent == posekit_scene_cache.root
    assert (a / "scene.json").is_file() and len(list((a / "images").glob("*.png"))) == 6
    c = posekit_scene("charuco_default", frames=7, size=(320, 240))
    assert c != a and len(list((c / "images").glob("*.png"))) == 7
