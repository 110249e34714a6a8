"""Pose graph: the line factor's Jacobians, the robust kernel, iSAM2 against the batch."""

from __future__ import annotations

import math

import gtsam
import numpy as np
from gtsam.symbol_shorthand import X

from slam.ekf import MapLine, predict_line
from slam.lines import Line
from slam.odometry import OdometryConfig, propagate
from slam.posegraph import GraphConfig, PoseGraph, line_error

WALLS = [MapLine(-math.pi / 2, 0.0, facing=1), MapLine(math.pi, 0.0, facing=1)]  # F0 walls


SIGMA = (math.radians(1.0), 0.01)  # the observed lines' alpha and r noise


def _obs(pose: np.ndarray, wall: MapLine) -> Line:
    z, _ = predict_line(pose, wall)
    return Line(float(z[0]), float(z[1]), np.diag(np.square(SIGMA)), 40, -0.5, 0.5)


def test_line_factor_jacobians_match_finite_differences_on_the_manifold():
    rng = np.random.default_rng(0)
    for _ in range(20):
        pose = np.array([rng.uniform(0.5, 5), rng.uniform(0.5, 4), rng.uniform(-np.pi, np.pi)])
        wall = MapLine(rng.uniform(-np.pi, np.pi), rng.uniform(0.5, 6.0), facing=1)
        obs = _obs(pose + rng.normal(0, 0.05, 3), wall)
        e0, Hp, Hw = line_error(pose, wall, obs)
        eps = 1e-6
        num_p = np.zeros((2, 3))
        for k in range(3):  # perturb in gtsam's local (body) coordinates, via Pose2.retract
            d = np.zeros(3)
            d[k] = eps
            p = gtsam.Pose2(*pose).retract(d)
            e1, _, _ = line_error(np.array([p.x(), p.y(), p.theta()]), wall, obs)
            num_p[:, k] = (e1 - e0) / eps
        num_w = np.zeros((2, 2))
        for k in range(2):
            d = np.zeros(2)
            d[k] = eps
            w = MapLine(wall.alpha + d[0], wall.r + d[1], facing=1)
            e1, _, _ = line_error(pose, w, obs)
            num_w[:, k] = (e1 - e0) / eps
        np.testing.assert_allclose(Hp, num_p, atol=1e-5)
        np.testing.assert_allclose(Hw, num_w, atol=1e-5)


def _square_run(robot, bogus: bool, robust: str, seed: int = 0):
    """Drive 3 m along the F0 x-axis wall (y0 = 0) 1 m away, turn left on the spot, drive 3 m
    along +y 4 m from the y-axis wall (x0 = 0), with noisy wheels; every keyframe sees the wall
    it drives along. With ``bogus`` one observation on the first leg is 0.5 m off."""
    rng = np.random.default_rng(seed)
    odo = OdometryConfig(k_r_m=1e-4, k_l_m=1e-4)
    graph = PoseGraph(GraphConfig(robust=robust), robot, odo)
    pose = np.array([1.0, 1.0, 0.0])
    truth = [pose]
    graph.start(0, pose, np.diag([1e-4, 1e-4, 1e-4]))
    turn = 0.5 * robot.track_m * (math.pi / 2) / 10  # each wheel, per step of the turn
    moves = [(0.2, 0.2, 0)] * 15 + [(turn, -turn, None)] * 10
    moves += [(0.2, 0.2, 1)] * 15
    for k, (ds_r, ds_l, wall) in enumerate(moves, start=1):
        pose, _, _ = propagate(pose, ds_r, ds_l, robot.track_m, robot.axle_offset_m, odo)
        noisy = (ds_r + rng.normal(0, 0.005), ds_l + rng.normal(0, 0.005))
        fused = []
        if wall is not None:
            obs = _obs(pose, WALLS[wall])
            if bogus and k == 8:
                obs = Line(obs.alpha, obs.r + 0.5, obs.cov, 40, -0.5, 0.5)
            fused = [(obs, wall)]
        graph.step(k, *noisy, pose, fused, [], [], WALLS)
        truth.append(pose)
    return graph.finish(), np.array(truth)


def _distance_to_walls_error(res) -> float:
    """RMS of the first leg's error across the wall it drives along (y stays 1 m)."""
    p = res.optimised[1:16]
    return float(np.sqrt(np.mean((p[:, 1] - 1.0) ** 2)))


def test_the_robust_kernel_keeps_a_bogus_line_from_pulling_the_trajectory(robot):
    clean, _ = _square_run(robot, bogus=False, robust="huber")
    gauss, _ = _square_run(robot, bogus=True, robust="none")
    huber, _ = _square_run(robot, bogus=True, robust="huber")
    cauchy, _ = _square_run(robot, bogus=True, robust="cauchy")
    e_clean, e_gauss = _distance_to_walls_error(clean), _distance_to_walls_error(gauss)
    e_huber, e_cauchy = _distance_to_walls_error(huber), _distance_to_walls_error(cauchy)
    assert e_clean < 0.01
    assert e_gauss > 0.03  # the 0.5 m outlier drags the poses around it
    assert e_huber < 0.15 * e_gauss  # measured: 3.8 cm Gaussian, 1.6 mm Huber, 0.8 mm Cauchy
    assert e_cauchy < 0.1 * e_gauss


def test_isam2_and_the_batch_agree_and_marginals_are_positive_definite(robot):
    res, _ = _square_run(robot, bogus=False, robust="huber", seed=3)
    np.testing.assert_allclose(res.online[:, :2], res.optimised[:, :2], atol=2e-3)
    assert np.all(np.linalg.eigvalsh(res.cov) > 0)
    assert res.stats["keyframes"] == len(res.key_steps)
    assert res.stats["line_factors"] == 30
    assert res.stats["error_final"] <= res.stats["error_initial"]


def test_the_first_keyframe_holds_the_prior(robot):
    graph = PoseGraph(GraphConfig(), robot, OdometryConfig())
    graph.start(7, np.array([1.0, 2.0, 0.5]), np.diag([0.01, 0.02, 0.03]))
    res = graph.finish()
    assert list(res.key_steps) == [7]
    np.testing.assert_allclose(res.optimised[0], [1.0, 2.0, 0.5], atol=1e-9)
    np.testing.assert_allclose(res.cov[0], np.diag([0.01, 0.02, 0.03]), rtol=1e-6, atol=1e-12)
    assert graph.isam.calculateEstimatePose2(X(0)).x() == 1.0
