"""Occupancy-grid update and pose-graph optimisation times (one core).

* Grid: the 16 sonar readings of every step of the default mission (seed 0), fused at the true
  poses into a 5 cm grid; time per reading. Target: <= 200 us.
* Pose graph: 1,200 keyframes of a robot driving laps 1 m inside a 8 x 6 m room, seeing the
  nearest wall at every keyframe (two walls fixed as in F0, two as landmarks), through
  ``slam.posegraph.PoseGraph`` with its default built-in line factors, then once more with the
  Python CustomFactor reference for comparison. Targets: iSAM2 update <= 1 ms median, batch
  Levenberg-Marquardt <= 100 ms.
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

from slam import pipeline
from slam.config import RunConfig
from slam.ekf import MapLine, predict_line
from slam.grid import make_grid
from slam.lines import Line
from slam.odometry import OdometryConfig, propagate
from slam.posegraph import GraphConfig, PoseGraph


def bench_grid() -> None:
    cfg = RunConfig(graph={"enabled": False}, grid={"evaluate": False})
    prepared = pipeline.prepare(cfg)
    result = pipeline.run(cfg, prepared=prepared)
    best, best_run = math.inf, math.inf
    for _ in range(3):
        # Reading by reading, as the pipeline updates it each step.
        grid = make_grid(cfg.grid, prepared.scene.f0_extent(), cfg.robot, cfg.sim.sonar)
        t0 = time.perf_counter()
        for pose, z in zip(result.truth_f0, result.ranges, strict=True):
            grid.update(pose, z)
        best = min(best, (time.perf_counter() - t0) / len(result.ranges))
        # A whole run at once, as the maps after a run are built.
        whole = make_grid(cfg.grid, prepared.scene.f0_extent(), cfg.robot, cfg.sim.sonar)
        t0 = time.perf_counter()
        whole.integrate(result.truth_f0, result.ranges)
        best_run = min(best_run, (time.perf_counter() - t0) / len(result.ranges))
    echoes = float(np.isfinite(result.ranges).sum(axis=1).mean())
    print(
        f"grid: {grid.width} x {grid.height} cells of {100 * grid.resolution:.0f} cm, "
        f"{len(result.ranges)} readings ({echoes:.1f} echoes of 16 on average), best of 3: "
        f"{1e6 * best:.0f} us per reading (update), target <= 200 us: "
        f"{verdict(best <= 200e-6)}; {1e6 * best_run:.0f} us per reading for a whole run "
        "(integrate)"
    )


def bench_graph(n_keyframes: int = 1200, factors: str = "builtin") -> None:
    robot = RunConfig().robot
    odo = OdometryConfig(k_r_m=4e-5, k_l_m=4e-5)
    rng = np.random.default_rng(0)
    walls = [
        MapLine(-math.pi / 2, 0.0),  # y = 0, fixed (F0)
        MapLine(math.pi, 0.0),  # x = 0, fixed (F0)
        MapLine(math.pi / 2, 6.0, facing=1, cov=np.diag([1e-4, 1e-3])),  # y = 6, landmark
        MapLine(0.0, 8.0, facing=1, cov=np.diag([1e-4, 1e-3])),  # x = 8, landmark
    ]
    graph = PoseGraph(GraphConfig(factors=factors, reassociate_gates_m=[]), robot, odo)
    pose = np.array([1.0, 1.0, 0.0])
    graph.start(0, pose, np.diag([1e-4, 1e-4, 1e-4]))
    corners = [(7.0, 1.0), (7.0, 5.0), (1.0, 5.0), (1.0, 1.0)]
    leg, seen = 0, set()
    for k in range(1, n_keyframes):
        tx, ty = corners[leg]
        dist = math.hypot(tx - pose[0], ty - pose[1])
        heading = math.atan2(ty - pose[1], tx - pose[0])
        dth = math.remainder(heading - pose[2], 2 * math.pi)
        if dist < 0.15:
            leg = (leg + 1) % 4
        ds = min(0.2, dist)
        ds_r = ds + 0.5 * robot.track_m * dth
        ds_l = ds - 0.5 * robot.track_m * dth
        pose, _, _ = propagate(pose, ds_r, ds_l, robot.track_m, robot.axle_offset_m, odo)
        near = int(np.argmin([abs(predict_line(pose, m)[0][1]) for m in walls]))
        z, _ = predict_line(pose, walls[near])
        cov = np.diag([math.radians(1.0) ** 2, 0.01**2])
        obs = Line(z[0] + rng.normal(0, 0.017), z[1] + rng.normal(0, 0.01), cov, 40, -0.5, 0.5)
        fused, added = [], []
        if walls[near].cov is not None and near not in seen:
            seen.add(near)
            added = [(obs, near)]
        else:
            fused = [(obs, near)]
        noisy = (ds_r + rng.normal(0, 0.003), ds_l + rng.normal(0, 0.003))
        graph.step(k, *noisy, pose, fused, [], added, walls)
    res = graph.finish()
    s = res.stats
    if factors != "builtin":
        print(
            f"  the same with {factors} factors: batch {1e3 * s['batch_s']:.0f} ms "
            f"({s['batch_iterations']} iterations), iSAM2 median "
            f"{s['isam2_update_median_ms']:.2f} ms"
        )
        return
    print(
        f"pose graph: {s['keyframes']} keyframes, {s['ekf_line_factors']} line factors, "
        f"{s['landmarks']} landmarks, {s['factors']} factors"
    )
    med, mx = s["isam2_update_median_ms"], s["isam2_update_max_ms"]
    print(
        f"iSAM2 update: median {med:.2f} ms, max {mx:.2f} ms, target median <= 1 ms: "
        f"{verdict(med <= 1.0)}"
    )
    batch_ms = 1e3 * s["batch_s"]
    print(
        f"batch Levenberg-Marquardt: {batch_ms:.0f} ms ({s['batch_iterations']} iterations), "
        f"marginals of every keyframe {1e3 * s['marginals_s']:.0f} ms, target batch <= 100 ms: "
        f"{verdict(batch_ms <= 100)}"
    )


def main() -> None:
    print(machine_line())
    bench_grid()
    bench_graph()
    bench_graph(factors="custom")


if __name__ == "__main__":
    main()
