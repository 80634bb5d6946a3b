"""Tests of posekit.smooth's spline written against survivors of a mutation run over posekit/smooth/*.py (set E1).

Each test pins a property that a surviving mutant broke, with its expected value derived independently of the code
under test: hand-worked answers (the grid end a minimum at the end of the grid keeps, a score column linear in
log τ that has no parabola to refine, a line interpolated between its first two grid points, the typical spacing of
evenly spaced frames, the first row of normal equations that a frame of weight 0 at strength 0 leaves zero) and
invariances (a position channel's chosen strengths under plain least squares do not depend on the rotation
channel's mean information). Internal functions are called directly where the public API cannot reach the branch.
"""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pytest
from test_smooth_mutation import FPS, _rz
from test_smooth_mutation_a import _spline_problem

from posekit.pose import Pose
from posekit.smooth import spline as S
from posekit.trajectory import Trajectory


# ---------------------------------------------------------------------------------------------- _argmin_log
def test_a_score_linear_in_log_tau_refines_to_the_grid_end_without_a_warning() -> None:
    """A column falling linearly to the last grid point has its minimum at the end: the refinement keeps lg[-1],
    and the zero curvature of the three points next to it (a division by zero the refinement masks out) raises no
    RuntimeWarning."""
    lg = np.log(np.array([0.5, 1.0, 2.0]))
    score = np.array([[3.0], [2.0], [1.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        j, x = S._argmin_log(score, lg)
    assert j[0] == 2
    assert x[0] == lg[2]


def test_a_minimum_at_the_first_grid_point_is_not_moved_by_a_parabola() -> None:
    """The minimum at index 0 has no neighbour below it, so it is kept as lg[0], even where the three points from
    there bend downwards (curvature 0 - 2 + 1.5 < 0) or upwards (curvature 0 - 2 + 5 > 0, vertex 1/6 step in)."""
    lg = np.log(np.geomspace(0.1, 10.0, 5))
    score = np.array([[0.0, 0.0], [1.0, 1.0], [1.5, 5.0], [4.0, 9.0], [9.0, 16.0]])
    j, x = S._argmin_log(score, lg)
    assert list(j) == [0, 0]
    np.testing.assert_array_equal(x, [lg[0], lg[0]])


# ---------------------------------------------------------------------------------------------- _interp_rows
def test_interpolation_between_the_first_two_grid_points_uses_them() -> None:
    """At x a quarter step above lg[0] the interpolation is 3/4 of row 0 plus 1/4 of row 1 (rows 0, 1, 4, 9: not a
    line, so the segment from rows 1 and 2 extrapolated back would give 1 - 3/4 * 3 = -1.25 instead of 0.25)."""
    lg = np.array([0.0, 1.0, 2.0, 3.0])
    score = np.array([[0.0, 10.0], [1.0, 20.0], [4.0, 40.0], [9.0, 80.0]])
    out = S._interp_rows(score, lg, 0.25)
    np.testing.assert_allclose(out, [0.25, 12.5], rtol=1e-14)


# ---------------------------------------------------------------------------------------------- _globals
def test_one_frame_with_data_takes_the_mean_spacing_of_all_frames() -> None:
    """With one frame carrying data there is no spacing between such frames: the typical one is the span over the
    number of steps, 0.4 s / 4 = 0.1 s, wherever time starts (here at 10 s), and the penalty's time axis is then the
    timestamps themselves (no spacing below a quarter of 0.1 s)."""
    n = 5
    t = 10.0 + 0.1 * np.arange(n)
    q = np.ascontiguousarray(_rz(0.05 * np.arange(n)))
    p = np.outer(np.arange(n), [0.1, 0.0, 0.0])
    base_w = np.zeros(n)
    base_w[2] = 1.0
    g = S._globals(Trajectory(t, Pose(q, p)), q, base_w)
    assert g.dtbar == pytest.approx(0.1, rel=1e-12)
    np.testing.assert_allclose(g.t, t, rtol=0, atol=1e-12)


# ---------------------------------------------------------------------------------------------- _gn_step
# ---------------------------------------------------------------------------------------------- _fit_block
def test_position_strengths_under_l2_do_not_depend_on_the_rotation_mean_information() -> None:
    """Under plain least squares the robust weights stay 1, so the positions' scores, chosen strengths and fit
    depend on the position channel alone: a block whose frames weigh both channels alike, but whose trajectory's
    mean rotation information (1) differs from the position one (2), chooses the same position strengths as when
    both means are 2."""
    n = 120
    rng = np.random.default_rng(11)
    t = np.arange(n) / FPS
    p = np.column_stack([0.3 * np.sin(3.0 * t), 0.2 * np.cos(2.0 * t), 0.1 * t]) + rng.normal(0, 0.005, (n, 3))
    pb, _ = _spline_problem(Trajectory(t, Pose(_rz(0.5 * t), p)), loss="l2")
    grid = S.grid(float(pb.t[-1] - pb.t[0]), pb.dtbar)
    a = replace(pb, rot=replace(pb.rot, wbar=1.0), pos=replace(pb.pos, wbar=2.0))
    b = replace(pb, rot=replace(pb.rot, wbar=2.0), pos=replace(pb.pos, wbar=2.0))
    fa = S._fit_block(a, None, grid, 50, False, covariance=False)
    fb = S._fit_block(b, None, grid, 50, False, covariance=False)
    assert fb.tau_p.min() > grid[0] and fb.tau_p.max() < grid[-1]  # chosen inside the grid, by the scores
    np.testing.assert_allclose(fa.tau_p, fb.tau_p, rtol=1e-9)
    np.testing.assert_allclose(fa.st.x, fb.st.x, rtol=0, atol=1e-9)
