"""Estimators of posekit's golden suites (``synthetic_data/golden/*.json``) that are not posekit's own.

``plain_opencv``: OpenCV's plain ChArUco pipeline (default ``CharucoDetector`` + SQPnP + ``solvePnPRefineLM``,
:func:`posekit.estimate.charuco.plain_opencv_pose`), the reference posekit's ChArUco estimator must beat.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from posekit import Trajectory


def plain_opencv(scene_dir: Path) -> Trajectory:
    """``world_from_cam`` Trajectory (with image names) of the frames where the plain pipeline finds a pose."""
    from posekit import Pose, Trajectory
    from posekit.estimate import read_image
    from posekit.estimate.charuco import plain_opencv_pose
    from posekit.synth import read_scene
    from posekit.synth.targets import make_board

    scene = read_scene(scene_dir)
    board = make_board(scene.target)
    stamps, names, rvecs, tvecs = [], [], [], []
    for i, frame in enumerate(scene.frames):
        found = plain_opencv_pose(read_image(scene, i), board, scene.camera.K, scene.camera.dist)
        if found is not None:
            stamps.append(frame.timestamp)
            names.append(frame.file)
            rvecs.append(np.ravel(found[0]))
            tvecs.append(np.ravel(found[1]))
    cam_from_world = Pose.from_rvec_tvec(np.array(rvecs), np.array(tvecs))
    return Trajectory(stamps, cam_from_world.inverse(), names=names)
