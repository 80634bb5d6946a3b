"""The assertions of :mod:`posekit.testing` (see there).

Assertions for tests of pose estimators, in the manner of ``numpy.testing``.

* :func:`assert_rotations_close`: quaternions ``[w, x, y, z]`` (sign-insensitive: ``q`` and ``−q`` are equal);
* :func:`assert_poses_close`: :class:`~posekit.pose.Pose` batches (rotation angle and translation distance);
* :func:`assert_trajectories_close`: an estimated :class:`~posekit.trajectory.Trajectory` against a reference
  after association and alignment (posekit's APE, :mod:`posekit.evaluate`).

Each raises :class:`AssertionError` whose message names the worst element (index, or frame timestamp and name),
its error and the limit, and how many elements are off; bad input (a zero quaternion, mismatched shapes) raises
:class:`~posekit.errors.PosekitError`. The pytest plugin (``posekit_scene`` fixture) is
:mod:`posekit.testing.plugin`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .. import quat as Q
from .._checks import as_quat
from ..errors import PosekitError
from ..pose import Pose
from ..trajectory import Trajectory, as_trajectory

__all__ = ["assert_rotations_close", "assert_poses_close", "assert_trajectories_close"]


def _tolerance(x: Any, name: str) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise PosekitError(f"{name}: expected a number, got {x!r}") from None
    if not np.isfinite(v) or v < 0:
        raise PosekitError(f"{name}: expected a finite number >= 0, got {x!r}")
    return v


def _where(shape: tuple[int, ...], flat: int) -> str:
    if not shape:
        return "the only element"
    idx = np.unravel_index(flat, shape)
    return f"index {tuple(int(i) for i in idx) if len(idx) > 1 else int(idx[0])}"


def _mismatch_line(bad: np.ndarray) -> str:
    n, k = int(bad.size), int(np.count_nonzero(bad))
    return f"Mismatched elements: {k} / {n} ({100.0 * k / max(n, 1):.3g}%)"


def _quats(x: Any, name: str) -> np.ndarray:
    if isinstance(x, Pose):
        x = x.quat
    q = as_quat(x, name, finite=True)
    n = np.linalg.norm(q, axis=-1)
    bad = np.flatnonzero(~(np.abs(n - 1.0) <= 1e-6).ravel())
    if bad.size:
        i = int(bad[0])
        raise PosekitError(f"{name}: expected unit quaternions [w, x, y, z]; norm {n.ravel()[i]:.6g} at "
                           f"{_where(n.shape, i)}")
    return q


def _broadcast(a: np.ndarray, b: np.ndarray, core: int, what: str) -> tuple[int, ...]:
    try:
        return np.broadcast_shapes(a.shape[: a.ndim - core], b.shape[: b.ndim - core])
    except ValueError:
        raise PosekitError(f"{what}: shapes {a.shape} and {b.shape} do not broadcast") from None


def assert_rotations_close(actual: Any, desired: Any, atol_deg: float = 1e-6, err_msg: str = "") -> None:
    """Assert that two batches of rotations are within ``atol_deg`` degrees of each other.

    Args:
        actual, desired: unit quaternions ``[w, x, y, z]`` of shapes ``(..., 4)`` that broadcast (or
            :class:`~posekit.pose.Pose` batches: their rotations). ``q`` and ``−q`` are the same rotation.
        atol_deg: largest accepted angle between them, degrees (``angle(actual* ⊗ desired)``).
        err_msg: prepended to the failure message.

    Raises:
        AssertionError: naming the worst element's index, its angle and the limit, and the mismatch count.
        PosekitError: for non-unit, non-finite or mis-shaped input.
    """
    tol = _tolerance(atol_deg, "atol_deg")
    a, d = _quats(actual, "actual"), _quats(desired, "desired")
    shape = _broadcast(a, d, 1, "assert_rotations_close")
    ang = np.broadcast_to(np.degrees(Q.angle_between(a, d)), shape)
    bad = ~(ang <= tol)
    if not bad.any():
        return
    worst = int(np.argmax(np.where(np.isnan(ang), np.inf, ang).ravel()))
    aq = np.broadcast_to(a, shape + (4,)).reshape(-1, 4)[worst]
    dq = np.broadcast_to(d, shape + (4,)).reshape(-1, 4)[worst]
    lines = [f"Rotations not close to tolerance atol_deg={tol:g} (angle between them, sign-insensitive)"]
    if err_msg:
        lines.append(err_msg)
    lines += [_mismatch_line(bad),
              f"Worst: {_where(shape, worst)}: {ang.ravel()[worst]:.6g} deg > limit {tol:g} deg",
              f" actual [w, x, y, z]: {np.array2string(aq, precision=8)}",
              f" desired [w, x, y, z]: {np.array2string(dq, precision=8)}"]
    raise AssertionError("\n".join(lines))


def assert_poses_close(actual: Pose, desired: Pose, atol_deg: float = 1e-6, atol_m: float = 1e-9,
                       err_msg: str = "") -> None:
    """Assert that two :class:`~posekit.pose.Pose` batches (shapes that broadcast) agree: rotation angle within
    ``atol_deg`` degrees and translation distance ``‖t_actual − t_desired‖`` within ``atol_m`` (the translation's
    unit, metres in posekit). Both must be in the same direction (e.g. both ``world_from_cam``).

    Raises:
        AssertionError: naming the worst element of each part that fails (index, error, limit) and the count of
            elements off in either part.
    """
    for name, p in (("actual", actual), ("desired", desired)):
        if not isinstance(p, Pose):
            raise PosekitError(f"{name}: expected a posekit.Pose, got {type(p).__name__}")
    tol_r, tol_t = _tolerance(atol_deg, "atol_deg"), _tolerance(atol_m, "atol_m")
    a, d = _quats(actual.quat, "actual"), _quats(desired.quat, "desired")
    shape = _broadcast(a, d, 1, "assert_poses_close")
    ang = np.broadcast_to(np.degrees(Q.angle_between(a, d)), shape)
    dist = np.broadcast_to(np.linalg.norm(actual.translation - desired.translation, axis=-1), shape)
    bad_r, bad_t = ~(ang <= tol_r), ~(dist <= tol_t)
    if not (bad_r.any() or bad_t.any()):
        return
    lines = [f"Poses not close to tolerance atol_deg={tol_r:g}, atol_m={tol_t:g}"]
    if err_msg:
        lines.append(err_msg)
    lines.append(_mismatch_line(bad_r | bad_t))
    for part, err, bad, tol, unit in (("rotation", ang, bad_r, tol_r, "deg"), ("translation", dist, bad_t, tol_t, "m")):
        if bad.any():
            worst = int(np.argmax(np.where(np.isnan(err), np.inf, err).ravel()))
            lines.append(f"Worst {part}: {_where(shape, worst)}: {err.ravel()[worst]:.6g} {unit} > limit {tol:g} "
                         f"{unit} ({int(np.count_nonzero(bad))} off)")
    raise AssertionError("\n".join(lines))


def assert_trajectories_close(
    est: Trajectory,
    ref: Trajectory,
    align: str = "none",  # noqa: A002 - the name posekit.evaluate uses
    ape_rot_deg: float | None = None,
    ape_trans_m: float | None = None,
    max_dt: float = 0.01,
    min_estimated: float = 1.0,
    err_msg: str = "",
) -> None:
    """Assert that an estimated trajectory matches a reference frame by frame, after association and alignment.

    Frames are associated by timestamp (within ``max_dt`` s) and the estimate aligned with ``align``
    (``none``, ``se3``, ``sim3``: Umeyama on the camera centres; ``so3``: the best rotation of the orientations),
    as :mod:`posekit.regress` does. Every associated frame's APE must be within the bounds:
    rotation angle ``≤ ape_rot_deg`` degrees and centre distance ``≤ ape_trans_m`` metres (give at least one).
    At least a fraction ``min_estimated`` of the reference's frames must be matched.

    Raises:
        AssertionError: naming the worst frame (estimate index, timestamp and name), its error and the limit,
            and how many frames are off; or how many reference frames have no estimate.
    """
    from ..evaluate import ape
    from ..regress import align_for_evaluation

    est, ref = as_trajectory(est, "est"), as_trajectory(ref, "ref")
    if ape_rot_deg is None and ape_trans_m is None:
        raise PosekitError("assert_trajectories_close: give ape_rot_deg, ape_trans_m or both")
    frac = _tolerance(min_estimated, "min_estimated")
    if frac > 1:
        raise PosekitError(f"min_estimated: expected a fraction in [0, 1], got {min_estimated!r}")
    traj, method = align_for_evaluation(est, ref, str(align).lower(), max_dt)
    res = ape(traj, ref, align=method, max_dt=max_dt)
    a = res.association
    head = [f"Trajectories not close (align={align}, ape_rot_deg={ape_rot_deg}, ape_trans_m={ape_trans_m})"]
    if err_msg:
        head.append(err_msg)
    matched = len(np.unique(a.ref_index))
    if matched < frac * len(ref):
        raise AssertionError("\n".join(head + [
            f"Matched reference frames: {matched} / {len(ref)} ({100.0 * matched / len(ref):.3g}%) "
            f"< min_estimated {frac:g} (association within max_dt = {max_dt:g} s)"]))
    lines: list[str] = []
    bad_any = np.zeros(len(a), dtype=bool)
    for part, err, tol, unit in (("rotation", res.rot_deg, ape_rot_deg, "deg"), ("translation", res.trans_m,
                                                                                  ape_trans_m, "m")):
        if tol is None:
            continue
        t = _tolerance(tol, f"ape_{'rot_deg' if unit == 'deg' else 'trans_m'}")
        bad = ~(err <= t)
        bad_any |= bad
        if bad.any():
            k = int(np.argmax(np.where(np.isnan(err), np.inf, err)))
            i = int(a.est_index[k])
            name = f", {est.names[i]}" if est.names is not None else ""
            lines.append(f"Worst {part}: frame {i} (t = {est.timestamps[i]:.6f} s{name}): APE {err[k]:.6g} {unit} "
                         f"> limit {t:g} {unit} ({int(np.count_nonzero(bad))} off)")
    if lines:
        raise AssertionError("\n".join(head + [_mismatch_line(bad_any)] + lines))
