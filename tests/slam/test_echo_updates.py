"""Single-echo EKF updates (slam.ekf.predict_echoes, LineEKF.update_echoes)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim import geometry as geo
from sim.sonar import SonarConfig, SonarModel
from slam.ekf import EchoModel, LineEKF, MapLine, predict_echoes
from slam.localizer import Localizer, LocalizerConfig, scene_line_map
from slam.odometry import OdometryConfig

# The F0 walls as the filter starts with them: the partition (y = 0, seen from y > 0) and the
# east wall (x = 0, seen from x > 0), over the stretches found with F0.
WALLS = [
    MapLine(-math.pi / 2, 0.0, "partition", 0.0, 4.0),  # along it: x
    MapLine(math.pi, 0.0, "east wall", -5.0, 0.0),  # along it: -y
]


def _model(robot, sigma=0.005) -> EchoModel:
    return EchoModel.of_ring(robot, SonarConfig(), sigma)


def _walls():
    return [MapLine(w.alpha, w.r, w.name, w.t0, w.t1) for w in WALLS]


@settings(max_examples=60, deadline=None)
@given(x=st.floats(0.25, 1.2), y=st.floats(0.25, 1.2), th=st.floats(-math.pi, math.pi))
def test_echo_jacobian_matches_numerical_differences(robot, x, y, th):
    """Wherever the echo exists on both sides of the step. The cone's edge is no kink: 1 / cos
    e has zero slope at e = 0 (3,000 random poses: 80,000 derivatives within 1e-9)."""
    model, pose, eps = _model(robot), np.array([x, y, th]), 1e-6
    pred = predict_echoes(pose, model, _walls())
    for k, analytic in enumerate((pred.d_x, pred.d_y, pred.d_theta)):
        d = np.zeros(3)
        d[k] = eps
        plus = predict_echoes(pose + d, model, _walls()).range
        minus = predict_echoes(pose - d, model, _walls()).range
        both = np.isfinite(pred.range) & np.isfinite(plus) & np.isfinite(minus)
        assert both.any()
        num = (plus[both] - minus[both]) / (2 * eps)
        assert np.allclose(num, analytic[both], atol=1e-5)


def test_predicted_echoes_are_the_simulators_off_the_advrob_walls(robot, advrob):
    """Where one wall of the scene's map explains an echo, the prediction is the noise-free
    simulator's reading, or longer when something else is nearer (furniture, a short face)."""
    sonar = SonarModel(SonarConfig(), advrob.sonar)
    walls = scene_line_map(advrob, 0.3)
    model, rng = _model(robot), np.random.default_rng(3)
    mounts = np.column_stack([robot.sonar_xy, robot.sonar_yaw])
    diff = []
    for _ in range(400):
        pose = np.array([rng.uniform(0.3, 12.0), rng.uniform(0.3, 8.0), rng.uniform(-3.1, 3.1)])
        z = sonar.exact_mounted(mounts, geo.compose(advrob.f0_pose, pose))
        rho = np.sort(predict_echoes(pose, model, walls, 0.05).range, axis=1)
        one = np.isfinite(rho[:, 0]) & np.isfinite(z)
        one[one] = rho[one, 1] - rho[one, 0] > 0.05
        diff.extend(z[one] - rho[one, 0])
    diff = np.array(diff)
    assert len(diff) > 500
    assert np.mean(np.abs(diff) < 1e-3) > 0.9  # measured 0.95
    assert np.all(diff < 1e-3)  # never longer: the nearest surface answers


def _filter(robot, pose, cov) -> LineEKF:
    ekf = LineEKF(pose, cov, robot, OdometryConfig())
    ekf.map = _walls()
    return ekf


def test_echoes_of_the_two_f0_walls_localise_the_pose(robot):
    truth = np.array([0.6, 0.7, math.radians(30)])
    model, rng = _model(robot), np.random.default_rng(0)
    start = truth + np.array([0.03, -0.03, math.radians(1.5)])
    ekf = _filter(robot, start, np.diag([0.05, 0.05, 0.03]) ** 2)
    exact = predict_echoes(truth, model, _walls()).range.min(axis=1)
    assert np.isfinite(exact).sum() >= 4
    for _ in range(20):
        ekf.update_echoes(exact + 0.005 * rng.standard_normal(len(exact)), model, 6.63, 0.05, 0.1)
    err = ekf.pose - truth
    err[2] = math.remainder(err[2], 2 * math.pi)
    sd = np.sqrt(np.diag(ekf.cov))
    assert np.all(np.abs(err) < 4 * sd)
    assert sd[0] < 0.005 and sd[1] < 0.005 and sd[2] < math.radians(0.5)


def test_the_floor_keeps_thousands_of_echoes_from_shrinking_the_estimate_to_nothing(robot):
    truth = np.array([0.6, 0.7, math.radians(30)])
    model = _model(robot)
    exact = predict_echoes(truth, model, _walls()).range.min(axis=1)
    sd = {}
    for floor in (0.0, 0.005):
        ekf = _filter(robot, truth, np.diag([0.05, 0.05, 0.03]) ** 2)
        for _ in range(500):
            ekf.update_echoes(exact, model, 6.63, 0.05, 0.1, floor_m=floor)
        sd[floor] = np.sqrt(ekf.cov[0, 0])
    assert sd[0.0] < 0.0005
    assert sd[0.005] > 0.002


def test_an_echo_off_furniture_in_front_of_a_wall_is_gated_out(robot):
    truth = np.array([0.6, 0.7, math.radians(30)])
    model = _model(robot)
    exact = predict_echoes(truth, model, _walls()).range.min(axis=1)
    seen = np.flatnonzero(np.isfinite(exact))
    z = exact.copy()
    z[seen[0]] -= 0.15  # a chair leg 15 cm in front of the wall
    ekf = _filter(robot, truth, np.diag([0.01, 0.01, 0.005]) ** 2)
    fused, nis = ekf.update_echoes(z, model, 6.63, 0.05, 0.1)
    assert seen[0] not in fused
    assert set(fused) == set(seen[1:])
    assert np.all(nis <= 6.63)


@pytest.mark.parametrize("cap", [None, 0.1])
def test_an_uncertain_filter_takes_no_echo_it_could_not_tell_from_clutter(robot, cap):
    """The 20-tour mission's lap 15: the estimate 44 cm short of the partition with a std
    of 22 cm, the robot truly 1.25 m from it, and the echoes off a plant 0.6 m in front of it.
    The gate takes them as the partition's and the filter locks on, 44 cm off with a std of
    5 mm; with ``max_sigma_m`` (10 cm) they wait for a line or a place fix."""
    model = _model(robot)
    truth = np.array([2.0, 1.25, -math.pi / 2])  # facing the partition (y = 0)
    est = truth - np.array([0.0, 0.44, 0.0])
    plant = predict_echoes(est, model, _walls()).range.min(axis=1)  # what the plant returns
    assert np.isfinite(plant).sum() >= 2
    ekf = _filter(robot, est, np.diag([0.10, 0.22, math.radians(3.0)]) ** 2)
    for _ in range(20):
        ekf.update_echoes(plant, model, 6.63, 0.05, 0.1, max_sigma_m=cap or math.inf)
    sd_y = math.sqrt(ekf.cov[1, 1])
    if cap is None:
        assert abs(ekf.pose[1] - est[1]) < 0.02 and sd_y < 0.01  # locked on, 44 cm off
    else:
        assert np.allclose(ekf.pose, est) and sd_y == pytest.approx(0.22)


def test_an_echo_two_walls_could_give_is_left_out(robot):
    # Turned towards the corner until a beam looks into it: as far from both walls.
    model = _model(robot)
    for deg in range(-180, 180):
        pose = np.array([0.5, 0.5, math.radians(deg)])
        rho = np.sort(predict_echoes(pose, model, _walls()).range, axis=1)
        gap = np.full(len(rho), math.inf)
        both = np.isfinite(rho[:, 1])
        gap[both] = rho[both, 1] - rho[both, 0]
        corner = np.flatnonzero(gap <= 0.05)
        if len(corner):
            break
    assert len(corner) > 0
    ekf = _filter(robot, pose, np.diag([0.01, 0.01, 0.005]) ** 2)
    fused, _ = ekf.update_echoes(rho[:, 0], model, 6.63, 0.05, 0.1)
    assert not set(fused) & set(corner)


def test_a_wall_off_its_seen_stretch_gives_no_predicted_echo(robot):
    pose = np.array([6.0, 0.6, math.radians(90)])  # beside the partition, beyond x = 4
    pred = predict_echoes(pose, _model(robot), _walls())
    assert not np.isfinite(pred.range).any()
    wider = [MapLine(-math.pi / 2, 0.0, "partition", 0.0, 8.0)]
    assert np.isfinite(predict_echoes(pose, _model(robot), wider).range).any()


def test_echo_updates_take_the_sonars_cone(robot):
    wide = SonarConfig(cone_half_angle_deg=20.0, range_max_m=2.0)
    loc = Localizer(robot, LocalizerConfig(echo_updates=True), sonar=wide)
    assert loc.echo_model.half_angle == pytest.approx(math.radians(20.0))
    assert loc.echo_model.range_max == 2.0 and loc.sonar_range_m == 2.0  # and its reach
    default = Localizer(robot, LocalizerConfig(echo_updates=True)).echo_model
    assert default.half_angle == pytest.approx(math.radians(15.0))  # CoppeliaSim's
    assert Localizer(robot, LocalizerConfig(echo_updates=False)).echo_model is None
