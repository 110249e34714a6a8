"""Odometry: eq. 5.7-5.9 at the axle, mapped to the reference point; Jacobians checked."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sim.simulator import DriveConfig, SimConfig, Simulator
from slam.odometry import Odometry, OdometryConfig, propagate

CFG = OdometryConfig(k_r_m=1e-4, k_l_m=2e-4)


def _num_jac(f, x, eps=1e-7):
    x = np.asarray(x, float)
    cols = []
    for i in range(len(x)):
        d = np.zeros_like(x)
        d[i] = eps
        diff = f(x + d) - f(x - d)
        diff[2] = math.remainder(diff[2], 2 * math.pi)
        cols.append(diff / (2 * eps))
    return np.column_stack(cols)


@given(th=st.floats(-3.1, 3.1), ds_r=st.floats(-0.06, 0.06), ds_l=st.floats(-0.06, 0.06))
def test_jacobians_match_finite_differences(th, ds_r, ds_l):
    pose = np.array([1.0, 2.0, th])
    _, F, _ = propagate(pose, ds_r, ds_l, 0.331, 0.0445, CFG)
    F_num = _num_jac(lambda p: propagate(p, ds_r, ds_l, 0.331, 0.0445, CFG)[0], pose)
    assert np.allclose(F, F_num, atol=1e-6)
    # The noise Jacobian G (in Q = G diag(k |ds|) G^T) against the wheel increments.
    G_num = _num_jac(
        lambda u: propagate(pose, u[0], u[1], 0.331, 0.0445, CFG)[0], np.array([ds_r, ds_l])
    )
    Q_num = G_num @ np.diag([CFG.k_r_m * abs(ds_r), CFG.k_l_m * abs(ds_l)]) @ G_num.T
    _, _, Q = propagate(pose, ds_r, ds_l, 0.331, 0.0445, CFG)
    assert np.allclose(Q, Q_num, atol=1e-10)


def test_dead_reckoning_follows_an_ideal_simulator(empty_room, robot):
    sim = Simulator(
        empty_room,
        robot,
        SimConfig(drive=DriveConfig(latency_steps=0)),
        np.random.default_rng(0),
        start_pose=np.array([3.0, 3.0, 0.2]),
    )
    frame = sim.reset()
    odo = Odometry(robot, CFG, frame.true_pose)
    odo.update(frame.wheel_angles)
    for k in range(400):
        frame = sim.step(np.array([4.0 + 2 * math.sin(k / 30), 4.5]))
        odo.update(frame.wheel_angles)
    # Midpoint integration of each 5 cm step against the exact arc: sub-millimetre over 7 m.
    assert np.hypot(*(odo.pose[:2] - frame.true_pose[:2])) < 1e-3
    assert abs(math.remainder(odo.pose[2] - frame.true_pose[2], 2 * math.pi)) < 1e-6
    assert np.all(np.linalg.eigvalsh(odo.cov) > 0)


def test_covariance_matches_monte_carlo(robot):
    """Noise on the wheel increments with the model's variances gives the propagated spread."""
    rng = np.random.default_rng(1)
    steps = [(0.04, 0.03)] * 50
    odo = Odometry(robot, CFG, np.zeros(3))
    for ds_r, ds_l in steps:
        odo.pose, F, Q = odo.step(odo.pose, ds_r, ds_l)
        odo.cov = F @ odo.cov @ F.T + Q
    finals = []
    for _ in range(4000):
        p = np.zeros(3)
        for ds_r, ds_l in steps:
            e = rng.standard_normal(2) * np.sqrt([CFG.k_r_m * ds_r, CFG.k_l_m * ds_l])
            p, _, _ = propagate(
                p, ds_r + e[0], ds_l + e[1], robot.track_m, robot.axle_offset_m, CFG
            )
        finals.append(p)
    mc = np.cov(np.array(finals).T)
    assert np.sqrt(np.diag(mc)) == pytest.approx(np.sqrt(np.diag(odo.cov)), rel=0.08)


def test_an_encoder_glitch_is_refused_and_the_previous_increment_used(empty_room, robot):
    """A count jump faster than the wheel can turn is not motion: the odometry takes that
    wheel's previous increment instead, so it ends where the glitch-free run ends."""
    from sim.faults import FaultConfig

    def run(faults, dt):
        cfg = SimConfig(drive=DriveConfig(latency_steps=0), faults=faults)
        sim = Simulator(empty_room, robot, cfg, np.random.default_rng(0))
        frame = sim.reset()
        odo = Odometry(robot, CFG, frame.true_pose, dt=dt)
        odo.update(frame.wheel_angles)
        for k in range(80):
            frame = sim.step(np.array([4.0 + 2 * math.sin(k / 30), 4.5]))
            odo.update(frame.wheel_angles)
        return odo

    glitch = FaultConfig(encoder_glitches=[{"t_s": 2.0, "wheel": "left", "jump_rad": 0.8}])
    clean = run(FaultConfig(), 0.05)
    fixed = run(glitch, 0.05)
    assert clean.glitches == []
    assert len(fixed.glitches) == 1 and fixed.glitches[0][0] == 0
    assert fixed.glitches[0][1] == pytest.approx(0.8, abs=0.02)  # the jump over the motion
    # Both wheels' speeds change slowly here: one step's stand-in is off by < 0.2 mm.
    assert np.hypot(*(fixed.pose[:2] - clean.pose[:2])) < 1e-3
    assert abs(fixed.pose[2] - clean.pose[2]) < math.radians(0.1)
    # Without the reading period (or with the test off) the jump is taken as motion.
    taken = run(glitch, None)
    assert taken.glitches == []
    assert abs(taken.pose[2] - clean.pose[2]) > math.radians(10.0)


def _drives(scene, robot, sim_cfg, windows=150, steps=60) -> list[tuple]:
    """``windows`` drives of ``steps`` readings on ``sim_cfg``'s drive, each from a fresh start
    at random constant wheel speeds: (true start, encoder readings, true end) of each."""
    out = []
    for i in range(windows):
        rng = np.random.default_rng(i)
        start = np.array([5.0, 5.0, rng.uniform(-math.pi, math.pi)])
        sim = Simulator(scene, robot, sim_cfg, rng, start_pose=start)
        frames = [sim.reset()]
        u = rng.uniform(-0.5, 1.0, 2) * robot.max_wheel_speed_rad_s
        frames += [sim.step(u) for _ in range(steps)]
        out.append((frames[0].true_pose, [f.wheel_angles for f in frames], frames[-1].true_pose))
    return out


def _mean_nees(robot, odo_cfg: OdometryConfig, drives) -> float:
    """Mean NEES of dead reckoning's end pose over the drives, against the truth."""
    nees = []
    for start, readings, end in drives:
        odo = Odometry(robot, odo_cfg, start)
        for angles in readings:
            odo.update(angles)
        e = end - odo.pose
        e[2] = math.remainder(e[2], 2 * math.pi)
        nees.append(e @ np.linalg.solve(odo.cov, e))
    return float(np.mean(nees))


def test_the_noise_model_fits_the_default_drive(empty_room, robot):
    """On the default run's drive (slip 0.5 cm/sqrt(m) per wheel, the calibrated systematic
    errors), 3 s of dead reckoning: with k = 0.005^2 the covariance is consistent (mean NEES
    of 150 drives inside the two-sided 95 % band of chi-square(3)), with half that it is
    overconfident, and twice it (the localiser's default until the thirteenth session,
    configs/cautious.yaml) is cautious (below the band); the default takes k = 0.005^2."""
    from scipy.stats import chi2

    from slam.config import RunConfig

    cfg = RunConfig()
    odo = cfg.localisation.odometry
    drives = _drives(empty_room, robot, cfg.sim)
    lo, hi = chi2.ppf([0.025, 0.975], 3 * len(drives)) / len(drives)
    slip = cfg.sim.drive.slip_sigma_m_per_sqrt_m**2

    def with_k(k: float) -> OdometryConfig:
        return odo.model_copy(update={"k_r_m": k, "k_l_m": k})

    assert lo < _mean_nees(robot, with_k(slip), drives) < hi
    assert _mean_nees(robot, with_k(slip / 2), drives) > hi
    assert _mean_nees(robot, with_k(2 * slip), drives) < lo
    assert odo.k_r_m == odo.k_l_m == slip
