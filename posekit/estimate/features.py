"""Target-free orientation: features, two-view relative rotations and rotation averaging on the view graph.

Pipeline:

1. **detect**: OpenCV SIFT (``detector="sift"``, default) or ORB (``"orb"``) keypoints and descriptors on every
   image (at most ``max_features``); keypoints are undistorted to ideal pixel coordinates (``cv2.undistortPoints``
   with ``P = K``) when the camera has distortion.
2. **match** every pair ``(i, j)`` with ``1 ≤ j − i ≤ window``: 2-nearest-neighbour matching (L2 for SIFT,
   Hamming for ORB) and Lowe's ratio test (``ratio``).
3. **solve**: ``cv2.findEssentialMat`` (``USAC_ACCURATE``, threshold ``ransac_px``) for ``cam_j_from_cam_i``
   (see :func:`relative_rotation`). Guards: the twisted pair (a rotation 180° off about the baseline, which
   recoverPose can return when the baseline is small against the depth) is caught by comparing both rotations
   of ``cv2.decomposeEssentialMat`` with the rotation-only fit of the inlier bearings (Kabsch/SVD) and keeping
   the closer; when the parallax left after that fit is below ``min_parallax_deg`` the pair is a pure rotation
   and the rotation-only fit is used; when a homography explains ``planar_ratio`` of the E inliers (one wall
   fills the view) E is ambiguous and the rotations of ``cv2.decomposeHomographyMat`` become extra hypotheses.
   Pairs with fewer than ``min_inliers`` inliers are dropped.
4. **refine**: one hypothesis per pair by loop consistency over the triangles of the view graph
   (:func:`select_by_triangles`), then :func:`posekit.graph.rotation_graph` (robust IRLS, edges weighted by
   their inlier counts) for the orientations of the frames connected to the first one, relative to the first
   estimated camera.
5. **chained**: consecutive relative rotations (each pair's own best hypothesis, nothing from the graph) chained
   from the first frame, for comparison; it stops at the first missing consecutive pair.
6. **check** (``cross_check=True``): ``pycolmap.estimate_relative_pose`` on the same matches; a pair whose rotation
   differs by more than ``disagreement_deg`` from OpenCV's is a disagreement (``"a -> b"``). pycolmap has no
   planar-hypothesis step: on views filled by one plane it is often degrees off (3-15° on the textured room).

Known limit: ORB keypoints rarely leave the dominant plane of a view, so on stretches where one wall fills the
image both planar solutions stay consistent around the triangles and ORB can end degrees off (SIFT does not).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from .. import quat as Q
from .charuco import check_options
from .result import EstimateResult, FrameDiagnostics

__all__ = ["FEATURE_DEFAULTS", "estimate_features", "relative_rotation", "kabsch_rotation"]

FEATURE_DEFAULTS: dict[str, Any] = {
    "detector": "sift",
    "max_features": 2000,
    "ratio": 0.8,
    "window": 3,
    "ransac_px": 1.0,
    "min_inliers": 30,
    "min_parallax_deg": 0.05,
    "planar_ratio": 0.7,
    "cross_check": True,
    "disagreement_deg": 0.5,
}


def kabsch_rotation(b1: np.ndarray, b2: np.ndarray) -> np.ndarray:
    """Rotation ``R`` (3x3) minimising ``Σ |b2 − R b1|²`` for unit bearings ``(n, 3)``: SVD of ``Σ b2 b1ᵀ``."""
    U, _, Vt = np.linalg.svd(b2.T @ b1)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


def _bearings(p: np.ndarray, Kinv: np.ndarray) -> np.ndarray:
    b = np.column_stack([p, np.ones(len(p))]) @ Kinv.T
    return b / np.linalg.norm(b, axis=1, keepdims=True)


def _angle_deg(R1: np.ndarray, R2: np.ndarray) -> float:
    c = (np.trace(R1 @ R2.T) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def _sampson_sq(R: np.ndarray, t: np.ndarray, p1: np.ndarray, p2: np.ndarray, Kinv: np.ndarray) -> np.ndarray:
    """Squared Sampson distances (pixels²) of matches under ``E = [t]× R`` (``F = K⁻ᵀ E K⁻¹``)."""
    t = t / max(float(np.linalg.norm(t)), 1e-300)
    tx = np.array([[0.0, -t[2], t[1]], [t[2], 0.0, -t[0]], [-t[1], t[0], 0.0]])
    F = Kinv.T @ tx @ R @ Kinv
    x1 = np.column_stack([p1, np.ones(len(p1))])
    x2 = np.column_stack([p2, np.ones(len(p2))])
    Fx1 = x1 @ F.T
    Ftx2 = x2 @ F
    num = np.einsum("ij,ij->i", x2, Fx1) ** 2
    den = Fx1[:, 0] ** 2 + Fx1[:, 1] ** 2 + Ftx2[:, 0] ** 2 + Ftx2[:, 1] ** 2
    return num / np.maximum(den, 1e-300)


def relative_rotation(
    p1: np.ndarray,
    p2: np.ndarray,
    K: np.ndarray,
    ransac_px: float = 1.0,
    min_parallax_deg: float = 0.05,
    planar_ratio: float = 0.7,
) -> dict[str, Any] | None:
    """``cam2_from_cam1`` rotation hypotheses from matched ideal pixel coordinates ``p1, p2`` ``(n, 2)``.

    1. ``E`` by ``cv2.findEssentialMat`` (USAC_ACCURATE), decomposed; of its two rotations the one closer to the
       rotation-only (Kabsch) fit of the inlier bearings is kept (the twisted-pair guard; recoverPose's choice is
       reported as ``twisted`` when it differs by more than 1°). If the parallax left after the rotation-only fit
       is below ``min_parallax_deg``, the pair is a pure rotation and that fit is the only hypothesis.
    2. When a homography (``cv2.findHomography``, USAC_MAGSAC) explains at least ``planar_ratio`` of the E
       inliers, the scene is close to a plane and E is ambiguous (a planar scene gives two motions that fit);
       the rotations of ``cv2.decomposeHomographyMat`` are added as hypotheses.

    Returns a dict: ``candidates`` (list of 3x3 rotations, best first by the truncated Sampson cost
    ``Σ min(d², ransac_px²)`` over all matches), ``costs``, ``labels`` (``"E"``, ``"H0"``…, ``"rotation"``),
    ``R`` (= ``candidates[0]``), ``inliers`` (E inlier mask), ``n_homography``, ``twisted``, ``pure_rotation``,
    ``parallax_deg`` and ``sampson_rms_px`` (RMS Sampson distance of the inliers under the best hypothesis);
    ``None`` when no essential matrix is found.
    """
    import cv2

    if len(p1) < 8:
        return None
    E, mask = cv2.findEssentialMat(p1, p2, K, method=cv2.USAC_ACCURATE, prob=0.99999, threshold=ransac_px)
    if E is None or E.shape[0] < 3 or mask is None:
        return None
    E = E[:3]
    inl = mask.ravel().astype(bool)
    if inl.sum() < 8:
        return None
    _, R_rp, t_rp, _ = cv2.recoverPose(E, p1[inl], p2[inl], K)
    Kinv = np.linalg.inv(K)
    b1, b2 = _bearings(p1[inl], Kinv), _bearings(p2[inl], Kinv)
    R_rot = kabsch_rotation(b1, b2)
    resid = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", b2, b1 @ R_rot.T), -1.0, 1.0)))
    parallax = float(np.median(resid))
    R1, R2, t_e = cv2.decomposeEssentialMat(E)
    R_e = min((R1, R2), key=lambda R: _angle_deg(R, R_rot))
    twisted = _angle_deg(R_e, R_rp) > 1.0
    cands: list[tuple[np.ndarray, np.ndarray, str]] = []
    n_h = 0
    if parallax < min_parallax_deg:
        cands.append((R_rot, t_e.ravel(), "rotation"))
    else:
        cands.append((R_e, t_e.ravel(), "E"))
        H, hmask = cv2.findHomography(p1, p2, cv2.USAC_MAGSAC, ransac_px)
        if H is not None and hmask is not None:
            n_h = int(hmask.sum())
            if n_h >= planar_ratio * inl.sum():
                n_sol, Rs, ts, _ = cv2.decomposeHomographyMat(H, K)
                for k in range(n_sol):
                    if np.linalg.norm(ts[k]) < 1e-12:
                        continue
                    if all(_angle_deg(Rs[k], c[0]) > 1e-3 for c in cands):
                        cands.append((Rs[k], ts[k].ravel(), f"H{k}"))
    # the E hypothesis' translation sign does not matter for the Sampson cost
    th2 = ransac_px**2
    costs = [float(np.sum(np.minimum(_sampson_sq(R, t, p1, p2, Kinv), th2))) for R, t, _ in cands]
    order = np.argsort(costs, kind="stable")
    cands = [cands[k] for k in order]
    costs = [costs[k] for k in order]
    sampson = float(np.sqrt(np.mean(_sampson_sq(cands[0][0], cands[0][1], p1[inl], p2[inl], Kinv))))
    return {
        "R": cands[0][0],
        "candidates": [c[0] for c in cands],
        "labels": [c[2] for c in cands],
        "costs": costs,
        "inliers": inl,
        "n_homography": n_h,
        "twisted": bool(twisted),
        "pure_rotation": cands[0][2] == "rotation",
        "parallax_deg": parallax,
        "sampson_rms_px": sampson,
    }


def select_by_triangles(
    candidates: dict[tuple[int, int], np.ndarray], cap_deg: float = 2.0, max_rounds: int = 5
) -> dict[tuple[int, int], int]:
    """Pick one hypothesis per pair by loop consistency: for pair ``(i, k)`` and every ``j`` with pairs linking
    ``i–j`` and ``j–k``, the prediction ``R_jk R_ij`` (with the other pairs' current picks) should match; each
    hypothesis scores ``Σ_j min(angle(R, R_jk R_ij), cap_deg)`` and the lowest wins (ties keep the pairwise-best,
    index 0). ``candidates[(i, k)]`` is ``(m, 4)`` quaternions of ``cam_k_from_cam_i``; returns pair → index."""
    pick = {e: 0 for e in candidates}
    nbr: dict[int, set[int]] = {}
    for i, k in candidates:
        nbr.setdefault(i, set()).add(k)
        nbr.setdefault(k, set()).add(i)

    def rot(a: int, b: int) -> np.ndarray:
        if (a, b) in candidates:
            return candidates[(a, b)][pick[(a, b)]]
        return Q.conjugate(candidates[(b, a)][pick[(b, a)]])

    cap = np.radians(cap_deg)
    for _ in range(max_rounds):
        changed = False
        for (i, k), cq in candidates.items():
            if len(cq) < 2:
                continue
            js = sorted((nbr[i] & nbr[k]) - {i, k})
            if not js:
                continue
            pred = np.array([Q.multiply(rot(j, k), rot(i, j)) for j in js])
            ang = Q.angle_between(cq[:, None, :], pred[None, :, :])
            score = np.minimum(ang, cap).sum(axis=1)
            best = int(np.argmin(score))
            if score[best] < score[pick[(i, k)]] - 1e-12 and best != pick[(i, k)]:
                pick[(i, k)] = best
                changed = True
        if not changed:
            break
    return pick


def _detector(kind: str, n: int) -> tuple[Any, int]:
    import cv2

    from ..errors import PosekitError

    if kind == "sift":
        return cv2.SIFT_create(nfeatures=n), cv2.NORM_L2  # type: ignore[attr-defined]  # not in OpenCV's stubs
    if kind == "orb":
        return cv2.ORB_create(nfeatures=n), cv2.NORM_HAMMING  # type: ignore[attr-defined]  # not in OpenCV's stubs
    raise PosekitError(f"options: detector expects 'sift' or 'orb', got {kind!r}")


def estimate_features(scene: Any, wrap: Any, options: dict[str, Any]) -> EstimateResult:
    """The features method of :func:`posekit.estimate.from_scene` (see the module docstring)."""
    import cv2

    from ..errors import PosekitError
    from ..graph import connected_components, rotation_graph
    from ..pose import Pose
    from ..trajectory import Trajectory
    from . import read_image

    opt = check_options(options, FEATURE_DEFAULTS, "features")
    if opt["window"] < 1:
        raise PosekitError(f"options: window must be >= 1, got {opt['window']}")
    if not 0 < opt["ratio"] <= 1:
        raise PosekitError(f"options: ratio must be in (0, 1], got {opt['ratio']}")
    det, norm = _detector(opt["detector"], opt["max_features"])
    matcher = cv2.BFMatcher(norm)
    cam = scene.camera
    K, dist = cam.K, cam.dist
    distorted = bool(np.any(dist != 0))
    n = len(scene.frames)
    frames = [FrameDiagnostics(name=f.file, index=i, timestamp=f.timestamp) for i, f in enumerate(scene.frames)]
    kps: list[np.ndarray] = []
    descs: list[Any] = []
    indices: Any = range(n)
    if wrap is not None:
        indices = wrap(indices, n)
    colmap_cam = None
    if opt["cross_check"]:
        from .colmap import colmap_camera

        colmap_cam = colmap_camera(K, np.zeros(5), cam.width, cam.height)
    pairs: list[dict[str, Any]] = []
    edges: list[tuple[int, int]] = []
    hyps: list[np.ndarray] = []
    pair_info: list[dict[str, Any]] = []
    weights: list[float] = []
    sampson_sq: list[list[float]] = [[] for _ in range(n)]
    inl_count = np.zeros(n, dtype=np.int64)
    disagreements: dict[str, dict[str, float]] = {}
    for j in indices:
        t0 = time.perf_counter()
        img = read_image(scene, j)
        t1 = time.perf_counter()
        kp, desc = det.detectAndCompute(img, None)
        pts: np.ndarray = np.array([k.pt for k in kp], dtype=np.float64).reshape(-1, 2)
        if distorted and len(pts):
            pts = cv2.undistortPoints(pts.reshape(-1, 1, 2), K, dist, None, None, K).reshape(-1, 2)
        kps.append(pts)
        descs.append(desc)
        t2 = time.perf_counter()
        frames[j].times.update(read=t1 - t0, detect=t2 - t1)
        frames[j].n_detected = len(pts)
        # pairs ending at j
        for i in range(max(0, j - opt["window"]), j):
            info: dict[str, Any] = {"pair": [frames[i].name, frames[j].name], "used": False}
            pairs.append(info)
            ts = time.perf_counter()
            if descs[i] is None or desc is None or len(descs[i]) < 2 or len(desc) < 2:
                info["reason"] = "too few features"
                continue
            knn = matcher.knnMatch(descs[i], desc, k=2)
            good = [m[0] for m in knn if len(m) == 2 and m[0].distance < opt["ratio"] * m[1].distance]
            info["matches"] = len(good)
            if len(good) < opt["min_inliers"]:
                info["reason"] = f"too few matches ({len(good)} < min_inliers = {opt['min_inliers']})"
                continue
            qi = np.array([m.queryIdx for m in good])
            ti = np.array([m.trainIdx for m in good])
            p1, p2 = kps[i][qi], pts[ti]
            tm = time.perf_counter()
            out = relative_rotation(p1, p2, K, opt["ransac_px"], opt["min_parallax_deg"], opt["planar_ratio"])
            te = time.perf_counter()
            frames[j].times["match"] = frames[j].times.get("match", 0.0) + (tm - ts)
            frames[j].times["solve"] = frames[j].times.get("solve", 0.0) + (te - tm)
            if out is None:
                info["reason"] = "no essential matrix found"
                continue
            m_in = int(out["inliers"].sum())
            info.update(
                inliers=m_in,
                homography_inliers=out["n_homography"],
                hypotheses=list(out["labels"]),
                twisted_fixed=out["twisted"],
                pure_rotation=out["pure_rotation"],
                parallax_deg=out["parallax_deg"],
                sampson_rms_px=out["sampson_rms_px"],
            )
            if m_in < opt["min_inliers"]:
                info["reason"] = f"too few inliers ({m_in} < min_inliers = {opt['min_inliers']})"
                continue
            if colmap_cam is not None:
                from .colmap import colmap_relative_rotation

                tc = time.perf_counter()
                col = colmap_relative_rotation(p1, p2, colmap_cam, opt["ransac_px"])
                frames[j].times["check"] = frames[j].times.get("check", 0.0) + (time.perf_counter() - tc)
                info["_colmap"] = None if col is None else col[0]
            info["used"] = True
            info.pop("reason", None)
            edges.append((i, j))
            pair_info.append(info)
            hyps.append(Q.from_matrix(np.array(out["candidates"])))
            weights.append(float(m_in))
            for k in (i, j):
                inl_count[k] += m_in
                sampson_sq[k].append(out["sampson_rms_px"] ** 2 * m_in)
    # one hypothesis per pair: the pairwise best (chaining uses these), then loop consistency (the graph uses these)
    pairwise = [h[0] for h in hyps]
    t_sel = time.perf_counter()
    pick = select_by_triangles({e: h for e, h in zip(edges, hyps, strict=True)}) if edges else {}
    t_sel = time.perf_counter() - t_sel
    rel = [hyps[k][pick[e]] for k, e in enumerate(edges)]
    for k, (e, info) in enumerate(zip(edges, pair_info, strict=True)):
        info["hypothesis"] = info["hypotheses"][pick[e]]
        info["rotation_deg"] = float(np.degrees(Q.angle(rel[k])))
        col = info.pop("_colmap", None)
        if colmap_cam is not None:
            diff = float("inf") if col is None else float(np.degrees(Q.angle_between(col, rel[k])))
            info["colmap_deg"] = diff
            if diff > opt["disagreement_deg"]:
                disagreements[f"{frames[e[0]].name} -> {frames[e[1]].name}"] = {"rotation_deg": diff}
    failures: dict[str, str] = {}
    ed = np.array(edges, dtype=np.int64).reshape(-1, 2)
    has_edge = np.zeros(n, bool)
    has_edge[ed.ravel()] = True
    if has_edge.any():  # the largest connected component (ties: the one with the earliest frame)
        comps = connected_components(n, ed[:, 0], ed[:, 1])
        members = max((c for c in comps if c.size > 1), key=lambda c: (c.size, -c[0]))
    else:
        members = np.array([], dtype=int)
    member_set = set(members.tolist())
    for k in range(n):
        if k in member_set:
            continue
        if frames[k].n_detected < 8:
            reason = f"too few features ({frames[k].n_detected})"
        elif not has_edge[k]:
            reason = "no usable image pair (too few matches or inliers with every neighbour)"
        else:
            reason = f"not connected to the view graph of {frames[int(members[0])].name}"
        frames[k].reason = reason
        failures[frames[k].name] = reason
    traj = chained = None
    if len(members) >= 2:
        local = {int(g): k for k, g in enumerate(members)}
        sel = [e for e, (i, j) in enumerate(edges) if i in local and j in local]
        E = np.array([[local[edges[e][0]], local[edges[e][1]]] for e in sel], dtype=np.int64)
        tg = time.perf_counter()
        graph = rotation_graph(E, np.array([rel[e] for e in sel]), np.array([weights[e] for e in sel]), len(members))
        t_graph = time.perf_counter() - tg + t_sel
        for ei, inlier in zip(sel, graph.inlier_mask, strict=True):
            pair_info[ei]["graph_inlier"] = bool(inlier)
        world_from_cam = Q.conjugate(graph.cam_from_ref)
        for g in members:
            f = frames[int(g)]
            f.ok = True
            f.n_points = int(inl_count[g])
            f.rms_px = float(np.sqrt(np.sum(sampson_sq[g]) / max(inl_count[g], 1)))
            f.times["refine"] = t_graph / len(members)
        ok = [frames[int(g)] for g in members]
        traj = Trajectory(
            [f.timestamp for f in ok],
            Pose(Q.unwrap(world_from_cam), np.zeros((len(ok), 3))),
            names=[f.name for f in ok],
            extras={
                "rms_reprojection_px": np.array([f.rms_px for f in ok]),
                "n_points": np.array([f.n_points for f in ok], dtype=np.int64),
            },
        )
        # chaining consecutive relative rotations alone, from the same reference camera
        consecutive = {(i, j): pairwise[e] for e, (i, j) in enumerate(edges) if j == i + 1}
        q_chain = [Q.identity()]
        g0 = int(members[0])
        k = g0
        while (k, k + 1) in consecutive and (k + 1) in member_set:
            q_chain.append(Q.multiply(consecutive[(k, k + 1)], q_chain[-1]))
            k += 1
        idx = list(range(g0, k + 1))
        chained = Trajectory(
            [frames[i].timestamp for i in idx],
            Pose(Q.unwrap(Q.conjugate(np.array(q_chain))), np.zeros((len(idx), 3))),
            names=[frames[i].name for i in idx],
        )
        opt["graph_iterations"] = int(graph.iterations)
        opt["graph_converged"] = bool(graph.converged)
    if traj is None:
        for k in members.tolist():
            frames[k].reason = failures[frames[k].name] = "no usable image pair"
    return EstimateResult("features", traj, frames, failures, disagreements, chained=chained, options=opt, pairs=pairs)
