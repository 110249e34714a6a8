"""Simulator steps per second on the advRob scene (16 cones, no logging, one core).

The wheel commands of the default mission (seed 0) are recorded once, then replayed through a
fresh simulator, timing ``Simulator.step`` only (sonar + drive + collision check). Target:
at least 10,000 steps/s.
"""

from __future__ import annotations

import os

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")  # one core, as the target says

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _machine import machine_line

from sim.simulator import Simulator
from slam import pipeline
from slam.config import RunConfig

TARGET_STEPS_PER_S = 10_000


def main() -> None:
    cfg = RunConfig()
    prepared = pipeline.prepare(cfg)
    commands = pipeline.run(cfg, prepared=prepared).wheel_cmd
    scene = prepared.scene
    best = 0.0
    for _ in range(5):
        # The run's own random stream, so the replay retraces the run exactly.
        sim = Simulator(
            scene, cfg.robot, cfg.sim, np.random.default_rng(np.random.SeedSequence(cfg.seed))
        )
        sim.reset()
        t0 = time.perf_counter()
        for cmd in commands:
            sim.step(cmd)
        rate = len(commands) / (time.perf_counter() - t0)
        best = max(best, rate)
    assert sim.collisions == 0
    print(machine_line())
    print(
        f"scene advrob: {len(scene.sonar)} sonar segments, {len(scene.blocking)} blocking "
        f"segments; {len(commands)} steps of the default mission per repeat, best of 5"
    )
    print(
        f"simulator: {best:,.0f} steps/s ({1e6 / best:.1f} us/step), "
        f"target >= {TARGET_STEPS_PER_S:,}: {'ok' if best >= TARGET_STEPS_PER_S else 'MISSED'}"
    )


if __name__ == "__main__":
    main()
