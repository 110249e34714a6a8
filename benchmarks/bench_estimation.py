"""Line extraction and EKF step times (one core).

* Line extraction: split-and-merge with the weighted polar fits on a 722-point ordered scan
  (the size of the classic line-extraction comparison: a 180 deg laser scan at 0.25 deg), here
  of a 6 x 4 m room with a pillar seen from inside, ranges with 1 cm noise and the
  covariances of ``slam.lines.polar_to_points``. Target: >= 2,000 scans/s.
* EKF: one predict from wheel increments plus one update with two observed lines matched to
  the two F0 walls (association, gating and the two filterpy updates included).
  Target: <= 100 us.
* Door approach fix (``navigation.doorfix``): one fix from 30 readings of a straight approach
  to advRob's left door, 0.2 m off its centre line, the guess 10 cm wrong in depth. No target
  (the tour takes three, one per crossing but the one out of the west office).
"""

from __future__ import annotations

import os

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")

import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _machine import machine_line, verdict

from navigation.doorfix import DoorModel
from sim import geometry as geo
from sim.compiled import compile_scene
from sim.robot import RobotSpec, p3dx
from sim.scene import load_scene
from sim.sonar import SonarConfig, SonarModel
from slam.ekf import LineEKF, MapLine, predict_line
from slam.lines import Line, polar_to_points
from slam.odometry import OdometryConfig
from slam.segment import SegmentConfig, split_and_merge

TARGET_SCANS_PER_S = 2_000
TARGET_EKF_US = 100.0
REPEATS = 7  # the EKF step is timed as the best of this many passes (timeit's rule)
N_BEAMS = 722


def _room_scan(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Ranges of 722 beams over 180 deg from (1.5, 1.2) facing +x in a 6 x 4 m room with a
    0.4 m square pillar at (4, 2.5), exact by ray casting, plus 1 cm noise."""
    theta = np.linspace(-math.pi / 2, math.pi / 2, N_BEAMS)
    o = np.array([1.5, 1.2])
    room = [((0, 0), (6, 0)), ((6, 0), (6, 4)), ((6, 4), (0, 4)), ((0, 4), (0, 0))]
    px, py, h = 4.0, 2.5, 0.2
    pillar = [
        ((px - h, py - h), (px + h, py - h)),
        ((px + h, py - h), (px + h, py + h)),
        ((px + h, py + h), (px - h, py + h)),
        ((px - h, py + h), (px - h, py - h)),
    ]
    u = np.column_stack([np.cos(theta), np.sin(theta)])
    best = np.full(N_BEAMS, np.inf)
    for a, b in room + pillar:
        a, d = np.asarray(a, float), np.asarray(b, float) - np.asarray(a, float)
        den = u[:, 0] * (-d[1]) - u[:, 1] * (-d[0])
        with np.errstate(divide="ignore", invalid="ignore"):
            w = a - o
            t = (w[0] * (-d[1]) - w[1] * (-d[0])) / den
            s = (u[:, 0] * w[1] - u[:, 1] * w[0]) / den
        hit = (np.abs(den) > 1e-12) & (t > 0) & (s >= 0) & (s <= 1)
        best = np.where(hit & (t < best), t, best)
    rho = best + 0.01 * rng.standard_normal(N_BEAMS)
    return polar_to_points(rho, theta, 0.01, math.radians(0.1))


def bench_lines() -> None:
    pts, cov = _room_scan(np.random.default_rng(0))
    cfg = SegmentConfig(min_points=10, min_length_m=0.2, split_m=0.05, max_gap_m=0.3)
    segs = split_and_merge(pts, cov, cfg)
    best = math.inf
    for _ in range(5):
        n = 200
        t0 = time.perf_counter()
        for _ in range(n):
            split_and_merge(pts, cov, cfg)
        best = min(best, (time.perf_counter() - t0) / n)
    rate = 1.0 / best
    print(
        f"line extraction: {N_BEAMS}-point scan -> {len(segs)} lines "
        f"({', '.join(str(s.line.n_points) for s in segs)} points); {1e3 * best:.2f} ms/scan = "
        f"{rate:,.0f} scans/s, target >= {TARGET_SCANS_PER_S:,}: "
        f"{verdict(rate >= TARGET_SCANS_PER_S)}"
    )


def _observed(pose: np.ndarray, m: MapLine, rng: np.random.Generator) -> Line:
    z, _ = predict_line(pose, m)
    cov = np.diag([math.radians(1.0) ** 2, 0.01**2])
    a, r = z + rng.multivariate_normal(np.zeros(2), cov)
    return Line(float(a), float(r), cov, 40, -0.5, 0.5)


def bench_ekf() -> None:
    rng = np.random.default_rng(0)
    robot = RobotSpec()
    pose = np.array([1.0, 0.8, 0.3])
    ekf = LineEKF(pose, np.diag([1e-4, 1e-4, 1e-4]), robot, OdometryConfig())
    # The F0 walls x = 0 and y = 0 (normals pointing away from the room, r = 0).
    ekf.map = [MapLine(math.pi, 0.0, "x_wall"), MapLine(-math.pi / 2, 0.0, "y_wall")]
    n, fused = 2000, 0
    obs = [[_observed(pose, m, rng) for m in ekf.map] for _ in range(n)]
    best = math.inf
    for _ in range(REPEATS):
        ekf.kf.x, ekf.kf.P = pose.reshape(3, 1).copy(), np.diag([1e-4, 1e-4, 1e-4])
        t0 = time.perf_counter()
        for lines in obs:
            ekf.predict(1e-4, 1e-4)
            fused += len(ekf.update(lines))
        best = min(best, (time.perf_counter() - t0) / n)
    share = fused / (REPEATS * 2 * n)
    assert share > 0.9, f"only {100 * share:.0f} % of the lines matched"
    us = 1e6 * best
    print(
        f"EKF predict + update with 2 lines: {us:.0f} us ({100 * share:.1f} % of the lines "
        f"passed the gate and were fused), target <= {TARGET_EKF_US:.0f}: "
        f"{verdict(us <= TARGET_EKF_US)}"
    )


def bench_door_fix() -> None:
    robot = p3dx()
    scene = compile_scene(load_scene("advrob"), robot, "advrob")
    door = scene.scene.doorway("left_door")
    opening = np.asarray(door.opening, dtype=float)
    frame = np.array([*opening.mean(axis=0), math.pi / 2])  # from the main room, northwards
    leaves = tuple(geo.transform_points(geo.inverse(frame), p) for p in scene.scene.leaves_of(door))
    cfg = SonarConfig(profile="coppeliasim", sigma_range_m=0.005)
    sonar = SonarModel(cfg, scene.sonar)
    mounts = np.ascontiguousarray(np.column_stack([robot.sonar_xy, robot.sonar_yaw]))
    width = float(np.ptp(opening[:, 0]))
    models = {
        "the doorway": DoorModel(width, door.depth, cfg, mounts, leaves=leaves),
        "the scene's faces within 2 m": DoorModel(
            width, door.depth, cfg, mounts, faces=scene.faces_near(frame[:2], 2.0, frame)
        ),
    }
    s = np.arange(30)[::-1] * 0.0125  # 0.25 m/s at 20 Hz
    poses = np.column_stack([-0.55 - s, np.full(30, -0.2), np.zeros(30)])
    rng = np.random.default_rng(0)
    world = geo.transform_poses(frame, poses)
    ranges = np.array([sonar.add_noise(sonar.exact_mounted(mounts, p), rng) for p in world])
    rel = geo.transform_poses(geo.inverse(poses[-1]), poses)
    guess = np.array([poses[-1, 0] + 0.1, 0.0, 0.0])
    for name, model in models.items():
        loc = model.locate(rel, ranges, guess)  # compiles the kernels on a first run
        best = math.inf
        for _ in range(5):
            t0 = time.perf_counter()
            for _ in range(5):
                loc = model.locate(rel, ranges, guess)
            best = min(best, (time.perf_counter() - t0) / 5)
        assert loc is not None and abs(loc.w + 0.2) < 0.02, loc
        print(
            f"door approach fix against {name} (30 readings, 0.2 m off the centre line): "
            f"{1e3 * best:.0f} ms, found {100 * loc.w:+.1f} cm across, "
            f"{100 * (loc.u - poses[-1, 0]):+.1f} cm along (no target)"
        )


def main() -> None:
    print(machine_line())
    bench_lines()
    bench_ekf()
    bench_door_fix()


if __name__ == "__main__":
    main()
