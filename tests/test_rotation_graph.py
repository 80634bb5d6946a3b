"""Tests of posekit.graph.rotation_graph: rotation averaging over a view graph."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from posekit import graph as G
from posekit import quat as Q
from posekit.errors import PosekitError
from posekit.graph import RotationGraphResult, rotation_graph
from posekit.synth import aligned_rotation_errors, random_view_graph

DEG = np.pi / 180


def make_graph(rng, n=200, m=1000, noise_deg=0.0, outlier_frac=0.0):
    """:func:`posekit.synth.random_view_graph` as a tuple: edges, relative quats, R (``cam_i_from_world``),
    outlier mask."""
    g = random_view_graph(n, m, noise_deg, outlier_frac, rng)
    return g.edges, g.relative_quats, g.cam_from_world, g.outliers


def test_noisy_graph_with_outliers_200_nodes_1000_edges():
    rng = np.random.default_rng(0)
    e, rel, R, out = make_graph(rng, noise_deg=2.0, outlier_frac=0.1)
    res = rotation_graph(e, rel)
    assert isinstance(res, RotationGraphResult)
    assert res.cam_from_ref.shape == (200, 4) and res.chordal_init.shape == (200, 4)
    assert res.residuals_rad.shape == (1000,) and res.inlier_mask.dtype == bool
    assert res.converged and 1 <= res.iterations <= 200
    err = aligned_rotation_errors(res.cam_from_ref, R)
    assert np.median(err) < 1.0 * DEG, np.median(err) / DEG
    # the robust refinement beats the (outlier-sensitive) chordal initialisation
    assert np.median(err) < np.median(aligned_rotation_errors(res.chordal_init, R))
    # outlier edges are found
    assert np.mean(res.inlier_mask == ~out) > 0.95
    # node 0 is the reference; outputs are canonical unit quaternions
    assert np.allclose(res.cam_from_ref[0], [1, 0, 0, 0], atol=1e-12)
    assert np.all(res.cam_from_ref[:, 0] >= 0)
    assert np.allclose(np.linalg.norm(res.cam_from_ref, axis=1), 1, atol=1e-12)


def test_exact_graph_recovers_cam_from_ref():
    rng = np.random.default_rng(1)
    e, rel, R, _ = make_graph(rng, n=30, m=80)
    res = rotation_graph(e, rel)
    expect = Q.multiply(R, Q.conjugate(R[0]))  # cam_from_ref[i] = R_i R_0⁻¹
    assert np.max(Q.angle_between(res.cam_from_ref, expect)) < 1e-9
    assert np.max(Q.angle_between(res.chordal_init, expect)) < 1e-9
    assert np.max(res.residuals_rad) < 1e-9 and res.inlier_mask.all()


def test_tree_and_direction_conventions():
    """Three cameras on a path 0 -> 1 <- 2: edge (i, j) carries cam_j_from_cam_i."""
    rng = np.random.default_rng(2)
    R = Q.random(3, rng)
    e = np.array([[0, 1], [2, 1]])
    rel = Q.multiply(R[e[:, 1]], Q.conjugate(R[e[:, 0]]))
    res = rotation_graph(e, rel)
    assert np.max(Q.angle_between(res.cam_from_ref, Q.multiply(R, Q.conjugate(R[0])))) < 1e-12
    # the inverse reading must not fit
    bad = rotation_graph(e, Q.conjugate(rel))
    assert np.max(Q.angle_between(bad.cam_from_ref, Q.multiply(R, Q.conjugate(R[0])))) > 1e-3


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_edge_reversal_sign_and_order_invariance(seed):
    rng = np.random.default_rng(seed)
    e, rel, _, _ = make_graph(rng, n=12, m=30, noise_deg=3.0, outlier_frac=0.1)
    w = rng.uniform(0.5, 2.0, len(e))
    base = rotation_graph(e, rel, w, tol=1e-11, scale=5 * DEG)
    # reversing some edges (and inverting their rotation), flipping signs and shuffling edges changes nothing
    rev = rng.random(len(e)) < 0.5
    e2, rel2 = e.copy(), rel.copy()
    e2[rev] = e2[rev][:, ::-1]
    rel2[rev] = -Q.conjugate(rel2[rev])
    p = rng.permutation(len(e))
    other = rotation_graph(e2[p], rel2[p], w[p], tol=1e-11, scale=5 * DEG)
    assert np.max(Q.angle_between(other.cam_from_ref, base.cam_from_ref)) < 1e-8
    assert np.allclose(other.residuals_rad, base.residuals_rad[p], atol=1e-8)



def test_edge_order_and_direction_move_the_fitted_scale_only_a_little():
    """With the fitted scale, the scale's stages stop at an RMS step of 1e-4 rad, so the order of the sums moves
    the fitted scale (and with it the answer) a little; on a graph whose every node is well supported, by far less
    than the noise."""
    rng = np.random.default_rng(9)
    e, rel, _, _ = make_graph(rng, n=200, m=1500, noise_deg=2.0, outlier_frac=0.2)
    auto = rotation_graph(e, rel)
    rev = rng.random(len(e)) < 0.5
    e2, rel2 = e.copy(), rel.copy()
    e2[rev] = e2[rev][:, ::-1]
    rel2[rev] = -Q.conjugate(rel2[rev])
    p = rng.permutation(len(e))
    other = rotation_graph(e2[p], rel2[p])
    assert np.max(Q.angle_between(other.cam_from_ref, auto.cam_from_ref)) < 1e-4
    assert other.scale_rad == pytest.approx(auto.scale_rad, rel=1e-3)


def test_world_frame_does_not_matter_and_reference_is_node_0():
    rng = np.random.default_rng(7)
    e, rel, R, _ = make_graph(rng, n=15, m=40, noise_deg=2.0)
    base = rotation_graph(e, rel, scale=5 * DEG)  # a fixed scale: the default depends on the anchored chordal init
    # R_i -> R_i G (another world frame) leaves every relative rotation unchanged: check the data generator
    G = Q.random((), rng)
    RG = Q.multiply(R, G)
    rel_g = Q.multiply(RG[e[:, 1]], Q.conjugate(RG[e[:, 0]]))
    clean = Q.multiply(R[e[:, 1]], Q.conjugate(R[e[:, 0]]))
    assert np.max(Q.angle_between(rel_g, clean)) < 1e-12
    # ... and the solver on the re-framed noisy input (the same noise on RG's relative rotations) gives the same
    # cam_from_ref (relative to camera 0, which no world frame changes)
    noise = Q.multiply(rel, Q.conjugate(clean))
    reframed = rotation_graph(e, Q.multiply(noise, rel_g), scale=5 * DEG)
    assert np.max(Q.angle_between(reframed.cam_from_ref, base.cam_from_ref)) < 1e-9
    # a change of the camera frame (every R_i -> C R_i, so Q_e -> C Q_e C*) conjugates the result: the chordal
    # cost and the residual angles are invariant under it
    C = Q.random((), rng)
    conj = rotation_graph(e, Q.multiply(Q.multiply(C, rel), Q.conjugate(C)), scale=5 * DEG)
    expect_c = Q.multiply(Q.multiply(C, base.cam_from_ref), Q.conjugate(C))
    assert np.max(Q.angle_between(conj.cam_from_ref, expect_c)) < 1e-8
    # the answer is not the trivial one: the noise moved it off the truth, the check above is finer than that
    truth = Q.multiply(R, Q.conjugate(R[0]))
    assert np.max(Q.angle_between(base.cam_from_ref, truth)) > 100 * 1e-8
    # relabelling nodes 0 <-> 3 re-expresses the result in camera 3's frame
    swap = np.arange(15)
    swap[[0, 3]] = [3, 0]
    other = rotation_graph(swap[e], rel, scale=5 * DEG)
    expect = Q.multiply(base.cam_from_ref, Q.conjugate(base.cam_from_ref[3]))[swap.argsort()]
    assert np.max(Q.angle_between(other.cam_from_ref, expect)) < 1e-8


@pytest.mark.parametrize("shape", ["random", "path"])
def test_conjugate_gradient_path_matches_the_sparse_factor(monkeypatch, shape):
    """The two linear solvers (sparse Cholesky with factor reuse; block-Jacobi conjugate gradients) give one
    answer."""
    rng = np.random.default_rng(3)
    if shape == "random":
        e, rel, R, _ = make_graph(rng, n=60, m=240, noise_deg=2.0, outlier_frac=0.1)
    else:  # a chain with a few loop closures: the factor has little fill
        n = 120
        R = Q.random(n, rng)
        e = np.array([(i, i + k) for i in range(n) for k in (1, 2) if i + k < n] + [(3, 90), (10, 70), (40, 110)])
        rel = Q.multiply(Q.from_rotvec(rng.normal(scale=0.02, size=(len(e), 3))),
                         Q.multiply(R[e[:, 1]], Q.conjugate(R[e[:, 0]])))
    used = []
    orig = G._System.__init__

    def spy(self, *args):
        orig(self, *args)
        used.append(self.sym is not None)

    monkeypatch.setattr(G._System, "__init__", spy)
    auto = rotation_graph(e, rel, tol=1e-9, scale=3 * DEG, max_iter=400)
    assert used[0]  # small or chain-like: the factor is cheap
    monkeypatch.setattr(G, "_DIRECT_FLOPS_PER_NNZ", 1e30)
    direct = rotation_graph(e, rel, tol=1e-9, scale=3 * DEG, max_iter=400)
    monkeypatch.setattr(G, "_DIRECT_FLOPS_PER_NNZ", -1.0)
    pcg = rotation_graph(e, rel, tol=1e-9, scale=3 * DEG, max_iter=400)
    assert used[1:] == [True, False]
    assert np.max(Q.angle_between(pcg.chordal_init, direct.chordal_init)) < 1e-7
    # both stop at an RMS step of 1e-9 rad: the solutions agree to well within a microradian
    assert np.max(Q.angle_between(pcg.cam_from_ref, direct.cam_from_ref)) < 1e-6
    assert np.max(Q.angle_between(auto.cam_from_ref, direct.cam_from_ref)) < 1e-6
    assert direct.converged and pcg.converged


def test_solver_choice_follows_the_factor_fill():
    """A long chain with loop closures is factored (conjugate gradients crawl on it); a random graph of
    2,000 nodes / 20,000 edges, whose factor fills in, is left to conjugate gradients."""
    rng = np.random.default_rng(8)
    n = 10_000
    chain = np.array([(i, i + k) for k in range(1, 6) for i in range(n - k)])
    loops = rng.integers(0, n, size=(1000, 2))
    loops = loops[np.abs(loops[:, 0] - loops[:, 1]) > 50]
    e = np.concatenate([chain, loops])
    u = np.arange(n) - 1  # node 0 fixed
    assert G._System(n - 1, u, e[:, 0], e[:, 1]).sym is not None
    g = random_view_graph(2000, 20_000, rng=rng)
    u = np.arange(2000) - 1
    assert G._System(1999, u, g.edges[:, 0], g.edges[:, 1]).sym is None


def test_weights_zero_edge_is_ignored_and_huber_loss():
    rng = np.random.default_rng(4)
    e, rel, R, _ = make_graph(rng, n=20, m=60, noise_deg=1.0)
    rel_bad = rel.copy()
    rel_bad[5] = Q.random((), rng)
    w = np.ones(60)
    w[5] = 0.0
    a = rotation_graph(e, rel_bad, w)
    keep = np.arange(60) != 5
    b = rotation_graph(e[keep], rel[keep], n_nodes=20)
    assert np.max(Q.angle_between(a.cam_from_ref, b.cam_from_ref)) < 1e-8
    assert not a.inlier_mask[5]
    h = rotation_graph(e, rel, loss="huber", scale=2 * DEG)
    assert h.converged and np.median(aligned_rotation_errors(h.cam_from_ref, R)) < 1 * DEG


def test_non_convergence_is_reported():
    rng = np.random.default_rng(5)
    e, rel, _, _ = make_graph(rng, n=20, m=60, noise_deg=3.0, outlier_frac=0.2)
    res = rotation_graph(e, rel, max_iter=1, tol=1e-14, scale=3 * DEG)
    assert not res.converged and res.iterations >= 1


def test_errors():
    rng = np.random.default_rng(6)
    e, rel, _, _ = make_graph(rng, n=6, m=8)
    with pytest.raises(PosekitError, match=r"edges: self-loop in edge 1: \[2, 2\]"):
        rotation_graph([[0, 1], [2, 2]], Q.random(2, rng))
    with pytest.raises(PosekitError, match=r"edges: node index out of range in edge 0: \[0, 6\] \(n_nodes = 6\)"):
        rotation_graph([[0, 6]], Q.random(1, rng), n_nodes=6)
    with pytest.raises(PosekitError, match=r"edges: negative node index in edge 0"):
        rotation_graph([[-1, 0]], Q.random(1, rng))
    with pytest.raises(PosekitError, match=r"edges: expected an integer array of shape \(E, 2\)"):
        rotation_graph(np.zeros((3, 3), dtype=int), Q.random(3, rng))
    with pytest.raises(PosekitError, match=r"edges: the graph has no edges"):
        rotation_graph(np.zeros((0, 2), dtype=int), np.zeros((0, 4)))
    with pytest.raises(PosekitError, match=r"edges: expected integer node indices"):
        rotation_graph(np.array([[0, 1.5]]), Q.random(1, rng))
    with pytest.raises(PosekitError, match=r"relative_quats: expected shape \(8, 4\), one per edge"):
        rotation_graph(e, rel[:7])
    bad = rel.copy()
    bad[3] = 0.0
    with pytest.raises(PosekitError, match=r"relative_quats: edge 3 has a zero or non-finite quaternion"):
        rotation_graph(e, bad)
    bad[3] = np.nan
    with pytest.raises(PosekitError, match=r"relative_quats: edge 3 has a zero or non-finite"):
        rotation_graph(e, bad)
    with pytest.raises(PosekitError, match=r"weights: expected shape \(8,\), one per edge"):
        rotation_graph(e, rel, weights=np.ones(7))
    with pytest.raises(PosekitError, match=r"weights: must be non-negative"):
        rotation_graph(e, rel, weights=-np.ones(8))
    with pytest.raises(PosekitError, match=r"n_nodes: expected a positive integer"):
        rotation_graph(e, rel, n_nodes=0)
    with pytest.raises(PosekitError, match=r"loss: .*'l2'"):
        rotation_graph(e, rel, loss="l2")
    with pytest.raises(PosekitError, match=r"scale: expected a positive number"):
        rotation_graph(e, rel, scale=0.0)
    with pytest.raises(PosekitError, match=r"max_iter: expected a positive integer"):
        rotation_graph(e, rel, max_iter=0)


# ---------------------------------------------------------------------------------------------- the generator
def _connected(n: int, edges: np.ndarray) -> bool:
    return len(G.connected_components(n, edges[:, 0], edges[:, 1])) == 1


def test_random_view_graph_noise_free_is_exact_and_connected():
    rng = np.random.default_rng(60)
    g = random_view_graph(40, 120, rng=rng)
    assert g.edges.shape == (120, 2) and g.relative_quats.shape == (120, 4) and g.cam_from_world.shape == (40, 4)
    assert len({tuple(sorted(e)) for e in g.edges.tolist()}) == 120 and (g.edges[:, 0] != g.edges[:, 1]).all()
    assert _connected(40, g.edges) and not g.outliers.any()
    R = g.cam_from_world
    expected = Q.multiply(R[g.edges[:, 1]], Q.conjugate(R[g.edges[:, 0]]))
    assert Q.angle_between(g.relative_quats, expected).max() < 1e-12
    assert (g.relative_quats[:, 0] < 0).any() and (g.relative_quats[:, 0] > 0).any()  # random signs
    # the smallest graph: a spanning tree
    tree = random_view_graph(10, 9, rng=rng)
    assert _connected(10, tree.edges)


def test_random_view_graph_noise_and_outliers_are_as_asked():
    rng = np.random.default_rng(61)
    g = random_view_graph(300, 3000, noise_deg=2.0, outlier_fraction=0.2, rng=rng)
    R = g.cam_from_world
    ang = Q.angle_between(g.relative_quats, Q.multiply(R[g.edges[:, 1]], Q.conjugate(R[g.edges[:, 0]])))
    assert abs(g.outliers.mean() - 0.2) < 0.03
    rms = np.sqrt(np.mean(ang[~g.outliers] ** 2)) / DEG
    assert 1.9 < rms < 2.1
    assert np.median(ang[g.outliers]) > 60 * DEG  # uniformly random rotations


def test_aligned_rotation_errors_ignore_the_global_rotation_and_a_few_bad_nodes():
    rng = np.random.default_rng(62)
    g = random_view_graph(50, 150, rng=rng)
    G = Q.random((), rng)
    est = Q.multiply(g.cam_from_world, G) * rng.choice([-1.0, 1.0], size=(50, 1))
    assert g.errors(est).max() < 1e-12
    bad = est.copy()
    bad[:5] = Q.multiply(bad[:5], Q.from_axis_angle(np.array([0.0, 0.0, 1.0]), np.deg2rad(30.0)))
    err = aligned_rotation_errors(bad, g.cam_from_world)
    np.testing.assert_allclose(err[:5], np.deg2rad(30.0), atol=1e-9)
    assert err[5:].max() < 1e-9
    with pytest.raises(PosekitError, match=r"expected two \(N, 4\) arrays of one shape, got \(50, 4\) and \(49, 4\)"):
        aligned_rotation_errors(est, g.cam_from_world[:49])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n_nodes": 1, "n_edges": 1}, r"n_nodes: expected an integer >= 2, got 1"),
        ({"n_nodes": 10, "n_edges": 8}, r"n_edges: a connected graph of 10 nodes has 9 to 45 edges, got 8"),
        ({"n_nodes": 10, "n_edges": 46}, r"has 9 to 45 edges, got 46"),
        ({"n_nodes": 10.0, "n_edges": 20}, r"n_nodes: expected an integer"),
        ({"noise_deg": -1.0}, r"noise_deg: expected a finite number >= 0, got -1\.0"),
        ({"outlier_fraction": 1.5}, r"outlier_fraction: expected a number in \[0, 1\], got 1\.5"),
        ({"outlier_fraction": "0.1"}, r"outlier_fraction: expected a number in \[0, 1\], got '0\.1'"),
        ({"noise_deg": float("nan")}, r"noise_deg: expected a finite number >= 0, got nan"),
    ],
)
def test_random_view_graph_bad_arguments(kwargs, match):
    with pytest.raises(PosekitError, match=match):
        random_view_graph(**kwargs)
