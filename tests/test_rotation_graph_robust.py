"""rotation_graph on inputs posekit did not make: graphs from ``scripts/_graph_gen.py`` (pure numpy, no code shared
with ``posekit.synth``), the real 1DSfM Madrid Metropolis view graph, and COLMAP's averager in the same run."""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from posekit import quat as Q
from posekit.errors import PosekitError
from posekit.graph import GraphWarning, rotation_graph
from posekit.io.viewgraph import read_1dsfm

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "scripts"))
import _colmap_ra as CR  # noqa: E402
import _graph_gen as GG  # noqa: E402

DATA = Path(__file__).resolve().parent / "data"
DEG = np.pi / 180


def _median_err(res, g) -> float:
    return float(np.nanmedian(GG.gauge_errors_deg(res.cam_from_ref, g.truth_mats)))


# ---------------------------------------------------------------------------------------------- robustness
@pytest.mark.parametrize(
    ("outliers", "flips", "limit_deg", "seed"),
    [(0.0, 0.0, 0.5, 11), (0.3, 0.0, 0.6, 12), (0.5, 0.0, 1.5, 13), (0.0, 0.2, 1.0, 14)],
)
def test_random_2000_nodes_20000_edges_with_outliers_and_flips(outliers, flips, limit_deg, seed):
    """The issue's random graphs, default call: 2° noise with 0 %, 30 %, 50 % uniform outliers and 20 % edges
    turned 180° about the vertical (what repeated facades give)."""
    g = GG.random_graph(2000, 20_000, 2.0, outliers, flip_frac=flips, rng=seed)
    res = rotation_graph(g.edges, g.rel_wxyz)
    assert _median_err(res, g) <= limit_deg
    # the classification finds the bad edges: almost every inlier kept, almost every outlier or flip rejected
    good = g.kind == 0
    assert res.inlier_mask[good].mean() > 0.9
    if not good.all():
        assert (~res.inlier_mask[~good]).mean() > 0.99
    # per-edge residuals in degrees come with the result
    np.testing.assert_allclose(res.residuals_deg, np.degrees(res.residuals_rad))
    assert res.solved.all() and res.component_sizes == (2000,)


def test_the_fitted_scale_does_not_grow_with_the_outliers():
    sig = []
    for frac, seed in [(0.0, 21), (0.3, 22), (0.5, 23)]:
        g = GG.random_graph(1000, 10_000, 2.0, frac, rng=seed, noise_model="isotropic")
        res = rotation_graph(g.edges, g.rel_wxyz)
        sig.append(res.noise_rad)
        assert res.scale_rad == pytest.approx(2 * res.noise_rad)
        assert res.inlier_threshold_rad == pytest.approx(np.sqrt(11.344866730144373) * res.noise_rad)
    sig = np.degrees(sig)
    # the residuals' per-axis spread is about the noise (2°) less the fit's degrees of freedom
    assert np.all((sig > 1.6) & (sig < 2.2)), sig
    assert sig.max() / sig.min() < 1.1, sig


def test_path_of_cameras_with_loop_closures():
    g = GG.path_graph(2000, 5, 200, 2.0, 0.1, rng=31)
    res = rotation_graph(g.edges, g.rel_wxyz)
    assert _median_err(res, g) < 1.0
    assert res.converged


# ---------------------------------------------------------------------------------------------- a real graph
def test_madrid_metropolis_matches_colmap_in_the_same_run():
    """1DSfM's Madrid Metropolis (394 real photos, 23,784 pairs): posekit's default call lands within 0.5° (median
    over nodes) of COLMAP's averager, and fits at least 95 % of COLMAP's share of edges within 5°."""
    vg = read_1dsfm(DATA / "1dsfm_madrid" / "EGs.txt")
    assert vg.n_nodes == 394 and vg.n_edges == 23_784
    rel_m = Q.to_matrix(vg.relative_quats)
    colmap, _ = CR.colmap_rotation_averaging(vg.n_nodes, vg.edges, rel_m)
    assert np.isfinite(colmap).all()
    res = rotation_graph(vg.edges, vg.relative_quats)
    ours = Q.to_matrix(res.cam_from_ref)
    apart = GG.gauge_errors_deg(ours, colmap)
    assert np.median(apart) <= 0.5, np.median(apart)

    def within_5(R):
        return float(np.mean(GG.edge_residuals_deg(R, vg.edges, rel_m) <= 5.0))

    assert within_5(ours) >= 0.95 * within_5(colmap)
    assert 0.35 < within_5(colmap) < 0.45  # COLMAP's own figure on this graph: 40.4 %
    assert res.solved.all() and res.converged
    # the same bits on a second call: no choice inside depends on timings or on the machine's load
    again = rotation_graph(vg.edges, vg.relative_quats)
    assert np.array_equal(again.cam_from_ref, res.cam_from_ref) and again.iterations == res.iterations


# ---------------------------------------------------------------------------------------------- what graphs carry
def test_match_counts_as_weights_pull_the_solution_to_the_well_supported_edges():
    """Half the edges are noisy (3° per axis), half precise (0.5°): both within the robust core, so only the weights
    (inverse variances, as match counts scale) can tell them apart, and they help."""
    rng = np.random.default_rng(41)
    g = GG.random_graph(200, 2000, 0.0, rng=rng)
    noisy = rng.random(g.edges.shape[0]) < 0.5
    sig = np.where(noisy, np.radians(3.0), np.radians(0.5))
    rel = GG.to_wxyz(GG.exp_so3(rng.normal(size=(g.edges.shape[0], 3)) * sig[:, None]) @ g.rel_mats)
    plain = rotation_graph(g.edges, rel)
    weighted = rotation_graph(g.edges, rel, weights=1.0 / sig**2)
    e_plain = np.median(GG.gauge_errors_deg(plain.cam_from_ref, g.truth_mats))
    e_weighted = np.median(GG.gauge_errors_deg(weighted.cam_from_ref, g.truth_mats))
    assert e_weighted < 0.8 * e_plain, (e_weighted, e_plain)
    # only the ratios matter
    scaled = rotation_graph(g.edges, rel, weights=1e6 / sig**2)
    assert np.max(Q.angle_between(scaled.cam_from_ref, weighted.cam_from_ref)) < 1e-9


def test_information_matrices_weigh_the_axes_of_each_relative_rotation():
    """Each edge is precise about two axes and poor (6°) about a third, a different one per edge (in camera j's
    frame); its information matrix says so, and using it beats the isotropic solve."""
    rng = np.random.default_rng(42)
    g = GG.random_graph(150, 1500, 0.0, rng=rng)
    m = g.edges.shape[0]
    axes = GG.random_rotations(m, rng)  # columns: the edge's axes in camera j's frame
    sig = np.radians([6.0, 0.3, 0.3])
    eps_local = rng.normal(size=(m, 3)) * sig
    eps = np.einsum("eab,eb->ea", axes, eps_local)
    rel = GG.exp_so3(eps) @ g.rel_mats  # a left perturbation: camera j's frame
    info = np.einsum("eab,b,ecb->eac", axes, 1.0 / sig**2, axes)
    iso = rotation_graph(g.edges, GG.to_wxyz(rel))
    aniso = rotation_graph(g.edges, GG.to_wxyz(rel), information=info)
    e_iso = np.median(GG.gauge_errors_deg(iso.cam_from_ref, g.truth_mats))
    e_aniso = np.median(GG.gauge_errors_deg(aniso.cam_from_ref, g.truth_mats))
    assert e_aniso < 0.5 * e_iso, (e_aniso, e_iso)
    # the information read in the wrong frame (camera i's) helps less than in the right one
    Rrel = g.rel_mats
    info_i = np.einsum("eba,ebc,ecd->ead", Rrel, info, Rrel)
    wrong = rotation_graph(g.edges, GG.to_wxyz(rel), information=info_i)
    assert e_aniso < np.median(GG.gauge_errors_deg(wrong.cam_from_ref, g.truth_mats))


def test_known_rotations_fix_the_frame_and_solve_every_component_that_holds_one():
    rng = np.random.default_rng(43)
    a = GG.random_graph(60, 300, 1.0, rng=rng)
    b = GG.random_graph(40, 200, 1.0, rng=rng)
    edges = np.concatenate([a.edges, b.edges + 60])
    rel = np.concatenate([a.rel_wxyz, b.rel_wxyz])
    truth = np.concatenate([a.truth_wxyz, b.truth_wxyz])
    known = {3: truth[3], 17: truth[17], 70: truth[70]}
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # both components hold a known rotation: nothing left unsolved
        res = rotation_graph(edges, rel, known_rotations=known)
    assert res.ref_node is None and res.solved.all()
    # no gauge: the result is in the known rotations' (world) frame, with the known ones exact
    err = np.degrees(Q.angle_between(res.cam_from_ref, truth))
    assert np.median(err) < 1.0 and err[[3, 17, 70]].max() < 1e-9
    # the same as a pair of arrays; a component without one is left unsolved, with a warning
    with pytest.warns(GraphWarning, match=r"components of 60, 40 nodes; solved 60 of 100 nodes"):
        part = rotation_graph(edges, rel, known_rotations=(np.array([3]), truth[[3]]))
    assert part.solved.sum() == 60 and np.isnan(part.cam_from_ref[60:]).all()
    assert np.isnan(part.residuals_rad[300:]).all() and not part.inlier_mask[300:].any()
    with pytest.raises(PosekitError, match=r"known_rotations: node 100 is out of range"):
        rotation_graph(edges, rel, known_rotations={100: truth[0]})
    with pytest.raises(PosekitError, match=r"known_rotations: entry 0 has a zero or non-finite quaternion"):
        rotation_graph(edges, rel, known_rotations={3: [0.0, 0, 0, 0]})


def test_a_disconnected_graph_solves_its_largest_component_and_says_so():
    rng = np.random.default_rng(44)
    a = GG.random_graph(50, 200, 1.0, rng=rng)
    b = GG.random_graph(8, 20, 1.0, rng=rng)
    edges = np.concatenate([b.edges, a.edges + 8])  # the small component holds node 0
    rel = np.concatenate([b.rel_wxyz, a.rel_wxyz])
    with pytest.warns(GraphWarning, match=r"components of 50, 8, 1 nodes; solved 50 of 59 nodes, 9 in 2 other"):
        res = rotation_graph(edges, rel, n_nodes=59)
    assert res.component_sizes == (50, 8, 1)
    assert res.ref_node == 8 and np.allclose(res.cam_from_ref[8], [1, 0, 0, 0])
    assert res.solved[8:58].all() and not res.solved[:8].any() and not res.solved[58]
    assert np.isnan(res.cam_from_ref[~res.solved]).all()
    assert np.median(GG.gauge_errors_deg(res.cam_from_ref[8:58], a.truth_mats)) < 1.0
    # edges of the small component have no residual: neither inliers nor outliers
    assert not res.solved_edges[:20].any() and res.solved_edges[20:].all()
    assert not res.outlier_mask[:20].any() and not res.inlier_mask[:20].any()
    assert (res.outlier_mask[20:] == ~res.inlier_mask[20:]).all()


# ---------------------------------------------------------------------------------------------- covariance
@pytest.mark.parametrize("shape", ["random", "path"])
def test_covariance_is_consistent_nees_near_3(shape):
    """NEES ``δᵀ Σ⁻¹ δ`` of ``cam_from_ref`` against the truth, over nodes and draws, with Gaussian noise and
    outliers: within 0.7-1.4 times its dimension (3)."""
    nees = []
    for t in range(12):
        if shape == "random":
            g = GG.random_graph(60, 300, 2.0, 0.1, rng=500 + t, noise_model="isotropic")
        else:
            g = GG.path_graph(120, 5, 12, 2.0, 0.1, rng=600 + t, noise_model="isotropic")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", GraphWarning)
            res = rotation_graph(g.edges, g.rel_wxyz, covariance=True)
        ref = res.ref_node
        truth = Q.multiply(g.truth_wxyz, Q.conjugate(g.truth_wxyz[ref]))
        delta = Q.to_rotvec(Q.multiply(Q.conjugate(res.cam_from_ref), truth))  # truth = est ⊗ exp(δ)
        keep = np.arange(g.n_nodes) != ref
        assert np.all(res.covariance[ref] == 0)
        C = res.covariance[keep]
        assert np.allclose(C, np.swapaxes(C, 1, 2)) and (np.linalg.eigvalsh(C) > 0).all()
        nees.append(np.einsum("na,nab,nb->n", delta[keep], np.linalg.inv(C), delta[keep]))
    mean = float(np.mean(np.concatenate(nees)))
    assert 0.7 * 3 <= mean <= 1.4 * 3, mean


def test_covariance_refuses_bad_flags():
    g = GG.random_graph(10, 20, 1.0, rng=1)
    with pytest.raises(PosekitError, match=r"covariance: expected True or False"):
        rotation_graph(g.edges, g.rel_wxyz, covariance="yes")
    assert rotation_graph(g.edges, g.rel_wxyz).covariance is None


def test_information_errors():
    g = GG.random_graph(10, 20, 1.0, rng=2)
    info = np.tile(np.eye(3), (20, 1, 1))
    with pytest.raises(PosekitError, match=r"information: expected shape \(20, 3, 3\)"):
        rotation_graph(g.edges, g.rel_wxyz, information=info[:3])
    bad = info.copy()
    bad[4, 0, 1] = 1.0
    with pytest.raises(PosekitError, match=r"information: edge 4 is not symmetric"):
        rotation_graph(g.edges, g.rel_wxyz, information=bad)
    bad = info.copy()
    bad[6, 2, 2] = 0.0
    with pytest.raises(PosekitError, match=r"information: edge 6 is not positive definite"):
        rotation_graph(g.edges, g.rel_wxyz, information=bad)
    bad = info.copy()
    bad[7, 1, 1] = np.nan
    with pytest.raises(PosekitError, match=r"information: edge 7 is not finite"):
        rotation_graph(g.edges, g.rel_wxyz, information=bad)
