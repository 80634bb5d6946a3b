"""Tests of posekit.smooth written against the survivors of the second run of the seed-1 sample (MUTATION.md): the
joint residual's position term, the Huber phase's settling threshold, and a window whose rotation weights add up to
less than one. Expected values are derived by hand or from the truth of the synthetic data."""

from __future__ import annotations

import numpy as np
from test_smooth_mutation import FPS, _local_data, _rz
from test_smooth_mutation_a import still_with_a_start_weight_of_1e3

from posekit import quat as Q
from posekit.pose import Pose
from posekit.smooth import smooth
from posekit.smooth import spline as S
from posekit.smooth import window as W
from posekit.trajectory import Trajectory


def test_a_position_only_outlier_is_rejected() -> None:
    """A frame whose position alone is 0.3 m off (its rotation is clean) is an outlier by its position residual:
    it is reported, its weight is 0 and the path goes by the truth there, not towards the outlier."""
    rng = np.random.default_rng(41)
    n = 300
    t = np.arange(n) / FPS
    truth_p = np.outer(t, [0.3, 0.0, 0.0])
    q = Q.multiply(Q.from_rotvec(rng.normal(0, 0.01, (n, 3))), _rz(0.5 * t))
    p = truth_p + rng.normal(0, 0.002, (n, 3))
    p[150] += [0.0, 0.3, 0.0]
    res = smooth(Trajectory(t, Pose(q, p)), covariance=False)
    assert 150 in res.outliers.tolist()
    assert res.weights[150] < 1e-6
    assert np.linalg.norm(res.trajectory.positions[150] - truth_p[150]) < 0.003


def test_the_huber_phase_counts_a_weight_change_of_exactly_1e3_as_not_settled() -> None:
    """Exact data of a still camera: every step is 0. Frame 5 carries no data but starts at weight 1e-3, so the
    first update (to 0) changes a weight by exactly 1e-3, which is not below 1e-3: the Huber phase settles at the
    second iteration (then the Tukey weights are fixed), and the fixed phase converges at the third."""
    pb, st, base_w = still_with_a_start_weight_of_1e3("tukey")
    out = S.irls(pb, (0.1, 0.1), st, 50)
    assert out.converged
    assert out.iterations == 3
    np.testing.assert_array_equal(out.u, base_w)


def test_a_window_whose_rotation_weights_add_up_to_less_than_one_averages() -> None:
    """Two frames 1 s apart under a triangle of half-width 0.8 s centred between them: each has kernel weight
    0.375, 0.75 in all. The window is not empty: its rotation is the mean of the two turns about z (0.2 and 0.6
    rad: 0.4 rad), its position the mean of the two positions."""
    t = np.array([0.0, 1.0])
    q = _rz(np.array([0.2, 0.6]))
    p = np.array([[0.0, 0.0, 0.0], [2.0, 4.0, 6.0]])
    data = _local_data(t, q, p, np.ones(2), np.ones(2), loss="l2")
    quats, pos, tm = W._window_means(data, np.array([0.5]), 0.8, 0.8, "tri", True)
    assert Q.angle_between(quats[0], _rz(np.array([0.4]))[0]) < 1e-12
    np.testing.assert_allclose(pos[0], [1.0, 2.0, 3.0], rtol=1e-12)
    assert abs(tm[0] - 0.5) < 1e-12
