"""EKF SLAM with walls in the state (LineEKF.add_wall_state, localisation.wall_states)."""

from __future__ import annotations

import math

import numpy as np

from sim.sonar import SonarConfig
from slam.ekf import EchoModel, LineEKF, MapLine, predict_echoes
from slam.lines import Line
from slam.localizer import snap_wall, wall_in_f0
from slam.odometry import OdometryConfig


def _snapped_r(line: Line, pose: np.ndarray, axis: float) -> float:
    return snap_wall(wall_in_f0(line, pose, np.zeros((3, 3))), axis).r


def test_snapped_wall_jacobians_match_numerical_differences():
    """d r / d(pose) and d r / d(line) of a wall seen from a pose and snapped to an axis, on
    both sides of the F0 origin (the flip of a negative r)."""
    eps = 1e-6
    for pose, alpha, r, axis in (
        (np.array([1.3, 2.1, 0.4]), 1.25, 0.7, math.pi / 2),
        (np.array([3.0, 0.5, -2.0]), 0.62, 0.9, 0.0),  # r in F0 < 0 before the flip
        (np.array([0.4, 4.0, 2.9]), -1.32, 1.1, -math.pi / 2),
    ):
        line = Line(alpha, r, np.diag([1e-4, 1e-4]), 80, -0.5, 0.5)
        wall, J_pose, J_line = wall_in_f0(line, pose, np.zeros((3, 3)), jacobians=True)
        axis = round(wall.alpha / (math.pi / 2)) * (math.pi / 2)
        snapped, J_snap = snap_wall(wall, axis, jacobian=True)
        g_pose, g_line = (J_snap @ J_pose)[1], (J_snap @ J_line)[1]
        for k in range(3):
            d = np.zeros(3)
            d[k] = eps
            num = (_snapped_r(line, pose + d, axis) - _snapped_r(line, pose - d, axis)) / (2 * eps)
            assert math.isclose(num, g_pose[k], abs_tol=1e-6)
        for k, (da, dr) in enumerate(((eps, 0.0), (0.0, eps))):
            plus = Line(alpha + da, r + dr, line.cov, 80, -0.5, 0.5)
            minus = Line(alpha - da, r - dr, line.cov, 80, -0.5, 0.5)
            num = (_snapped_r(plus, pose, axis) - _snapped_r(minus, pose, axis)) / (2 * eps)
            assert math.isclose(num, g_line[k], abs_tol=1e-6)
        assert snapped.r >= 0.0


def test_echo_jacobian_on_a_wall_in_the_state(robot):
    """Moving a wall along its normal changes each echo as moving the robot the other way."""
    model = EchoModel.of_ring(robot, SonarConfig(), 0.01)
    wall = MapLine(math.pi / 2, 1.2, "wall", -1.0, 5.0)  # y = 1.2, seen from below
    shifted = [MapLine(wall.alpha, wall.r + s, "wall", -1.0, 5.0) for s in (1e-6, -1e-6)]
    n = 0
    for th in np.linspace(-math.pi, math.pi, 13):
        pose = np.array([1.0, 0.6, th])
        pred = predict_echoes(pose, model, [wall])
        plus, minus = (predict_echoes(pose, model, [w]).range[:, 0] for w in shifted)
        ok = np.isfinite(pred.range[:, 0]) & np.isfinite(plus) & np.isfinite(minus)
        n += ok.sum()
        analytic = -(pred.d_x[:, 0] * math.cos(wall.alpha) + pred.d_y[:, 0] * math.sin(wall.alpha))
        assert np.allclose((plus[ok] - minus[ok]) / 2e-6, analytic[ok], atol=1e-6)
    assert n >= 20


def _filter(robot, pose, cov) -> LineEKF:
    ekf = LineEKF(pose, cov, robot, OdometryConfig())
    ekf.map = [MapLine(-math.pi / 2, 0.0, "partition", 0.0, 4.0)]  # y = 0, seen from y > 0
    return ekf


def test_a_wall_in_the_state_follows_the_pose_it_was_seen_from(robot):
    """A wall added from an uncertain pose is correlated with it: when a measurement later
    fixes the pose, the wall moves with the correction and keeps only the error of its own
    observation."""
    P0 = np.diag([0.05**2, 0.05**2, math.radians(0.01) ** 2])
    ekf = _filter(robot, np.array([2.0, 1.0, 0.0]), P0)
    # A wall ahead, along the y axis at x = 3.5: seen 1.5 m ahead, its r from the pose's x.
    line = Line(0.0, 1.5, np.diag([1e-8, 0.01**2]), 80, -0.4, 0.4)
    wall, J_pose, J_line = wall_in_f0(line, ekf.pose, ekf.cov, jacobians=True)
    wall, J_snap = snap_wall(wall, 0.0, jacobian=True)
    g_line = (J_snap @ J_line)[1]
    ekf.add_wall_state(wall, (J_snap @ J_pose)[1], float(g_line @ line.cov @ g_line))
    assert ekf.n_state == 4 and wall.state == 3 and ekf.map[-1] is wall
    assert math.isclose(wall.r, 3.5)
    # The marginal is the one the wall would carry outside the state.
    marginal = snap_wall(wall_in_f0(line, ekf.pose, ekf.cov), 0.0).cov[1, 1]
    assert math.isclose(wall.cov[1, 1], marginal, rel_tol=1e-9)
    assert math.isclose(marginal, 0.05**2 + 0.01**2, rel_tol=1e-3)
    assert ekf.cov.shape == (3, 3) and ekf.pose.shape == (3,)
    # The pose was in truth 8 cm further on (x = 2.08), so the wall is at x = 3.58.
    ekf.update_position(np.array([2.08, 1.0]), np.diag([0.001**2, 0.001**2]), math.inf)
    assert abs(wall.r - 3.58) < 0.002
    assert math.sqrt(wall.cov[1, 1]) < 0.0102  # its own observation's 1 cm remains
    # Driving does not move the wall; seeing it again refines the pose along x.
    ekf.predict(0.5, 0.5)
    assert abs(wall.r - 3.58) < 0.002
    sx = math.sqrt(ekf.cov[0, 0])
    z = Line(0.0, 3.58 - ekf.pose[0], np.diag([1e-6, 0.003**2]), 80, -0.4, 0.4)
    done = ekf.update([z])
    assert [m.map_index for m, _ in done] == [1]
    assert math.sqrt(ekf.cov[0, 0]) < sx
    assert abs(wall.r - 3.58) < 0.002


def test_relocalising_keeps_the_walls_and_drops_their_link_to_the_pose(robot):
    P0 = np.diag([0.05**2, 0.05**2, math.radians(1.0) ** 2])
    ekf = _filter(robot, np.array([2.0, 1.0, 0.0]), P0)
    line = Line(0.0, 1.5, np.diag([math.radians(0.5) ** 2, 0.01**2]), 80, -0.4, 0.4)
    wall, J_pose, J_line = wall_in_f0(line, ekf.pose, ekf.cov, jacobians=True)
    wall, J_snap = snap_wall(wall, 0.0, jacobian=True)
    g_line = (J_snap @ J_line)[1]
    ekf.add_wall_state(wall, (J_snap @ J_pose)[1], float(g_line @ line.cov @ g_line))
    var = wall.cov[1, 1]
    ekf.relocalise_position(np.array([5.0, 2.0, 0.3]), np.diag([1e-4, 1e-4, 1e-4]))
    P = ekf.kf.P
    assert np.allclose(P[:3, 3], 0.0) and math.isclose(P[3, 3], var)
    assert np.all(np.linalg.eigvalsh(P) > 0)
    ekf.relocalise_heading(0.1, 1e-4)
    assert np.all(np.linalg.eigvalsh(ekf.kf.P) > 0) and math.isclose(ekf.kf.P[3, 3], var)


def test_the_tour_estimates_the_wall_it_adds():
    """With ``wall_states``, tour seed 3 adds the south face of the cabinet before the
    partition (F0 y = 0.615 m, x 5.2-6.4 m) to the map, in the filter's state; at the end its
    r is where the face is, within its claimed sigma (measured: 0.615 m, sigma 1.6 cm)."""
    from slam import pipeline
    from slam.config import RunConfig
    from slam.logger import NullLogger

    class KeepMap(NullLogger):
        def lines(self, pose, scan, lines, line_map, nis):
            self.line_map = line_map

    keep = KeepMap()
    # The route of the seventeenth session's navigator (untrimmed echo memory, no rotation
    # shim, no forgetting): with the later defaults seed 3 takes another way and adds no wall.
    # And its buffer and walls (configs/long_buffer.yaml, the default until the twenty-seventh).
    old_route = {"memory_arc_trim": False, "memory_forget_jump_m": 0.0, "dwa": {"align_deg": 0.0}}
    old_walls = {"line_drift": "mean", "scan": {"track_length_m": None, "track_turn_rad": None}}
    cfg = RunConfig(seed=3, localisation={"wall_states": True, **old_walls}, navigation=old_route)
    result = pipeline.run(cfg, logger=keep)
    loc = result.metrics()["localisation"]
    assert loc["walls_in_state"] == loc["map_walls_added"] >= 1
    walls = [m for m in keep.line_map if m.state is not None]
    face = min(walls, key=lambda m: abs(m.r - 0.615))
    assert math.isclose(face.alpha, math.pi / 2) and face.cov[0, 0] == 0.0
    assert abs(face.r - 0.615) < 3.0 * math.sqrt(face.cov[1, 1])
    assert result.collisions == 0
