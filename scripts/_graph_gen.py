"""An independent generator of synthetic view graphs for rotation-averaging benchmarks and tests.

Pure numpy, and on purpose it shares no code with posekit (it does not import it): its rotations, exponential map,
conversions and gauge alignment are written here from the formulas, so that a bug in posekit cannot hide itself by
also being in the data that tests it.

Conventions (the same as posekit's, see DESIGN.md "View graphs"):

* ``R_i`` is the 3x3 ``cam_i_from_world`` rotation of node ``i`` (world points into camera ``i``); OpenCV camera
  frame (x right, y down, z forward).
* An edge ``(i, j)`` carries ``cam_j_from_cam_i = R_j R_iᵀ``.
* Quaternions are ``[w, x, y, z]``, Hamilton, active (``to_mats(q) @ v`` rotates ``v``), canonical sign ``w >= 0``.
* Measurement noise multiplies on the left: ``rel = exp([n]ₓ) · R_j R_iᵀ`` (a perturbation in camera ``j``'s frame).
* The global gauge: ``R_i → R_i S`` (any rotation ``S`` of the world) leaves every edge unchanged, so a solution is
  compared with the truth after the best such ``S`` (:func:`gauge_errors_deg`).

Edge kinds: ``0`` inlier (true relative rotation plus noise), ``1`` outlier (a uniformly random rotation), ``2``
flip (the relative rotation of the configuration with one side turned 180° about the world vertical,
``R_j F R_iᵀ``, plus the same noise, as repeated facades and symmetric objects give).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "ViewGraph",
    "random_graph",
    "path_graph",
    "gauge_errors_deg",
    "edge_residuals_deg",
    "random_rotations",
    "exp_so3",
    "angle_deg",
    "to_mats",
    "to_wxyz",
    "F_VERTICAL",
    "INLIER",
    "OUTLIER",
    "FLIP",
]

INLIER, OUTLIER, FLIP = 0, 1, 2
# 180° about the world vertical. World "up" is -y (an upright OpenCV camera's y axis points down), so the vertical
# axis is y; a half turn about it is diag(-1, 1, -1) whichever way the axis points.
F_VERTICAL = np.diag([-1.0, 1.0, -1.0])


@dataclass(frozen=True)
class ViewGraph:
    """A synthetic view graph with its ground truth.

    Attributes:
        n_nodes: number of nodes ``N``.
        edges: ``(E, 2)`` int64 ``(i, j)``, ``i != j``, each unordered pair at most once.
        rel_mats: ``(E, 3, 3)`` measured ``cam_j_from_cam_i`` (≈ ``R_j R_iᵀ`` for inliers).
        rel_wxyz: ``(E, 4)`` the same as unit quaternions ``[w, x, y, z]``, ``w >= 0``.
        truth_mats: ``(N, 3, 3)`` true ``cam_from_world`` rotations ``R_i``.
        truth_wxyz: ``(N, 4)`` the same as quaternions ``[w, x, y, z]``, ``w >= 0``.
        kind: ``(E,)`` int8, ``0`` inlier, ``1`` outlier (random rotation), ``2`` flip (``R_j F R_iᵀ`` + noise).
    """

    n_nodes: int
    edges: np.ndarray
    rel_mats: np.ndarray
    rel_wxyz: np.ndarray
    truth_mats: np.ndarray
    truth_wxyz: np.ndarray
    kind: np.ndarray

    @property
    def n_edges(self) -> int:
        return int(self.edges.shape[0])


# ------------------------------------------------------------------------------------------------ rotations
def _rng(rng: np.random.Generator | int | None) -> np.random.Generator:
    return rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)


def to_mats(wxyz: np.ndarray) -> np.ndarray:
    """``(..., 4)`` quaternions ``[w, x, y, z]`` (any norm, either sign) to ``(..., 3, 3)`` rotation matrices."""
    q = np.asarray(wxyz, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    m = np.empty(q.shape[:-1] + (3, 3))
    m[..., 0, 0] = 1 - 2 * (y * y + z * z)
    m[..., 0, 1] = 2 * (x * y - w * z)
    m[..., 0, 2] = 2 * (x * z + w * y)
    m[..., 1, 0] = 2 * (x * y + w * z)
    m[..., 1, 1] = 1 - 2 * (x * x + z * z)
    m[..., 1, 2] = 2 * (y * z - w * x)
    m[..., 2, 0] = 2 * (x * z - w * y)
    m[..., 2, 1] = 2 * (y * z + w * x)
    m[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return m


def to_wxyz(mats: np.ndarray) -> np.ndarray:
    """``(..., 3, 3)`` rotation matrices to unit quaternions ``[w, x, y, z]`` with ``w >= 0`` (Shepperd's method:
    each row uses the largest of ``w², x², y², z²`` as its pivot)."""
    m = np.asarray(mats, dtype=np.float64)
    shape = m.shape[:-2]
    m = m.reshape(-1, 3, 3)
    t = np.trace(m, axis1=1, axis2=2)
    d = np.stack([t, m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]], axis=1)
    piv = np.argmax(d, axis=1)
    q = np.empty((m.shape[0], 4))
    for k in range(4):
        s = piv == k
        if not s.any():
            continue
        a = m[s]
        if k == 0:
            r = np.sqrt(np.maximum(1 + t[s], 0.0)) * 2  # r = 4w
            q[s] = np.stack(
                [r / 4, (a[:, 2, 1] - a[:, 1, 2]) / r, (a[:, 0, 2] - a[:, 2, 0]) / r, (a[:, 1, 0] - a[:, 0, 1]) / r],
                axis=1,
            )
        elif k == 1:
            r = np.sqrt(np.maximum(1 + a[:, 0, 0] - a[:, 1, 1] - a[:, 2, 2], 0.0)) * 2  # r = 4x
            q[s] = np.stack(
                [(a[:, 2, 1] - a[:, 1, 2]) / r, r / 4, (a[:, 0, 1] + a[:, 1, 0]) / r, (a[:, 0, 2] + a[:, 2, 0]) / r],
                axis=1,
            )
        elif k == 2:
            r = np.sqrt(np.maximum(1 - a[:, 0, 0] + a[:, 1, 1] - a[:, 2, 2], 0.0)) * 2  # r = 4y
            q[s] = np.stack(
                [(a[:, 0, 2] - a[:, 2, 0]) / r, (a[:, 0, 1] + a[:, 1, 0]) / r, r / 4, (a[:, 1, 2] + a[:, 2, 1]) / r],
                axis=1,
            )
        else:
            r = np.sqrt(np.maximum(1 - a[:, 0, 0] - a[:, 1, 1] + a[:, 2, 2], 0.0)) * 2  # r = 4z
            q[s] = np.stack(
                [(a[:, 1, 0] - a[:, 0, 1]) / r, (a[:, 0, 2] + a[:, 2, 0]) / r, (a[:, 1, 2] + a[:, 2, 1]) / r, r / 4],
                axis=1,
            )
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q *= np.where(q[:, :1] < 0, -1.0, 1.0)
    return q.reshape(shape + (4,))


def random_rotations(n: int, rng: np.random.Generator | int | None = None) -> np.ndarray:
    """``(n, 3, 3)`` rotations uniform on SO(3) (Shoemake, Graphics Gems III, 1992: three uniforms to a uniformly
    distributed unit quaternion)."""
    g = _rng(rng)
    u1, u2, u3 = g.random((3, n))
    a, b = np.sqrt(1 - u1), np.sqrt(u1)
    q = np.stack(
        [
            a * np.sin(2 * np.pi * u2),
            a * np.cos(2 * np.pi * u2),
            b * np.sin(2 * np.pi * u3),
            b * np.cos(2 * np.pi * u3),
        ],
        axis=1,
    )
    return to_mats(q)


def exp_so3(rotvec: np.ndarray) -> np.ndarray:
    """Rodrigues: ``(..., 3)`` rotation vectors (radians; axis × angle) to ``(..., 3, 3)`` matrices,
    ``exp([v]ₓ) = I + sin θ/θ [v]ₓ + (1 − cos θ)/θ² [v]ₓ²``, with series for tiny ``θ``."""
    v = np.asarray(rotvec, dtype=np.float64)
    th2 = np.einsum("...i,...i->...", v, v)
    th = np.sqrt(th2)
    small = th < 1e-4
    ths = np.where(small, 1.0, th)
    a = np.where(small, 1 - th2 / 6, np.sin(ths) / ths)
    b = np.where(small, 0.5 - th2 / 24, (1 - np.cos(ths)) / (ths * ths))
    K = np.zeros(v.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    K[..., 1, 0], K[..., 2, 0], K[..., 2, 1] = v[..., 2], -v[..., 1], v[..., 0]
    return np.eye(3) + a[..., None, None] * K + b[..., None, None] * (K @ K)


def angle_deg(mats: np.ndarray) -> np.ndarray:
    """Rotation angle in degrees of ``(..., 3, 3)`` matrices, ``atan2(|vee(R − Rᵀ)|/2, (tr R − 1)/2)`` (accurate
    near 0° and near 180°, unlike ``arccos`` of the trace alone)."""
    m = np.asarray(mats, dtype=np.float64)
    s = 0.5 * np.sqrt(
        (m[..., 2, 1] - m[..., 1, 2]) ** 2 + (m[..., 0, 2] - m[..., 2, 0]) ** 2 + (m[..., 1, 0] - m[..., 0, 1]) ** 2
    )
    c = 0.5 * (np.trace(m, axis1=-2, axis2=-1) - 1)
    return np.degrees(np.arctan2(s, c))


def _rot_y(theta: np.ndarray) -> np.ndarray:
    """``(n, 3, 3)`` rotations by ``theta`` (radians) about the y axis."""
    c, s = np.cos(theta), np.sin(theta)
    m = np.zeros(theta.shape + (3, 3))
    m[..., 0, 0], m[..., 0, 2], m[..., 1, 1], m[..., 2, 0], m[..., 2, 2] = c, s, 1.0, -s, c
    return m


def upright_rotations(n: int, tilt_deg: float = 3.0, rng: np.random.Generator | int | None = None) -> np.ndarray:
    """``(n, 3, 3)`` ``cam_from_world`` of upright OpenCV cameras: a uniform yaw about the world vertical (the y
    axis; world up is ``-y``), then a small pitch and roll (rotation about the camera's x and z axes, each
    ``~ N(0, tilt_deg)``): ``R = exp([ρ, 0, ρ']ₓ) · Ry(yaw)``. The camera's y axis stays within a few degrees of
    the world's down direction ``+y``."""
    g = _rng(rng)
    yaw = g.uniform(-np.pi, np.pi, n)
    tilt = np.zeros((n, 3))
    tilt[:, 0] = g.normal(scale=np.radians(tilt_deg), size=n)
    tilt[:, 2] = g.normal(scale=np.radians(tilt_deg), size=n)
    return exp_so3(tilt) @ _rot_y(yaw)


# ------------------------------------------------------------------------------------------------ measurements
def _noise_rotvecs(n: int, noise_deg: float, noise_model: str, g: np.random.Generator) -> np.ndarray:
    if noise_model == "axis":
        axis = g.normal(size=(n, 3))
        axis /= np.linalg.norm(axis, axis=1, keepdims=True)
        return axis * g.normal(scale=np.radians(noise_deg), size=(n, 1))
    if noise_model == "isotropic":
        return g.normal(scale=np.radians(noise_deg), size=(n, 3))
    raise ValueError(f"noise_model: expected 'axis' or 'isotropic', got {noise_model!r}")


def _count(frac: float, total: int, name: str) -> int:
    if not 0.0 <= frac <= 1.0:
        raise ValueError(f"{name}: expected a fraction in [0, 1], got {frac!r}")
    return int(round(frac * total))


def _measure(
    edges: np.ndarray,
    truth: np.ndarray,
    noise_deg: float,
    outlier_frac: float,
    flip_frac: float,
    noise_model: str,
    g: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """Relative rotations for ``edges`` of the truth ``R_i``: kinds drawn as exact counts (``round(frac · E)``)
    on a random permutation of the edges, outliers first, then flips among the rest."""
    E = edges.shape[0]
    k_out = _count(outlier_frac, E, "outlier_frac")
    k_flip = _count(flip_frac, E, "flip_frac")
    if k_out + k_flip > E:
        raise ValueError(f"outlier_frac + flip_frac must be <= 1, got {outlier_frac} + {flip_frac}")
    if not (np.isfinite(noise_deg) and noise_deg >= 0):
        raise ValueError(f"noise_deg: expected a finite number >= 0, got {noise_deg!r}")
    perm = g.permutation(E)
    kind = np.zeros(E, dtype=np.int8)
    kind[perm[:k_out]] = OUTLIER
    kind[perm[k_out : k_out + k_flip]] = FLIP
    Ri, Rj = truth[edges[:, 0]], truth[edges[:, 1]]
    RiT = np.swapaxes(Ri, 1, 2)
    rel = Rj @ RiT
    fl = kind == FLIP
    if fl.any():
        rel[fl] = Rj[fl] @ F_VERTICAL @ RiT[fl]
    noisy = kind != OUTLIER
    if noise_deg > 0 and noisy.any():
        rel[noisy] = exp_so3(_noise_rotvecs(int(noisy.sum()), noise_deg, noise_model, g)) @ rel[noisy]
    out = kind == OUTLIER
    if out.any():
        rel[out] = random_rotations(int(out.sum()), g)
    return rel, kind


def _finish(n: int, edges: np.ndarray, truth: np.ndarray, rel: np.ndarray, kind: np.ndarray) -> ViewGraph:
    return ViewGraph(
        n_nodes=n,
        edges=edges.astype(np.int64),
        rel_mats=rel,
        rel_wxyz=to_wxyz(rel),
        truth_mats=truth,
        truth_wxyz=to_wxyz(truth),
        kind=kind,
    )


# ------------------------------------------------------------------------------------------------ graphs
def _extra_pairs(n: int, m: int, taken: np.ndarray, g: np.random.Generator) -> np.ndarray:
    """``m`` distinct unordered pair keys ``lo · n + hi`` (``lo < hi``) not in ``taken`` (sorted keys), uniform."""
    if m == 0:
        return np.zeros(0, dtype=np.int64)
    total = n * (n - 1) // 2
    if m > (total - taken.size) // 2:  # dense: enumerate the free pairs and choose
        lo, hi = np.triu_indices(n, 1)
        keys = lo.astype(np.int64) * n + hi
        keys = keys[~np.isin(keys, taken, assume_unique=True)]
        return g.choice(keys, size=m, replace=False)
    chosen = np.zeros(0, dtype=np.int64)
    while chosen.size < m:
        need = m - chosen.size
        k = int(need * 1.2) + 16
        a, b = g.integers(0, n, k), g.integers(0, n, k)
        keep = a != b
        lo, hi = np.minimum(a[keep], b[keep]), np.maximum(a[keep], b[keep])
        keys = lo.astype(np.int64) * n + hi
        keys = keys[~np.isin(keys, taken)]
        # first occurrence of each new key, in draw order (so the result does not depend on sorting)
        _, first = np.unique(keys, return_index=True)
        keys = keys[np.sort(first)]
        keys = keys[~np.isin(keys, chosen)][:need]
        chosen = np.concatenate([chosen, keys])
    return chosen


def random_graph(
    n_nodes: int,
    n_edges: int,
    noise_deg: float,
    outlier_frac: float = 0.0,
    flip_frac: float = 0.0,
    rng: np.random.Generator | int | None = None,
    *,
    noise_model: str = "axis",
    tilt_deg: float = 3.0,
) -> ViewGraph:
    """A connected random view graph with ground truth.

    Structure: a random spanning tree (node ``perm[k]`` attaches to a uniformly chosen earlier ``perm[k']``, a random
    recursive tree) plus ``n_edges − (n_nodes − 1)`` distinct extra pairs drawn uniformly from the remaining ones;
    the edges are then shuffled and each is given a random direction.

    Truth: ``cam_from_world`` uniform on SO(3), or, when ``flip_frac > 0``, upright cameras (a uniform yaw about
    the world vertical, world up = ``-y``, with pitch and roll ``~ N(0, tilt_deg)``; see :func:`upright_rotations`),
    since a flip about the vertical only means something for them.

    Measurements on edge ``(i, j)``: inliers ``exp([n]ₓ) · R_j R_iᵀ``; flips ``exp([n]ₓ) · R_j F R_iᵀ`` with
    ``F = diag(−1, 1, −1)`` (180° about the world vertical); outliers uniform random rotations. The noise ``n``
    is, with ``noise_model="axis"`` (default), a uniformly random axis times an angle ``~ N(0, noise_deg)``
    degrees (so the median noise angle is ≈ 0.674 · noise_deg); with ``"isotropic"``, a rotation vector with
    per-axis ``N(0, noise_deg²)`` (median angle ≈ 1.54 · noise_deg). Exactly ``round(outlier_frac · E)`` outliers
    and ``round(flip_frac · E)`` flips, on random edges (tree edges included).

    Args:
        n_nodes: ``N >= 2``. n_edges: ``N − 1 <= E <= N (N − 1) / 2``. noise_deg: degrees, ``>= 0``.
        outlier_frac, flip_frac: fractions of the edges, ``outlier_frac + flip_frac <= 1``.
        rng: a numpy Generator or a seed.

    Returns:
        :class:`ViewGraph`.
    """
    g = _rng(rng)
    n, m = int(n_nodes), int(n_edges)
    if n < 2:
        raise ValueError(f"n_nodes: expected >= 2, got {n_nodes!r}")
    if not n - 1 <= m <= n * (n - 1) // 2:
        raise ValueError(f"n_edges: a connected graph of {n} nodes has {n - 1} to {n * (n - 1) // 2} edges, got {m}")
    truth = upright_rotations(n, tilt_deg, g) if flip_frac > 0 else random_rotations(n, g)
    perm = g.permutation(n)
    parent = perm[(g.random(n - 1) * np.arange(1, n)).astype(np.int64)]
    child = perm[1:]
    lo, hi = np.minimum(parent, child), np.maximum(parent, child)
    tree = np.sort(lo.astype(np.int64) * n + hi)
    extra = _extra_pairs(n, m - (n - 1), tree, g)
    keys = np.concatenate([tree, extra])[g.permutation(m)]
    edges = np.stack([keys // n, keys % n], axis=1)
    swap = g.random(m) < 0.5
    edges[swap] = edges[swap][:, ::-1]
    rel, kind = _measure(edges, truth, noise_deg, outlier_frac, flip_frac, noise_model, g)
    return _finish(n, edges, truth, rel, kind)


def path_graph(
    n_cams: int = 10000,
    links: int = 5,
    n_loops: int = 1000,
    noise_deg: float = 2.0,
    outlier_frac: float = 0.1,
    rng: np.random.Generator | int | None = None,
    *,
    flip_frac: float = 0.0,
    min_loop_gap: int = 50,
    turn_deg: float = 1.0,
    smooth: float = 0.98,
    noise_model: str = "axis",
) -> ViewGraph:
    """Cameras along a smooth trajectory (a video or a drive) with sequential edges and a few loop closures.

    Orientation: a smooth random walk. The body angular velocity ``ω_k`` (rad / frame) is an AR(1) process,
    ``ω_{k+1} = a ω_k + √(1 − a²) σ ξ_k`` with ``a = smooth``, ``σ = turn_deg`` (per axis, degrees / frame) and
    ``ξ_k ~ N(0, I)``; the camera turns by it in its own frame, ``world_from_cam_{k+1} = world_from_cam_k ·
    exp([ω_k]ₓ)``, i.e. ``R_{k+1} = exp(−[ω_k]ₓ) R_k`` for ``R = cam_from_world``; ``R_0`` uniform.

    Edges: ``(i, i + d)`` for ``d = 1 .. links`` (directed forward along the path), then ``n_loops`` distinct loop
    closures between uniformly random pairs with ``|i − j| > min_loop_gap``, each in a random direction. Same
    measurement model as :func:`random_graph` (noise, ``outlier_frac`` of all edges random, optional flips).

    Returns:
        :class:`ViewGraph` with the sequential edges first (in path order) and the loop closures after them.
    """
    g = _rng(rng)
    n, L = int(n_cams), int(links)
    if n < 2 or L < 1:
        raise ValueError(f"n_cams >= 2 and links >= 1 expected, got {n_cams!r}, {links!r}")
    if not 0.0 <= smooth < 1.0:
        raise ValueError(f"smooth: expected a number in [0, 1), got {smooth!r}")
    sig = np.radians(turn_deg)
    xi = g.normal(size=(n - 1, 3))
    omega = np.empty((n - 1, 3))
    w = g.normal(scale=sig, size=3)
    c = np.sqrt(1 - smooth**2) * sig
    for k in range(n - 1):
        omega[k] = w
        w = smooth * w + c * xi[k]
    steps = exp_so3(-omega)
    truth = np.empty((n, 3, 3))
    truth[0] = random_rotations(1, g)[0]
    for k in range(n - 1):
        truth[k + 1] = steps[k] @ truth[k]
    # re-orthonormalise the accumulated product (drift from 10^4 products is ~1e-12, but keep it exact)
    u, _, vt = np.linalg.svd(truth)
    truth = u @ vt
    seq = [np.stack([np.arange(n - d), np.arange(d, n)], axis=1) for d in range(1, min(L, n - 1) + 1)]
    seq_e = np.concatenate(seq)
    seq_e = seq_e[np.lexsort((seq_e[:, 1], seq_e[:, 0]))]
    loops = np.zeros((0, 2), dtype=np.int64)
    if n_loops > 0:
        if n - 1 <= min_loop_gap:
            raise ValueError(f"n_loops > 0 needs n_cams > min_loop_gap + 1, got {n} cameras, gap {min_loop_gap}")
        possible = (n - min_loop_gap - 1) * (n - min_loop_gap) // 2
        if n_loops > possible:
            raise ValueError(f"n_loops: only {possible} pairs are more than {min_loop_gap} apart, asked {n_loops}")
        keys = np.zeros(0, dtype=np.int64)
        while keys.size < n_loops:
            k = 2 * (n_loops - keys.size) + 16
            a, b = g.integers(0, n, k), g.integers(0, n, k)
            ok = np.abs(a - b) > min_loop_gap
            new = np.minimum(a[ok], b[ok]).astype(np.int64) * n + np.maximum(a[ok], b[ok])
            new = new[~np.isin(new, keys)]
            _, first = np.unique(new, return_index=True)
            keys = np.concatenate([keys, new[np.sort(first)][: n_loops - keys.size]])
        loops = np.stack([keys // n, keys % n], axis=1)
        swap = g.random(n_loops) < 0.5
        loops[swap] = loops[swap][:, ::-1]
    edges = np.concatenate([seq_e, loops]).astype(np.int64)
    rel, kind = _measure(edges, truth, noise_deg, outlier_frac, flip_frac, noise_model, g)
    return _finish(n, edges, truth, rel, kind)


# ------------------------------------------------------------------------------------------------ evaluation
def _as_mats(x: np.ndarray) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 2 and a.shape[1] == 4:
        out = np.full((a.shape[0], 3, 3), np.nan)
        ok = np.isfinite(a).all(axis=1)
        out[ok] = to_mats(a[ok])
        return out
    if a.ndim == 3 and a.shape[1:] == (3, 3):
        return a
    raise ValueError(f"expected (N, 4) quaternions [w, x, y, z] or (N, 3, 3) matrices, got shape {a.shape}")


def _proj_so3(M: np.ndarray) -> np.ndarray:
    u, _, vt = np.linalg.svd(M)
    d = np.sign(np.linalg.det(u @ vt))
    return u @ np.diag([1.0, 1.0, d if d != 0 else 1.0]) @ vt


def gauge_errors_deg(est: np.ndarray, truth_mats: np.ndarray) -> np.ndarray:
    """Per-node rotation errors in degrees after the best global rotation between estimate and truth.

    With ``est_i ≈ truth_i S`` (``S`` the unknown world-frame gauge), ``S = proj_SO3(Σ truth_iᵀ est_i)`` (the
    closed-form chordal alignment, by SVD), ``err_i = angle(est_i Sᵀ truth_iᵀ)``. The alignment is then re-done
    on the nodes whose error is at most the median, so a few badly placed nodes do not pull it, and the errors of
    every node are reported against that second ``S``.

    Args:
        est: ``(N, 3, 3)`` ``cam_from_world`` matrices or ``(N, 4)`` quaternions ``[w, x, y, z]`` in any gauge.
            Rows with a NaN (nodes a solver did not place) are left out of the alignment and reported as NaN.
        truth_mats: ``(N, 3, 3)`` true ``cam_from_world``.

    Returns:
        ``(N,)`` float degrees (NaN for unsolved nodes).
    """
    E = _as_mats(est)
    T = np.asarray(truth_mats, dtype=np.float64)
    if T.shape != E.shape:
        raise ValueError(f"truth_mats: expected shape {E.shape}, got {T.shape}")
    ok = np.isfinite(E).all(axis=(1, 2))
    err = np.full(E.shape[0], np.nan)
    if not ok.any():
        return err
    Ek, Tk = E[ok], T[ok]
    S = _proj_so3(np.einsum("nji,njk->ik", Tk, Ek))
    e = angle_deg(Ek @ S.T @ np.swapaxes(Tk, 1, 2))
    good = e <= np.median(e)
    S = _proj_so3(np.einsum("nji,njk->ik", Tk[good], Ek[good]))
    err[ok] = angle_deg(Ek @ S.T @ np.swapaxes(Tk, 1, 2))
    return err


def edge_residuals_deg(est: np.ndarray, edges: np.ndarray, rel_mats: np.ndarray) -> np.ndarray:
    """``(E,)`` edge residual angles in degrees, ``|log(R_j R_iᵀ Q_eᵀ)|``, of a solution ``est`` (``(N, 3, 3)``
    ``cam_from_world`` or ``(N, 4)`` ``[w, x, y, z]``, any gauge) against the measured ``Q_e = rel_mats[e]`` of
    edges ``(i, j)``. NaN where either end is unsolved."""
    R = _as_mats(est)
    e = np.asarray(edges)
    Q = np.asarray(rel_mats, dtype=np.float64)
    return angle_deg(R[e[:, 1]] @ np.swapaxes(R[e[:, 0]], 1, 2) @ np.swapaxes(Q, 1, 2))
