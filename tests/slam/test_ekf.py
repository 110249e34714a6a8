"""The line EKF: measurement Jacobian, localisation from two orthogonal walls, gating,
one-to-one association."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from slam.ekf import LineEKF, MapLine, predict_line
from slam.lines import Line
from slam.odometry import OdometryConfig

# The two walls of F0 in the advRob room: y0 = 0 (the partition) and x0 = 0 (the east wall);
# normals point out of the room (towards the walls as seen from inside).
WALLS = [MapLine(-math.pi / 2, 0.0, "partition"), MapLine(math.pi, 0.0, "east wall")]


SIGMA = (math.radians(1.0), 0.01)


def _obs(pose, m: MapLine, rng=None, sigma=SIGMA, bias=(0.0, 0.0)):
    z, _ = predict_line(pose, m)
    if rng is not None:
        z = z + np.asarray(sigma) * rng.standard_normal(2)
    z = z + np.asarray(bias)
    return Line(float(z[0]), float(z[1]), np.diag(np.square(sigma)), 30)


@given(
    x=st.floats(0.5, 10),
    y=st.floats(0.5, 7),
    th=st.floats(-3.1, 3.1),
    a=st.floats(-3.1, 3.1),
    r=st.floats(0.0, 12),
)
def test_measurement_jacobian(x, y, th, a, r):
    m = MapLine(a, r)
    pose = np.array([x, y, th])
    z, H = predict_line(pose, m)
    eps = 1e-7
    for k in range(3):
        d = np.zeros(3)
        d[k] = eps
        zp, _ = predict_line(pose + d, m)
        zm, _ = predict_line(pose - d, m)
        if np.sign(zp[1]) != np.sign(zm[1]) or abs(z[1]) < 1e-5:
            continue  # at the flip itself the model is not differentiable
        num = (zp - zm) / (2 * eps)
        num[0] = math.remainder(zp[0] - zm[0], 2 * math.pi) / (2 * eps)
        assert np.allclose(H[:, k], num, atol=1e-5)
    assert z[1] >= 0


def test_two_orthogonal_walls_localise_the_pose(robot):
    truth = np.array([4.275, 3.425, math.radians(-45)])
    rng = np.random.default_rng(0)
    ekf = LineEKF(
        truth + np.array([0.3, -0.2, 0.1]),
        np.diag([0.3**2, 0.3**2, 0.15**2]),
        robot,
        OdometryConfig(),
        gate=1e9,
        reject_ambiguous=False,  # no gate at all: every line would fit both walls
    )
    ekf.map = list(WALLS)
    for _ in range(20):
        ekf.update([_obs(truth, m, rng) for m in WALLS])
    err = ekf.pose - truth
    err[2] = math.remainder(err[2], 2 * math.pi)
    sd = np.sqrt(np.diag(ekf.cov))
    assert np.all(np.abs(err) < 4 * sd)
    assert sd[0] < 0.005 and sd[1] < 0.005 and sd[2] < math.radians(0.5)


def test_one_wall_leaves_the_along_wall_coordinate_unobservable(robot):
    truth = np.array([4.0, 3.0, 0.3])
    ekf = LineEKF(truth, np.diag([0.2**2, 0.2**2, 0.1**2]), robot, OdometryConfig())
    ekf.map = [WALLS[0]]
    for _ in range(10):
        ekf.update([_obs(truth, WALLS[0])])
    sd = np.sqrt(np.diag(ekf.cov))
    assert sd[0] == pytest.approx(0.2, rel=0.05)  # x0 runs along the partition: not observed
    assert sd[1] < 0.01


def test_gate_rejects_an_outlier_line(robot):
    truth = np.array([4.0, 3.0, 0.3])
    ekf = LineEKF(truth, np.diag([0.02**2, 0.02**2, 0.01**2]), robot, OdometryConfig())
    ekf.map = list(WALLS)
    outlier = _obs(truth, WALLS[0], bias=(math.radians(20), 0.0))
    good = _obs(truth, WALLS[1])
    fused = ekf.update([outlier, good])
    assert [m.observation for m, _ in fused] == [1]
    assert all(nis <= 9.21 for _, nis in fused)


def test_association_is_one_to_one(robot):
    truth = np.array([4.0, 3.0, 0.3])
    ekf = LineEKF(truth, np.diag([0.05**2, 0.05**2, 0.02**2]), robot, OdometryConfig())
    ekf.map = [WALLS[0]]
    twins = [_obs(truth, WALLS[0], bias=(0.0, 0.004)), _obs(truth, WALLS[0], bias=(0.0, -0.001))]
    matches = ekf.associate(twins)
    assert len(matches) == 1 and matches[0].observation == 1  # the closer one wins


def test_predict_grows_the_covariance(robot):
    ekf = LineEKF(np.zeros(3), np.zeros((3, 3)), robot, OdometryConfig())
    for _ in range(20):
        ekf.predict(0.02, 0.02)
    assert ekf.pose[0] == pytest.approx(0.4, abs=1e-9)
    assert np.all(np.linalg.eigvalsh(ekf.cov) > 0)


def test_a_wall_face_is_not_seen_from_behind(robot):
    # In the office behind the partition (y0 < 0) the robot sees the partition's other face,
    # 0.15 m further; it must not be taken for the F0 wall (y0 = 0) that faces the main room.
    truth = np.array([4.0, -1.0, math.pi / 2])
    ekf = LineEKF(truth, np.diag([0.2**2, 0.2**2, 0.05**2]), robot, OdometryConfig())
    ekf.map = [WALLS[0]]
    office_face = MapLine(-math.pi / 2, 0.15, facing=-1)  # y0 = -0.15
    assert not WALLS[0].seen_from(truth) and office_face.seen_from(truth)
    assert ekf.associate([_obs(truth, office_face)]) == []
    ekf.map = [WALLS[0], office_face]
    assert [m.map_index for m in ekf.associate([_obs(truth, office_face)])] == [1]


def test_an_uncertain_map_wall_weighs_less(robot):
    truth = np.array([4.0, 3.0, 0.3])
    wall = MapLine(0.0, 6.0, facing=1)
    shaky = MapLine(0.0, 6.0, facing=1, cov=np.diag([0.0, 0.1**2]))
    gains = []
    for m in (wall, shaky):
        ekf = LineEKF(truth, np.diag([0.2**2, 0.2**2, 0.01**2]), robot, OdometryConfig())
        ekf.map = [m]
        ekf.update([_obs(truth, m, bias=(0.0, 0.1))])  # the wall looks 10 cm further away
        gains.append(abs(ekf.pose[0] - truth[0]))
    # Scalar Kalman gain on x: P / (P + sigma_r^2 + sigma_wall^2).
    assert gains[0] == pytest.approx(0.1 * 0.04 / (0.04 + 1e-4), rel=1e-6)
    assert gains[1] == pytest.approx(0.1 * 0.04 / (0.04 + 1e-4 + 0.01), rel=1e-6)


def test_axis_heading_update(robot):
    # Any long wall of an orthogonal building fixes the heading up to quarter turns.
    truth = np.array([3.0, 2.0, 0.4])
    ekf = LineEKF(
        truth + np.array([0, 0, math.radians(3)]),
        np.diag([0.1, 0.1, 0.05**2]),
        robot,
        OdometryConfig(),
    )
    wall = MapLine(math.pi / 2, 5.0)  # a wall y0 = 5 that is not in the map
    fused = ekf.update_heading([_obs(truth, wall)])
    assert len(fused) == 1
    assert abs(ekf.pose[2] - truth[2]) < math.radians(0.5)
    # A line 20 degrees off the axes (a chair, a slanted leaf) fails the 1-dof gate.
    slanted = MapLine(math.pi / 2 + math.radians(20), 5.0)
    assert ekf.update_heading([_obs(truth, slanted)]) == []


def test_a_poorly_fitted_line_a_few_degrees_off_the_axes_is_no_heading_update(robot):
    # An edge 6 deg off the axes, fitted with a 2 deg sigma, passes the 1-dof chi-square gate
    # (6^2 / (2^2 + 1.5^2) = 5.8 < 6.63) and would pull the heading 2 deg the wrong way; the
    # limit on the innovation (3 deg) keeps it out, and a wall 2 deg off still goes in.
    truth = np.array([3.0, 2.0, 0.4])
    cov = np.diag([0.1, 0.1, math.radians(1.5) ** 2])
    sigma = np.diag([math.radians(2.0) ** 2, 0.01**2])
    edge = MapLine(math.pi / 2 + math.radians(6), 5.0)
    z, _ = predict_line(truth, edge)
    line = Line(float(z[0]), float(z[1]), sigma, 60, -0.6, 0.6)
    free = LineEKF(truth.copy(), cov, robot, OdometryConfig())
    assert len(free.update_heading([line])) == 1
    assert abs(free.pose[2] - truth[2]) > math.radians(2)
    limited = LineEKF(truth.copy(), cov, robot, OdometryConfig(), heading_max_rad=math.radians(3))
    assert limited.update_heading([line]) == []
    assert limited.pose[2] == truth[2]
    # A lost filter (the localiser lifts the limit) takes it, as without one.
    assert len(limited.update_heading([line], math.inf)) == 1
    limited = LineEKF(truth.copy(), cov, robot, OdometryConfig(), heading_max_rad=math.radians(3))
    wall = MapLine(math.pi / 2, 5.0)
    z, _ = predict_line(truth + np.array([0, 0, math.radians(2)]), wall)
    seen = Line(float(z[0]), float(z[1]), sigma, 60, -0.6, 0.6)
    assert len(limited.update_heading([seen])) == 1


def test_an_observation_two_walls_could_explain_is_left_out(robot):
    truth = np.array([4.0, 3.0, 0.0])
    near, far = MapLine(0.0, 6.0), MapLine(0.0, 6.3)  # e.g. a cupboard's face before a wall
    ekf = LineEKF(truth, np.diag([0.3**2, 0.3**2, 0.01**2]), robot, OdometryConfig())
    ekf.map = [near, far]
    assert ekf.associate([_obs(truth, near)]) == []
    sure = LineEKF(truth, np.diag([0.02**2, 0.02**2, 0.01**2]), robot, OdometryConfig())
    sure.map = [near, far]
    assert [m.map_index for m in sure.associate([_obs(truth, near)])] == [0]


def test_a_position_fix_moves_the_estimate_and_a_far_one_is_gated_out(robot):
    truth = np.array([10.5, 0.3, -math.pi / 2])  # in a doorway
    P = np.diag([0.15**2, 0.15**2, math.radians(3) ** 2])
    ekf = LineEKF(truth + np.array([0.3, -0.2, 0.0]), P, robot, OdometryConfig())
    R = np.diag([0.015**2, 0.07**2])
    nis = ekf.update_position(truth[:2], R, gate=13.82)
    assert nis == pytest.approx(0.3**2 / (0.15**2 + 0.015**2) + 0.2**2 / (0.15**2 + 0.07**2))
    assert abs(ekf.pose[0] - truth[0]) < 0.02 and abs(ekf.pose[1] - truth[1]) < 0.07
    assert ekf.cov[0, 0] < 0.015**2 * 1.01
    before = ekf.pose
    assert ekf.update_position(truth[:2] + np.array([0.5, 0.0]), R, gate=13.82) is None
    np.testing.assert_array_equal(ekf.pose, before)


def test_relocalising_takes_the_position_and_keeps_the_heading(robot):
    P = np.array([[0.01, 0.002, 0.001], [0.002, 0.02, 0.0005], [0.001, 0.0005, 0.003]])
    ekf = LineEKF(np.array([1.0, 2.0, 0.4]), P, robot, OdometryConfig())
    R = np.diag([0.015**2, 0.07**2])
    ekf.relocalise_position(np.array([3.0, -1.0]), R)
    np.testing.assert_allclose(ekf.pose, [3.0, -1.0, 0.4])
    np.testing.assert_allclose(ekf.cov[:2, :2], R)
    assert ekf.cov[2, 2] == 0.003 and np.all(ekf.cov[:2, 2] == 0)


@given(
    st.floats(-3, 3),
    st.floats(-3, 3),
    st.floats(-math.pi, math.pi),
    st.floats(-math.pi, math.pi),
    st.floats(0.0, 4.0),
    st.booleans(),
    st.integers(0, 2**31),
)
def test_the_gate_written_out_equals_the_matrix_form(x, y, th, a, r, map_cov, seed):
    # associate() computes v^T (H P H^T + R) v with scalars; the reference is the matrix
    # form of predict_line and observation_cov that the update uses.
    from slam.ekf import observation_cov

    rng = np.random.default_rng(seed)
    L = rng.standard_normal((3, 3)) * 0.1
    P = L @ L.T + 1e-4 * np.eye(3)
    m = MapLine(a, r, "wall", cov=np.diag([1e-4, 4e-4]) + 5e-5 if map_cov else None)
    pose = np.array([x, y, th])
    z_hat, H = predict_line(pose, m)
    d = m.r - (x * math.cos(a) + y * math.sin(a))
    assume(abs(d) > 1e-3)  # not on the wall itself
    m.facing = 1 if d > 0 else -1
    obs = Line(
        float(z_hat[0] + 0.05 * rng.standard_normal()),
        float(abs(z_hat[1] + 0.05 * rng.standard_normal())),
        np.array([[2e-4, 3e-5], [3e-5, 1e-4]]),
        30,
    )
    ekf = LineEKF(pose, P, robot=_Robot(), odometry=OdometryConfig(), gate=math.inf)
    ekf.map = [m]
    (match,) = ekf.associate([obs])
    v = np.array([math.remainder(obs.alpha - z_hat[0], 2 * math.pi), obs.r - z_hat[1]])
    S = H @ P @ H.T + observation_cov(pose, m, obs)
    assert match.mahalanobis2 == pytest.approx(float(v @ np.linalg.solve(S, v)), rel=1e-7)


class _Robot:
    track_m = 0.331
    axle_offset_m = 0.0


def test_a_pose_fix_corrects_the_heading_across_the_wrap_and_relocalises_it_all(robot):
    truth = np.array([10.5, 0.3, math.pi - 0.02])  # heading near +-180 deg
    P = np.diag([0.15**2, 0.15**2, math.radians(5) ** 2])
    ekf = LineEKF(truth + np.array([0.1, -0.1, 0.06]), P, robot, OdometryConfig())
    R = np.diag([0.05**2, 0.025**2, math.radians(1.5) ** 2])
    nis = ekf.update_position(truth, R, gate=16.27)
    assert nis is not None and nis < 16.27
    assert abs(ekf.pose[0] - truth[0]) < 0.05 and abs(ekf.pose[1] - truth[1]) < 0.03
    assert abs(math.remainder(ekf.pose[2] - truth[2], 2 * math.pi)) < math.radians(1.5)
    assert ekf.cov[2, 2] < math.radians(1.5) ** 2
    far = truth + np.array([0.0, 0.0, math.radians(30)])
    assert ekf.update_position(far, R, gate=16.27) is None
    ekf.relocalise_position(far, R)
    np.testing.assert_allclose(ekf.pose, [far[0], far[1], math.remainder(far[2], 2 * math.pi)])
    np.testing.assert_allclose(ekf.cov, R)
