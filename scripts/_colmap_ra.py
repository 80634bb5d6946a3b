"""COLMAP's rotation averager (pycolmap 4.2.1 ``run_rotation_averaging``, GLOMAP's robust L1 + IRLS estimator) on a
plain view graph, as the reference that posekit's ``rotation_graph`` is measured against.

Conventions: node ``i`` becomes image / frame ``i + 1`` of a one-camera, one-rig ``pycolmap.Reconstruction``;
edge ``(i, j)`` with ``rel_mats[e] = cam_j_from_cam_i = R_j R_iᵀ`` becomes ``PoseGraph.add_edge(i + 1, j + 1,
PoseGraphEdge(Rigid3d(Rotation3d(rel), 0)))`` (pycolmap's ``add_edge(a, b, edge)`` takes ``cam_b_from_cam_a``).
The result is each frame's ``rig_from_world`` rotation, i.e. ``cam_from_world`` (the camera is the rig's reference
sensor), in COLMAP's gauge.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

__all__ = ["colmap_rotation_averaging", "quiet_colmap"]

SEED = 0


def quiet_colmap() -> None:
    """Silence COLMAP's glog INFO / WARNING lines (errors still print)."""
    import pycolmap

    try:
        pycolmap.logging.minloglevel = 2
        pycolmap.logging.stderrthreshold = 2
    except (AttributeError, TypeError):  # other pycolmap versions: not essential
        pass


def _build(n_nodes: int, edges: np.ndarray, rel_mats: np.ndarray, num_matches: np.ndarray | None) -> tuple[Any, Any]:
    import pycolmap

    rec = pycolmap.Reconstruction()
    cam = pycolmap.Camera(model="SIMPLE_PINHOLE", width=640, height=480, params=[500.0, 320.0, 240.0], camera_id=1)
    rec.add_camera(cam)
    rig = pycolmap.Rig(rig_id=1)
    rig.add_ref_sensor(cam.sensor_id)
    rec.add_rig(rig)
    for i in range(n_nodes):
        fr = pycolmap.Frame(frame_id=i + 1, rig_id=1)
        fr.add_data_id(pycolmap.data_t(cam.sensor_id, i + 1))
        rec.add_frame(fr)
        rec.add_image(pycolmap.Image(name=f"{i}", camera_id=1, image_id=i + 1, frame_id=i + 1))
    pg = pycolmap.PoseGraph()
    zero = np.zeros(3)
    for k in range(edges.shape[0]):
        ed = pycolmap.PoseGraphEdge(pycolmap.Rigid3d(pycolmap.Rotation3d(rel_mats[k]), zero))
        if num_matches is not None:
            ed.num_matches = int(num_matches[k])
        pg.add_edge(int(edges[k, 0]) + 1, int(edges[k, 1]) + 1, ed)
    return rec, pg


def colmap_rotation_averaging(
    n_nodes: int,
    edges: np.ndarray,
    rel_mats: np.ndarray,
    num_matches: np.ndarray | None = None,
    *,
    seed: int = SEED,
    **options: Any,
) -> tuple[np.ndarray, float]:
    """Run ``pycolmap.run_rotation_averaging`` on a view graph.

    Args:
        n_nodes: ``N``; nodes are ``0 .. N − 1``.
        edges: ``(E, 2)`` int node pairs ``(i, j)``, each unordered pair at most once.
        rel_mats: ``(E, 3, 3)`` ``cam_j_from_cam_i = R_j R_iᵀ``.
        num_matches: optional ``(E,)`` inlier match counts. When given, they are stored in ``edge.num_matches``
            and ``reweighting = INLIER_MATCH_COUNT`` is set (COLMAP then weights each edge by
            ``num_matches / max num_matches`` and drops edges with 0 matches); without them COLMAP's default
            ``UNIFORM`` weighting is used (all edges weight 1).
        seed: ``RotationEstimatorOptions.random_seed`` (fixed, so runs are reproducible).
        options: other ``RotationEstimatorOptions`` fields to override (e.g. ``max_rotation_error_deg=10``).
            Everything else stays at COLMAP's defaults.

    Returns:
        ``(cam_from_world, seconds)``: ``(N, 3, 3)`` rotations in COLMAP's gauge, NaN rows for nodes COLMAP did not
        place (all NaN when it reports failure), and the wall time of the ``run_rotation_averaging`` call alone
        (building the reconstruction and the pose graph is not timed).
    """
    import pycolmap

    quiet_colmap()
    e = np.asarray(edges, dtype=np.int64)
    R = np.ascontiguousarray(rel_mats, dtype=np.float64)
    rec, pg = _build(int(n_nodes), e, R, num_matches)
    opt = pycolmap.RotationEstimatorOptions()
    opt.random_seed = int(seed)
    if num_matches is not None:
        opt.reweighting = pycolmap.RotationAveragingReweighting.INLIER_MATCH_COUNT
    for k, v in options.items():
        setattr(opt, k, v)
    t0 = time.perf_counter()
    ok = pycolmap.run_rotation_averaging(opt, pg, rec, [])
    dt = time.perf_counter() - t0
    out = np.full((int(n_nodes), 3, 3), np.nan)
    if ok:
        frames = rec.frames
        for i in range(int(n_nodes)):
            fr = frames[i + 1]
            if fr.has_pose:
                out[i] = fr.rig_from_world.rotation.matrix()
    return out, dt
