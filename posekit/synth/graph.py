"""Synthetic view graphs with exact ground truth, for rotation averaging (:func:`posekit.graph.rotation_graph`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import quat as Q
from ..errors import PosekitError

__all__ = ["ViewGraph", "aligned_rotation_errors", "random_view_graph"]


@dataclass(frozen=True)
class ViewGraph:
    """A view graph and its truth.

    Attributes:
        edges: ``(E, 2)`` int node pairs ``(i, j)``, in random order and random direction.
        relative_quats: ``(E, 4)`` measured ``cam_j_from_cam_i`` (noisy; outlier edges uniformly random; random
            quaternion signs).
        cam_from_world: ``(N, 4)`` the true ``cam_i_from_world`` rotations ``R_i``.
        outliers: ``(E,)`` bool, the edges replaced by random rotations.
    """

    edges: np.ndarray
    relative_quats: np.ndarray
    cam_from_world: np.ndarray
    outliers: np.ndarray

    def errors(self, cam_from_ref: Any) -> np.ndarray:
        """:func:`aligned_rotation_errors` of an estimate ``cam_from_ref`` ``(N, 4)`` against this truth."""
        return aligned_rotation_errors(cam_from_ref, self.cam_from_world)


def aligned_rotation_errors(cam_from_ref: Any, cam_from_world: Any) -> np.ndarray:
    """``(N,)`` angles (radians) between estimated ``cam_i_from_ref`` ``(N, 4)`` (each ``≈ R_i G`` for one unknown
    ``G``, as :func:`~posekit.graph.rotation_graph` returns them) and the true ``cam_i_from_world`` ``R_i``
    ``(N, 4)``, after the best global alignment ``G``: the geodesic L1 median of ``R_iᵀ est_i``, which a few
    badly estimated nodes do not pull."""
    from .._checks import as_quat
    from ..average import average_rotations

    est = as_quat(cam_from_ref, "cam_from_ref", finite=True)
    R = as_quat(cam_from_world, "cam_from_world", finite=True)
    if est.ndim != 2 or est.shape != R.shape:
        raise PosekitError(
            f"cam_from_ref, cam_from_world: expected two (N, 4) arrays of one shape, got {est.shape} and {R.shape}"
        )
    G = average_rotations(Q.multiply(Q.conjugate(R), est), method="median")
    return Q.angle_between(Q.multiply(R, G), est)


def random_view_graph(
    n_nodes: int = 200,
    n_edges: int = 1000,
    noise_deg: float = 0.0,
    outlier_fraction: float = 0.0,
    rng: np.random.Generator | None = None,
) -> ViewGraph:
    """A connected random view graph: a random spanning tree plus random extra edges, on uniformly random
    rotations.

    Each edge ``(i, j)`` measures ``R_j R_iᵀ`` perturbed on the left by a rotation vector ``~ N(0, σ² I)`` with
    ``σ = noise_deg / √3`` (so ``noise_deg`` is the RMS noise angle, degrees); a random ``outlier_fraction`` of the
    edges is replaced by uniformly random rotations.

    Args:
        n_nodes: number of cameras ``N >= 2``.
        n_edges: number of distinct edges, ``N − 1 <= E <= N (N − 1) / 2``.
        noise_deg: RMS noise angle of the inlier edges, degrees.
        outlier_fraction: share of edges replaced by random rotations, in ``[0, 1]``.
        rng: numpy Generator (default: a fresh unseeded one).
    """
    n, m = _int_arg(n_nodes, "n_nodes", 2), _int_arg(n_edges, "n_edges", 1)
    if not n - 1 <= m <= n * (n - 1) // 2:
        raise PosekitError(f"n_edges: a connected graph of {n} nodes has {n - 1} to {n * (n - 1) // 2} edges, got {m}")
    noise = _float_arg(noise_deg)
    if not (math.isfinite(noise) and noise >= 0):
        raise PosekitError(f"noise_deg: expected a finite number >= 0, got {noise_deg!r}")
    frac = _float_arg(outlier_fraction)
    if not 0.0 <= frac <= 1.0:
        raise PosekitError(f"outlier_fraction: expected a number in [0, 1], got {outlier_fraction!r}")
    rng = np.random.default_rng() if rng is None else rng
    perm = rng.permutation(n)
    pairs = {tuple(sorted((int(perm[k]), int(perm[rng.integers(0, k)])))) for k in range(1, n)}
    while len(pairs) < m:
        a, b = (int(x) for x in rng.integers(0, n, 2))
        if a != b:
            pairs.add((min(a, b), max(a, b)))
    e = np.array(sorted(pairs))[rng.permutation(m)]
    flip = rng.random(m) < 0.5
    e[flip] = e[flip][:, ::-1]
    R = Q.random(n, rng)
    rel = Q.multiply(R[e[:, 1]], Q.conjugate(R[e[:, 0]]))
    if noise:
        sigma = math.radians(noise) / math.sqrt(3)
        rel = Q.multiply(Q.from_rotvec(rng.normal(scale=sigma, size=(m, 3))), rel)
    out = rng.random(m) < frac
    rel[out] = Q.random(int(out.sum()), rng)
    return ViewGraph(e, rel * rng.choice([-1.0, 1.0], size=(m, 1)), R, out)


def _int_arg(x: Any, name: str, minimum: int) -> int:
    if isinstance(x, bool) or not isinstance(x, (int, np.integer)) or int(x) < minimum:
        raise PosekitError(f"{name}: expected an integer >= {minimum}, got {x!r}")
    return int(x)


def _float_arg(x: Any) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)):
        return float("nan")  # reported by the caller's range check
    return float(x)
