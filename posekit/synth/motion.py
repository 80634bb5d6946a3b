"""Camera motions of a scene spec: ``orbit``, ``path`` and ``tum``, each with optional handheld shake.

Every motion gives ``world_from_cam`` poses (OpenCV camera: x right, y down, z forward) at the frame times.

* Times: ``t_i = max(start_time + i / fps + jitter_i, start_time)`` with
  ``jitter_i ~ U(−timestamp_jitter, +timestamp_jitter)``;
  the pose is evaluated at ``t_i`` itself (the timestamp is the true capture time). Schedules (see
  :func:`posekit.synth.spec.schedule`) run over normalised time ``s = (t − start_time) / ((frames − 1) / fps)``.
* ``orbit`` (around a target): camera centre ``center + d·(sin τ cos α, sin τ sin α, −cos τ)`` for distance ``d``,
  tilt ``τ`` (from the target's −z axis, i.e. from straight in front of a ChArUco board) and azimuth ``α``; it looks
  at ``center + look_offset`` with the image y axis along world +y (the board's "down"), then rolls by ``roll_deg``
  about its optical axis.
* ``path``: camera centre ``position = (x, y, z)`` schedules and orientation
  ``R_world_from_cam = R_y(yaw) · R_x(pitch) · R_z(roll)`` (world y is down, so yaw turns about the vertical).
* ``tum``: the ``world_from_cam`` poses and timestamps of a TUM file (relative to the spec file).
* ``shake``: smooth pseudo-random motion added on top, ``R ← R · exp(δθ(t))`` (camera frame) and
  ``c ← c + δc(t)``; each axis is a sum of three sinusoids with frequencies drawn in
  ``[0.5, 1.5] · frequency_hz``, scaled so that the RMS of ``|δθ|`` is ``rotation_deg`` and of ``|δc|`` is
  ``translation_m``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .. import quat as Q
from ..errors import PosekitError
from ..pose import Pose
from ..trajectory import Trajectory

__all__ = ["motion_trajectory", "evaluate_schedule", "look_at"]


def evaluate_schedule(sched: dict[str, float], s: np.ndarray) -> np.ndarray:
    """``start + (end − start)·s + amplitude·sin(2π·cycles·s + phase)`` at normalised times ``s``."""
    s = np.asarray(s, dtype=np.float64)
    phase = np.deg2rad(sched["phase_deg"])
    return (
        sched["start"]
        + (sched["end"] - sched["start"]) * s
        + sched["amplitude"] * np.sin(2 * np.pi * sched["cycles"] * s + phase)
    )


def look_at(centres: np.ndarray, points: np.ndarray, down: Any = (0.0, 1.0, 0.0)) -> np.ndarray:
    """``world_from_cam`` rotation matrices ``(N, 3, 3)`` of cameras at ``centres`` looking at ``points``.

    Columns are the camera axes in the world: ``z = (p − c)/|p − c|``, ``x = down × z`` normalised, ``y = z × x``.
    """
    z = np.asarray(points, float) - np.asarray(centres, float)
    nz = np.linalg.norm(z, axis=-1, keepdims=True)
    if (nz <= 1e-12).any():
        raise PosekitError("motion: camera centre coincides with its look-at point")
    z = z / nz
    x = np.cross(np.broadcast_to(np.asarray(down, float), z.shape), z)
    nx = np.linalg.norm(x, axis=-1, keepdims=True)
    if (nx <= 1e-9).any():
        raise PosekitError("motion: viewing direction is parallel to the world 'down' axis (look-at undefined)")
    x = x / nx
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=-1)


def _timestamps(motion: dict[str, Any], seed: int) -> tuple[np.ndarray, np.ndarray]:
    n = int(motion["frames"])
    fps = float(motion["fps"])
    i = np.arange(n, dtype=np.float64)
    jitter = float(motion.get("timestamp_jitter", 0.0))
    dt = np.zeros(n)
    if jitter > 0:
        dt = np.random.default_rng([seed, 101]).uniform(-jitter, jitter, n)
    t = np.maximum(motion["start_time"] + i / fps + dt, motion["start_time"])  # no frame before start_time
    span = (n - 1) / fps if n > 1 else 1.0
    return t, (t - motion["start_time"]) / span


def _shake(shake: dict[str, float], t: np.ndarray, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng([seed, 202])
    out = []
    for rms in (np.deg2rad(shake["rotation_deg"]), shake["translation_m"]):
        freq = shake["frequency_hz"] * rng.uniform(0.5, 1.5, (3, 3))
        phase = rng.uniform(0, 2 * np.pi, (3, 3))
        amp = rng.uniform(0.5, 1.0, (3, 3))
        # per-axis RMS of a sum of sinusoids is sqrt(sum(a²)/2); make the vector RMS equal rms
        amp *= (rms / np.sqrt(3.0)) / np.sqrt((amp**2).sum(axis=1, keepdims=True) / 2)
        wave = (amp[None] * np.sin(2 * np.pi * freq[None] * t[:, None, None] + phase[None])).sum(-1)
        out.append(wave)
    return out[0], out[1]


def motion_trajectory(motion: dict[str, Any], seed: int) -> Trajectory:
    """Ground-truth ``world_from_cam`` trajectory of a validated ``motion`` dict (see the module docstring)."""
    kind = motion["type"]
    if kind == "tum":
        from ..io.tum import read_tum

        traj = read_tum(motion["_path"])[: int(motion["frames"])]
        t = traj.timestamps
        R = Q.to_matrix(traj.quats)
        c = traj.positions.copy()
    else:
        t, s = _timestamps(motion, seed)
        if kind == "orbit":
            d = evaluate_schedule(motion["distance"], s)
            if (d <= 0).any():
                raise PosekitError("motion.distance: evaluates to a non-positive distance")
            tau = np.deg2rad(evaluate_schedule(motion["tilt_deg"], s))
            az = np.deg2rad(evaluate_schedule(motion["azimuth_deg"], s))
            centre = np.asarray(motion["center"], float)
            c = centre + d[:, None] * np.stack(
                [np.sin(tau) * np.cos(az), np.sin(tau) * np.sin(az), -np.cos(tau)], axis=-1
            )
            off = np.stack([evaluate_schedule(motion["look_offset"][k], s) for k in "xyz"], axis=-1)
            R = look_at(c, centre + off)
            roll = np.deg2rad(evaluate_schedule(motion["roll_deg"], s))
            R = R @ Q.to_matrix(Q.from_axis_angle([0.0, 0.0, 1.0], roll))
        else:
            c = np.stack([evaluate_schedule(motion["position"][k], s) for k in "xyz"], axis=-1)
            yaw = np.deg2rad(evaluate_schedule(motion["yaw_deg"], s))
            pitch = np.deg2rad(evaluate_schedule(motion["pitch_deg"], s))
            roll = np.deg2rad(evaluate_schedule(motion["roll_deg"], s))
            q = Q.multiply(
                Q.from_axis_angle([0.0, 1.0, 0.0], yaw),
                Q.multiply(Q.from_axis_angle([1.0, 0.0, 0.0], pitch), Q.from_axis_angle([0.0, 0.0, 1.0], roll)),
            )
            R = Q.to_matrix(q)
    q = Q.from_matrix(R)
    shake = motion.get("shake", {})
    if shake and (shake["rotation_deg"] > 0 or shake["translation_m"] > 0):
        dtheta, dc = _shake(shake, t, seed)
        q = Q.multiply(q, Q.from_rotvec(dtheta))
        c = c + dc
    # (posekit.quat.unwrap drops a lone quaternion, so a 1-frame motion skips it)
    return Trajectory(t, Pose(Q.unwrap(q) if len(q) > 1 else q, c))
