"""Pose graph: the line factor's Jacobians, the built-in factors against the CustomFactor
reference, the robust kernel, iSAM2 against the batch."""

from __future__ import annotations

import math

import gtsam
import numpy as np
import pytest
from gtsam.symbol_shorthand import X

from slam.ekf import MapLine, predict_line
from slam.lines import Line
from slam.odometry import OdometryConfig, propagate
from slam.posegraph import (
    GraphConfig,
    PoseGraph,
    heading_prior,
    landmark_pose,
    landmark_wall,
    line_error,
    wall_between,
    wall_prior,
)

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


def _mahalanobis_custom(pose, wall, obs) -> float:
    e, _, _ = line_error(pose, wall, obs)
    return float(e @ np.linalg.solve(obs.cov, e))


def _mahalanobis_builtin(factor, values) -> float:
    return 2.0 * factor.error(values)  # a Gaussian noise model: 0.5 |e|^2_Sigma


def _cases(seed: int, scale: float, n: int = 40):
    """Random estimates, walls (either side of them), observations with ``scale`` times their
    noise, and poses ``scale`` x (2 cm, 0.5 deg) away."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        est = np.array([rng.uniform(0.5, 5), rng.uniform(0.5, 4), rng.uniform(-np.pi, np.pi)])
        wall = MapLine(rng.uniform(-np.pi, np.pi), rng.uniform(0.5, 6.0), t0=-1.0, t1=2.0)
        z, _ = predict_line(est, wall)
        a, b = math.radians(rng.uniform(0.5, 2)), rng.uniform(0.005, 0.02)
        rho = rng.uniform(-0.8, 0.8)
        cov = np.array([[a * a, rho * a * b], [rho * a * b, b * b]])
        noise = scale * rng.multivariate_normal(np.zeros(2), cov)
        obs = Line(z[0] + noise[0], z[1] + noise[1], cov, 40, -0.5, 0.5)
        step = scale * np.array([*rng.normal(0, 0.02, 2), rng.normal(0, math.radians(0.5))])
        moved = MapLine(
            wall.alpha + scale * rng.normal(0, 0.01),
            wall.r + scale * rng.normal(0, 0.02),
            t0=-1.0,
            t1=2.0,
        )
        yield est, wall, obs, est + step, moved


# The built-in factors and the (alpha, r) model agree to first order: with residuals and
# offsets at 2 % of their sigmas the whitened norms agree within 1 %, at 20 % within 10 %. The
# rest is second order: Pose2's chart couples the heading error phi and the offset a along the
# wall by a phi / 2, and a landmark's point t along the wall from the robot's foot sits
# t phi^2 / 2 off the line through the foot (t = 3 m, phi = 1 deg: 0.5 mm).
FIRST_ORDER = pytest.mark.parametrize("scale, rel", [(0.02, 0.01), (0.2, 0.1)])


@FIRST_ORDER
def test_builtin_wall_prior_is_the_line_measurement_to_first_order(scale, rel):
    for est, wall, obs, near, _ in _cases(1, scale):
        prior, info = wall_prior(est, wall, obs)
        f = gtsam.PriorFactorPose2(X(0), prior, gtsam.noiseModel.Gaussian.Information(info))
        for pose in (est, near):
            v = gtsam.Values()
            v.insert(X(0), gtsam.Pose2(*pose))
            ref = math.sqrt(_mahalanobis_custom(pose, wall, obs))
            got = math.sqrt(_mahalanobis_builtin(f, v))
            assert got == pytest.approx(ref, rel=rel, abs=1e-3)


@FIRST_ORDER
def test_builtin_wall_between_is_the_line_measurement_to_first_order(scale, rel):
    for est, wall, obs, near, moved in _cases(2, scale):
        z, info = wall_between(est, landmark_pose(wall), obs)
        f = gtsam.BetweenFactorPose2(X(0), 1, z, gtsam.noiseModel.Gaussian.Information(info))
        for pose, w in ((est, wall), (near, wall), (near, moved)):
            v = gtsam.Values()
            v.insert(X(0), gtsam.Pose2(*pose))
            v.insert(1, landmark_pose(w))
            ref = math.sqrt(_mahalanobis_custom(pose, w, obs))
            got = math.sqrt(_mahalanobis_builtin(f, v))
            assert got == pytest.approx(ref, rel=rel, abs=1e-3)
        back = landmark_wall(landmark_pose(wall), wall)
        assert (back.alpha, back.r) == pytest.approx((wall.alpha, wall.r), abs=1e-12)


def test_builtin_heading_prior_is_the_heading_measurement():
    for est, _, obs, near, _ in _cases(3, 1.0):
        axis = math.pi / 2
        prior, info = heading_prior(est, axis, obs)
        f = gtsam.PriorFactorPose2(X(0), prior, gtsam.noiseModel.Gaussian.Information(info))
        v = gtsam.Values()
        v.insert(X(0), gtsam.Pose2(*near))
        e = math.remainder(axis - near[2] - obs.alpha, 2 * math.pi)
        assert _mahalanobis_builtin(f, v) == pytest.approx(
            e * e / obs.cov[0, 0], rel=1e-3, abs=1e-3
        )


def _square_run(robot, bogus: bool, robust: str, seed: int = 0, factors: str = "builtin"):
    """Drive 3 m along the F0 x-axis wall (y0 = 0) 1 m away, turn left on the spot, drive 3 m
    along +y 4 m from the y-axis wall (x0 = 0), with noisy wheels; every keyframe sees the wall
    it drives along. With ``bogus`` one observation on the first leg is 0.5 m off."""
    rng = np.random.default_rng(seed)
    odo = OdometryConfig(k_r_m=1e-4, k_l_m=1e-4)
    graph = PoseGraph(GraphConfig(robust=robust, factors=factors), robot, odo)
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


@pytest.mark.parametrize("factors", ["builtin", "custom"])
def test_the_robust_kernel_keeps_a_bogus_line_from_pulling_the_trajectory(robot, factors):
    clean, _ = _square_run(robot, bogus=False, robust="huber", factors=factors)
    gauss, _ = _square_run(robot, bogus=True, robust="none", factors=factors)
    huber, _ = _square_run(robot, bogus=True, robust="huber", factors=factors)
    cauchy, _ = _square_run(robot, bogus=True, robust="cauchy", factors=factors)
    e_clean, e_gauss = _distance_to_walls_error(clean), _distance_to_walls_error(gauss)
    e_huber, e_cauchy = _distance_to_walls_error(huber), _distance_to_walls_error(cauchy)
    assert e_clean < 0.01
    assert e_gauss > 0.03  # the 0.5 m outlier drags the poses around it
    assert e_huber < 0.15 * e_gauss  # measured: 3.8 cm Gaussian, 1.6 mm Huber, 0.8 mm Cauchy
    assert e_cauchy < 0.1 * e_gauss


@pytest.mark.parametrize("factors", ["builtin", "custom"])
def test_isam2_and_the_batch_agree_and_marginals_are_positive_definite(robot, factors):
    res, _ = _square_run(robot, bogus=False, robust="huber", seed=3, factors=factors)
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


def _laps(robot, factors: str, n: int = 240, window: int = 500):
    """Laps 1 m inside an 8 x 6 m room seeing the nearest wall at every keyframe: two walls
    fixed (the F0 pair), two found on the way (landmarks; the one at y = 6 snapped)."""
    rng = np.random.default_rng(5)
    odo = OdometryConfig(k_r_m=4e-5, k_l_m=4e-5)
    lm = np.diag([1e-4, 1e-3])
    walls = [*WALLS, MapLine(math.pi / 2, 6.0, cov=lm), MapLine(0.05, 8.0, cov=lm)]
    observed = [*WALLS, MapLine(math.pi / 2, 6.0), MapLine(0.0, 8.0)]  # the room's true walls
    gc = GraphConfig(factors=factors, reassociate_gates_m=[], isam2_window_keyframes=window)
    graph = PoseGraph(gc, robot, odo)
    pose = np.array([1.0, 1.0, 0.0])
    graph.start(0, pose, np.diag([1e-4, 1e-4, 1e-4]))
    corners, leg, seen, truth, dead = (
        [(7.0, 1.0), (7.0, 5.0), (1.0, 5.0), (1.0, 1.0)],
        0,
        set(),
        [pose],
        [pose],
    )
    for k in range(1, n):
        tx, ty = corners[leg]
        dist = math.hypot(tx - pose[0], ty - pose[1])
        dth = math.remainder(math.atan2(ty - pose[1], tx - pose[0]) - pose[2], 2 * math.pi)
        if dist < 0.15:
            leg = (leg + 1) % 4
        ds = min(0.2, dist)
        ds_r, ds_l = ds + 0.5 * robot.track_m * dth, ds - 0.5 * robot.track_m * dth
        pose, _, _ = propagate(pose, ds_r, ds_l, robot.track_m, robot.axle_offset_m, odo)
        noisy = (ds_r + rng.normal(0, 0.003), ds_l + rng.normal(0, 0.003))
        dead.append(propagate(dead[-1], *noisy, robot.track_m, robot.axle_offset_m, odo)[0])
        j = int(np.argmin([abs(predict_line(pose, m)[0][1]) for m in observed]))
        z, _ = predict_line(pose, observed[j])
        cov = np.diag([math.radians(1.0) ** 2, 0.01**2])
        obs = Line(z[0] + rng.normal(0, 0.017), z[1] + rng.normal(0, 0.01), cov, 40, -0.5, 0.5)
        new = walls[j].cov is not None and j not in seen
        seen.add(j)
        fused, added = ([], [(obs, j)]) if new else ([(obs, j)], [])
        graph.step(k, *noisy, dead[-1], fused, [], added, walls)
        truth.append(pose)
    return graph.finish(), np.array(truth), np.array(dead)


def test_builtin_and_custom_factors_give_the_same_smoothed_laps_and_walls(robot):
    builtin, truth, dead = _laps(robot, "builtin")
    custom, _, _ = _laps(robot, "custom")

    def err(res):
        d = res.optimised[:, :2] - truth[res.key_steps, :2]
        return float(np.sqrt(np.mean(np.sum(d**2, 1))))

    dead_err = float(np.sqrt(np.mean(np.sum((dead[:, :2] - truth[:, :2]) ** 2, 1))))
    assert err(builtin) < 0.2 * dead_err  # measured: 0.6 cm against 19 cm
    # measured: 1.5 mm and 0.16 deg apart at most (second-order terms, see FIRST_ORDER)
    np.testing.assert_allclose(builtin.optimised[:, :2], custom.optimised[:, :2], atol=2e-3)
    np.testing.assert_allclose(
        builtin.optimised[:, 2], custom.optimised[:, 2], atol=math.radians(0.25)
    )
    assert err(builtin) < 1.1 * err(custom)
    assert builtin.walls[3] == pytest.approx((0.0, 8.0), abs=0.02)  # started at 0.05 rad
    assert builtin.walls[3] == pytest.approx(custom.walls[3], abs=1e-3)
    assert builtin.walls[2] == pytest.approx((math.pi / 2, 6.0), abs=0.02)


@pytest.mark.parametrize("factors", ["builtin", "custom"])
def test_isam2_windows_change_the_online_estimate_only(robot, factors):
    whole, truth, _ = _laps(robot, factors, window=0)
    windows, _, _ = _laps(robot, factors, window=25)  # 9 fresh iSAM2s over the 240 keyframes

    def err(poses):
        d = poses[:, :2] - truth[whole.key_steps, :2]
        return float(np.sqrt(np.mean(np.sum(d**2, 1))))

    assert windows.online.shape == whole.online.shape == (240, 3)
    # A frozen window misses the smoothing by later data: measured 1.5 against 0.7 cm online.
    assert err(windows.online) < min(3.0 * err(whole.online), 0.02)
    # The batch has every factor either way (measured: 0.15 mm apart).
    np.testing.assert_allclose(windows.optimised, whole.optimised, atol=5e-4)


def test_a_pose_fix_is_a_prior_with_its_covariance_in_the_world_frame(robot):
    """A door approach's pose fix (covariance given in F0 axes, long along the door's normal
    at 60 deg) on a keyframe that nothing else constrains: the smoothed pose and its marginal
    are the fix's."""
    graph = PoseGraph(GraphConfig(), robot, OdometryConfig())
    start = np.array([1.0, 2.0, math.radians(60.0)])
    graph.start(0, start, np.diag([1.0, 1.0, 0.1]))
    z = np.array([1.1, 2.05, math.radians(62.0)])
    c, s = math.cos(start[2]), math.sin(start[2])
    J = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    cov = J @ np.diag([0.05**2, 0.025**2, math.radians(1.5) ** 2]) @ J.T
    assert graph.step(1, 0.0, 0.0, start, [], [], [], [], fix=(z, cov))
    res = graph.finish()
    np.testing.assert_allclose(res.optimised[-1], z, atol=2e-3)
    np.testing.assert_allclose(res.cov[-1], cov, rtol=0.05, atol=1e-6)


def _blocked_run(robot, explained: float, drifted: bool):
    """4 m along the F0 x-axis wall 1 m away, with soft odometry. With ``drifted`` the EKF's
    estimate is 0.45 m off across the wall on steps 8-13, so it paired none of the wall's
    lines there, which the smoothed poses place. Without, a cupboard stands in front of the wall
    on steps 6-15: only its face is seen, 0.55 m nearer, inside the first re-association gate,
    and the EKF pairs nothing there, rightly."""
    rng = np.random.default_rng(0)
    odo = OdometryConfig(k_r_m=1e-3, k_l_m=1e-3)
    graph = PoseGraph(GraphConfig(reassociate_explained=explained), robot, odo)
    pose = np.array([1.0, 1.0, 0.0])
    truth = [pose]
    graph.start(0, pose, np.diag([1e-4, 1e-4, 1e-4]))
    for k in range(1, 21):
        pose, _, _ = propagate(pose, 0.2, 0.2, robot.track_m, robot.axle_offset_m, odo)
        noisy = (0.2 + rng.normal(0, 0.005), 0.2 + rng.normal(0, 0.005))
        obs = _obs(pose, WALLS[0])
        guess, seen = pose, obs
        if drifted and 8 <= k <= 13:
            guess = pose + np.array([0.0, 0.45, 0.0])
        elif not drifted and 6 <= k <= 15:
            seen = Line(obs.alpha, obs.r - 0.55, obs.cov, 40, -0.5, 0.5)
        fused = [(obs, 0)] if guess is pose and seen is obs else []
        graph.step(k, *noisy, guess, fused, [], [], WALLS, candidates=[seen])
        truth.append(pose)
    res = graph.finish(WALLS)
    err = res.optimised[:, 1] - np.array(truth)[res.key_steps, 1]
    return res.stats["line_factors"], float(np.sqrt(np.mean(err**2)))


def test_the_reassociation_pairs_what_the_smoothing_explains_not_a_face_in_front(robot):
    # Measured: without the rule the face's lines pull the poses 0.26 m towards it, and the
    # later, narrower gates then drop half the wall's own lines; with it 0.1 mm and 10.
    n_old, e_old = _blocked_run(robot, 0.0, drifted=False)
    n_new, e_new = _blocked_run(robot, 0.5, drifted=False)
    assert e_old > 0.1 and n_old < 10
    assert e_new < 0.005 and n_new == 10
    # The lines the EKF's drifted estimate rejected are the wall's: the smoothing pairs them.
    n_drift, e_drift = _blocked_run(robot, 0.5, drifted=True)
    assert n_drift == 20 and e_drift < 0.005
