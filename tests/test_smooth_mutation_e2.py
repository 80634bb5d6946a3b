"""Tests of posekit.smooth.spline written against survivors of a mutation run over posekit/smooth/*.py (batch E2).

Each test pins a property that a surviving mutant broke, with its expected value derived independently of the code
under test: hand-worked answers (the penalty weights of one strength, an IRLS pass whose steps are exactly 0.5 and
0, the pilot's documented iteration count, the top of the strength grid at ten times the duration), invariances
(the pilot fit under a change of time unit, the chosen strengths under time reversal, a float32 trajectory against
its float64 values, the rotation covariance under a change of the position strength) and second methods (a scalar
strength against the same strength given per frame). Internal functions are called directly where the public API
cannot reach the branch.
"""

from __future__ import annotations

import warnings

import numpy as np
from test_smooth_mutation import FPS, _noisy_turn
from test_smooth_mutation_a import _spline_problem

from posekit.pose import Pose
from posekit.smooth import SmoothWarning, smooth
from posekit.smooth import spline as S
from posekit.trajectory import Trajectory


# ---------------------------------------------------------------------------------------------- lams
def test_a_scalar_strength_gives_one_velocity_weight_per_step() -> None:
    """τ = 0.2 s, below the cap of 50 · 0.1 s, with w̄ = 2 and Δt = 0.1: λ_j = τ⁶ w̄ / Δt = 1.28e-3 on the 5 steps
    of 6 frames (0 on the last frame) and λ_v = 1e-4 (τ/10)² w̄ / Δt = 8e-7 on each of the 5 steps, the same as the
    strength given per frame."""
    lam_j, lam_v = S.lams(0.2, 6, 2.0, 0.1)
    assert lam_j.shape == (6,) and lam_v.shape == (5,)
    np.testing.assert_allclose(lam_j, [1.28e-3] * 5 + [0.0], rtol=1e-12)
    np.testing.assert_allclose(lam_v, np.full(5, 8e-7), rtol=1e-12)
    per_j, per_v = S.lams(np.full(6, 0.2), 6, 2.0, 0.1)
    np.testing.assert_allclose(lam_v, per_v, rtol=1e-12)
    np.testing.assert_allclose(lam_j, per_j, rtol=1e-12)


# ---------------------------------------------------------------------------------------------- irls
def test_a_fixed_weight_step_equal_to_the_tolerance_does_not_converge() -> None:
    """Positions all 0.5 from a start at 0, the rotation channel a developed path at its data (0), a negligible
    strength (1e-30 s: the normal equations are the identity in float64) and fixed weights: the first step is
    exactly 0.5, which is not below tol = 0.5, so a second pass (step 0) converges: two iterations."""
    n = 5
    t = 0.1 * np.arange(n)
    rot = S.Channel("pos", np.zeros((n, 3)), np.ones(n), 1.0)
    pos = S.Channel("pos", np.full((n, 3), 0.5), np.ones(n), 1.0)
    pb = S.Problem(rot, pos, t, np.ones(n, bool), 0.1, (1e-6, 1e-6), 1.0, "l2", 0.5)
    st0 = S.State(np.zeros((n, 3)), np.zeros((n, 3)), np.ones(n), np.zeros(n))
    st = S.irls(pb, (1e-30, 1e-30), st0, 10, weights=(np.ones(n), np.zeros(n)))
    assert st.converged
    assert st.iterations == 2
    np.testing.assert_array_equal(st.x, np.full((n, 3), 0.5))


# ---------------------------------------------------------------------------------------------- _pilot
def test_the_pilot_fit_does_not_depend_on_the_time_unit() -> None:
    """The pilot's strengths are PILOT frame spacings for both channels, so measuring time in frames instead of
    seconds (every timestamp times 30) leaves the pilot fit, its weights and residuals as they are."""
    tr = _noisy_turn(120, 5)
    fits = []
    for traj in (tr, Trajectory(tr.timestamps * FPS, Pose(tr.quats, tr.positions))):
        pb, st = _spline_problem(traj)
        fits.append(S._pilot(pb, st.X, 50)[1])
    a, b = fits
    np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-10)
    np.testing.assert_allclose(a.X, b.X, rtol=0, atol=1e-10)
    np.testing.assert_allclose(a.u, b.u, rtol=0, atol=1e-9)


def test_the_pilot_runs_its_huber_iterations_and_one_tukey_step() -> None:
    """PILOT_ITERS = 4 Huber iterations on noisy data (which do not settle that soon), then one step at their
    Tukey weights: 5 iterations, however many the caller allows, and no convergence claimed."""
    pb, st = _spline_problem(_noisy_turn(120, 5))
    pilot = S._pilot(pb, st.X, 50)[1]
    assert pilot.iterations == S.PILOT_ITERS + 1 == 5
    assert not pilot.converged


# ---------------------------------------------------------------------------------------------- _posterior
def test_the_rotation_covariance_does_not_depend_on_the_position_strength() -> None:
    """The rotation block of the posterior comes from the rotation system alone: changing only the position
    strength leaves it as it was (and changing only the rotation strength leaves the position block)."""
    pb, st = _spline_problem(_noisy_turn(40, 8))
    a, b, c = 0.1, 0.4, 1.2
    cov_ab = S._posterior(pb, st, (a, b))
    cov_ac = S._posterior(pb, st, (a, c))
    cov_cb = S._posterior(pb, st, (c, b))
    np.testing.assert_allclose(cov_ab[:, :3, :3], cov_ac[:, :3, :3], rtol=1e-12, atol=0)
    np.testing.assert_allclose(cov_ab[:, 3:, 3:], cov_cb[:, 3:, 3:], rtol=1e-12, atol=0)
    assert not np.allclose(cov_ab[:, 3:, 3:], cov_ac[:, 3:, 3:], rtol=1e-3)  # the strengths do matter


# ---------------------------------------------------------------------------------------------- smooth_spline
def test_five_noisy_frames_get_the_top_of_the_grid_in_either_direction_of_time() -> None:
    """Five frames, the last spacing 1.5 frames: the strongest strength scored is ten times the duration,
    10 · 4.5 / 30 s = 1.5 s, and noise that large on so few frames makes GCV choose it, the same when time runs
    backwards (the duration is the same, though the spacings come in the other order)."""
    tt = np.array([0.0, 1.0, 2.0, 3.0, 4.5]) / FPS
    base = _noisy_turn(5, 3)
    fwd = Trajectory(tt, Pose(base.quats, base.positions))
    bwd = Trajectory(tt[-1] - tt[::-1], Pose(base.quats[::-1], base.positions[::-1]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SmoothWarning)
        a, b = smooth(fwd), smooth(bwd)
    np.testing.assert_allclose(a.strength_per_frame, b.strength_per_frame[::-1], rtol=1e-9)
    np.testing.assert_allclose(a.strength_per_frame[:, 1], np.full(5, 10 * 4.5 / FPS), rtol=1e-9)


def test_float32_positions_are_smoothed_as_their_float64_values() -> None:
    """The spline works in float64: a float32 trajectory (identity rotations, so no renormalisation differs) gives
    exactly the result of the same values given as float64, iterations included."""
    rng = np.random.default_rng(1)
    n = 60
    t = np.arange(n) / FPS
    p32 = (np.outer(t, [0.3, 0.0, 0.0]) + rng.normal(0, 0.01, (n, 3))).astype(np.float32)
    q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SmoothWarning)
        a = smooth(Trajectory(t, Pose(q.astype(np.float32), p32)), strength=0.2)
        b = smooth(Trajectory(t, Pose(q, p32.astype(np.float64))), strength=0.2)
    assert a.iterations == b.iterations
    np.testing.assert_array_equal(a.trajectory.positions, b.trajectory.positions)
