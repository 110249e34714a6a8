"""The sonar Hough extractor on simulated returns: accuracy and comparison with RANSAC."""

from __future__ import annotations

import math

import numpy as np

from sim import geometry as geo
from sim.simulator import DriveConfig, SimConfig, Simulator
from sim.sonar import SonarConfig
from slam.hough import HoughConfig, _take_support, _vote_kernel, hough_lines
from slam.lines import line_in_frame
from slam.odometry import Odometry, OdometryConfig
from slam.scan import ScanBuffer, ScanConfig
from slam.segment import SegmentConfig, ransac


def _drive_along_partition(advrob, robot, seed):
    """Drive east 0.6 m south of the partition (face y = 0.197), ideal drive, noisy sonar."""
    cfg = SimConfig(
        drive=DriveConfig(latency_steps=0),
        sonar=SonarConfig(profile="coppeliasim", sigma_range_m=0.005),
    )
    sim = Simulator(
        advrob,
        robot,
        cfg,
        np.random.default_rng(seed),
        start_pose=np.array([-3.0, 0.197 - 0.6, 0.0]),
    )
    frame = sim.reset()
    odo = Odometry(robot, OdometryConfig(k_r_m=1e-6, k_l_m=1e-6), frame.true_pose)
    odo.update(frame.wheel_angles)
    buf = ScanBuffer(ScanConfig(length_m=3.0), robot.sonar_xy, robot.sonar_yaw)
    for _ in range(80):
        frame = sim.step(np.array([5.0, 5.0]))
        odo.update(frame.wheel_angles)
        buf.add(odo.pose, odo.cov, frame.sonar_ranges)
    return buf.points(odo.pose, odo.cov), frame.true_pose


def test_hough_finds_the_partition_to_a_centimetre_and_a_degree(advrob, robot):
    errors = []
    for seed in range(5):
        bp, truth = _drive_along_partition(advrob, robot, seed)
        segs = hough_lines(bp, HoughConfig(), SegmentConfig(min_points=20))
        walls = [line_in_frame(s.line, truth) for s in segs]
        best = min(walls, key=lambda w: abs(geo.wrap_angle(w[0] - math.pi / 2)))
        errors.append((geo.wrap_angle(best[0] - math.pi / 2), best[1] - 0.197))
        assert max(s.line.n_points for s in segs) >= 20
    err = np.array(errors)
    assert np.max(np.abs(np.degrees(err[:, 0]))) < 1.0
    assert np.max(np.abs(err[:, 1])) < 0.01


def test_axis_points_bias_ransac_but_not_the_hough_vote(advrob, robot):
    bp, truth = _drive_along_partition(advrob, robot, 0)
    hough = hough_lines(bp, HoughConfig(), SegmentConfig(min_points=20))
    rs = ransac(bp.pts, bp.cov, SegmentConfig(min_points=20), np.random.default_rng(0))

    def partition_r(segs):
        walls = [line_in_frame(s.line, truth) for s in segs]
        return min(
            (w for w in walls if abs(geo.wrap_angle(w[0] - math.pi / 2)) < 0.1),
            key=lambda w: abs(w[1] - 0.197),
        )[1]

    assert abs(partition_r(hough) - 0.197) < abs(partition_r(rs) - 0.197)
    # RANSAC also reports smear lines parallel to the wall, closer to the robot.
    assert len(rs) > len(hough)


def _votes_numpy(sensor_xy, sensor_yaw, ranges, offsets, cfg: HoughConfig):
    """The vote written as numpy array operations: the compiled kernel's reference (the same
    arithmetic: the beam turned by each offset, bins counted in steps from -pi)."""
    step = math.radians(cfg.phi_step_deg)
    c0, s0 = np.cos(sensor_yaw)[:, None], np.sin(sensor_yaw)[:, None]
    c = c0 * np.cos(offsets)[None] - s0 * np.sin(offsets)[None]
    s = s0 * np.cos(offsets)[None] + c0 * np.sin(offsets)[None]
    rho = sensor_xy[:, 0, None] * c + sensor_xy[:, 1, None] * s + ranges[:, None]
    n_phi, n_rho = round(360.0 / cfg.phi_step_deg), round(cfg.rho_max_m / cfg.rho_step_m)
    u = (sensor_yaw[:, None] + math.pi) * (1.0 / step) + offsets[None] * (1.0 / step)
    u = np.where(rho < 0, u + 0.5 * n_phi, u)
    rho = np.abs(rho)
    i = np.floor(u).astype(int) % n_phi
    j = np.floor(rho / cfg.rho_step_m).astype(int)
    ok = j < n_rho
    n_used = int(j[ok].max()) + 2 if ok.any() else 1
    flat = np.where(ok, i * n_used + j, -1)
    acc = np.bincount(flat[ok], minlength=n_phi * n_used).reshape(n_phi, n_used)
    return flat, acc


def test_the_compiled_vote_is_the_numpy_vote_exactly(advrob, robot):
    # Cell for cell, including returns whose tangent line passes behind the origin (flipped)
    # and returns beyond rho_max (no vote); with the sonar buffer's own numbers.
    rng = np.random.default_rng(5)
    cfg = HoughConfig(rho_max_m=3.0)
    half, step = math.radians(cfg.cone_half_angle_deg), math.radians(cfg.phi_step_deg)
    offsets = np.arange(-half, half + 1e-9, step)
    for n in (1, 7, 400):
        xy = rng.uniform(-3.0, 3.0, (n, 2))
        yaw = rng.uniform(-4.0, 4.0, n)
        r = rng.uniform(0.05, 1.0, n)
        flat, acc = _vote_kernel(xy, yaw, r, offsets, step, cfg.rho_step_m, 360, 300)
        want_flat, want_acc = _votes_numpy(xy, yaw, r, offsets, cfg)
        assert np.array_equal(flat, want_flat) and np.array_equal(acc, want_acc)
        assert (flat < 0).any() or n < 400
        # Each cell holds its vote's line: the tangent line at yaw + offset, normal flipped
        # when it passes behind the origin.
        phi = yaw[:, None] + offsets[None]
        rho = xy[:, :1] * np.cos(phi) + xy[:, 1:] * np.sin(phi) + r[:, None]
        phi, rho = np.where(rho < 0, phi + math.pi, phi), np.abs(rho)
        n_used = acc.shape[1]
        ok = flat >= 0
        centre_phi = -math.pi + (flat[ok] // n_used + 0.5) * step
        centre_rho = (flat[ok] % n_used + 0.5) * cfg.rho_step_m
        assert np.all(np.abs(geo.wrap_angle(phi[ok] - centre_phi)) <= 0.5 * step + 1e-9)
        assert np.all(np.abs(rho[ok] - centre_rho) <= 0.5 * cfg.rho_step_m + 1e-9)
        assert np.all(rho[~ok] >= cfg.rho_max_m - 1e-9)
    bp, _ = _drive_along_partition(advrob, robot, 0)
    got = _vote_kernel(bp.sensor_xy, bp.sensor_yaw, bp.ranges, offsets, step, 0.01, 360, 600)
    want = _votes_numpy(bp.sensor_xy, bp.sensor_yaw, bp.ranges, offsets, HoughConfig())
    assert all(np.array_equal(g, w) for g, w in zip(got, want, strict=True))


def test_a_peaks_support_is_the_numpy_selection_exactly(advrob, robot):
    # The compiled selection against the array formulation it replaced: the supporting
    # returns (both sides of the origin), their votes retired, the rest left active; every
    # row not marked dirty still has its first maximum where the peak search last saw it.
    bp, _ = _drive_along_partition(advrob, robot, 0)
    cfg = HoughConfig()
    half, step = math.radians(cfg.cone_half_angle_deg), math.radians(cfg.phi_step_deg)
    offsets = np.arange(-half, half + 1e-9, step)
    beam = np.column_stack([np.cos(bp.sensor_yaw), np.sin(bp.sensor_yaw)])
    cos_cone = math.cos(half + step)
    rng = np.random.default_rng(3)
    flipped = 0
    for _ in range(40):
        flat, acc = _vote_kernel(
            bp.sensor_xy, bp.sensor_yaw, bp.ranges, offsets, step, 0.01, 360, 600
        )
        active = rng.random(len(bp.ranges)) < 0.8
        i, j = np.unravel_index(rng.choice(np.flatnonzero(acc > 2)), acc.shape)
        n = np.array([math.cos(-math.pi + (i + 0.5) * step), math.sin(-math.pi + (i + 0.5) * step)])
        rho = (j + 0.5) * cfg.rho_step_m
        sn, cos_off = bp.sensor_xy @ n, beam @ n
        fwd = (cos_off >= cos_cone) & (np.abs(sn + bp.ranges - rho) < cfg.support_m)
        bwd = (cos_off <= -cos_cone) & (np.abs(sn - bp.ranges - rho) < cfg.support_m)
        want = np.nonzero(active & (fwd | bwd))[0]
        want_acc = acc.copy().reshape(-1)
        np.subtract.at(want_acc, flat[want][flat[want] >= 0], 1)
        want_active = active.copy()
        want_active[want] = False
        row_best, dirty = np.argmax(acc, axis=1), np.zeros(len(acc), dtype=bool)
        idx, side = _take_support(
            acc.reshape(-1), acc.shape[1], row_best, dirty, flat, bp.sensor_xy, beam,
            bp.ranges, active, n[0], n[1], rho, cos_cone, cfg.support_m,
        )  # fmt: skip
        assert np.array_equal(idx, want) and np.array_equal(side, np.where(fwd[want], 1.0, -1.0))
        assert np.array_equal(acc.reshape(-1), want_acc) and np.array_equal(active, want_active)
        assert np.array_equal(row_best[~dirty], np.argmax(acc, axis=1)[~dirty])
        assert 0 < dirty.sum() < len(acc)
        flipped += int(bwd[want].sum())
    assert flipped > 0
