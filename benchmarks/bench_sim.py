"""Simulator steps per second on the advRob scene (16 cones, no logging, one core), and the
ratio to ir-sim's in the same run.

The wheel commands of the default mission (seed 0) are recorded once, then replayed through a
fresh simulator, timing ``Simulator.step`` only (sonar + drive + collision check). Target:
at least 10,000 steps/s, and at least 10x the steps/s of ir-sim's diff-drive robot with a
16-beam ``lidar2d`` in a 10 x 10 m room (``peer_irsim.py``, run with the Python of the
benchmark-only environment ``benchmarks/.peers`` that ``make bench`` sets up; skipped with a
note when it is missing). Ours and ir-sim's alternate, five rounds; medians are compared.
"""

from __future__ import annotations

import os

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")  # one core, as the target says

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _machine import machine_line, verdict

from sim.simulator import Simulator
from slam import pipeline
from slam.config import RunConfig

TARGET_STEPS_PER_S = 10_000


PEERS_PYTHON = Path(__file__).parent / ".peers" / "bin" / "python"
TARGET_RATIO = 10.0
ROUNDS = 5


def _ours(cfg: RunConfig, scene, commands: np.ndarray) -> float:
    # The run's own random stream, so the replay retraces the run exactly.
    sim = Simulator(
        scene, cfg.robot, cfg.sim, np.random.default_rng(np.random.SeedSequence(cfg.seed))
    )
    sim.reset()
    t0 = time.perf_counter()
    for cmd in commands:
        sim.step(cmd)
    rate = len(commands) / (time.perf_counter() - t0)
    assert sim.collisions == 0
    return rate


def _irsim() -> dict | None:
    if not PEERS_PYTHON.exists():
        return None
    out = subprocess.run(
        [str(PEERS_PYTHON), str(Path(__file__).parent / "peer_irsim.py")],
        check=True,
        capture_output=True,
        text=True,
        env={**os.environ, "MPLBACKEND": "Agg"},
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    cfg = RunConfig()
    prepared = pipeline.prepare(cfg)
    commands = pipeline.run(cfg, prepared=prepared).wheel_cmd
    scene = prepared.scene
    ours, peer = [], []
    for _ in range(ROUNDS):
        ours.append(_ours(cfg, scene, commands))
        res = _irsim()
        if res is not None:
            peer.append(res)
    rate = float(np.median(ours))
    print(machine_line())
    print(
        f"scene advrob: {len(scene.sonar)} sonar segments, {len(scene.blocking)} blocking "
        f"segments; {len(commands)} steps of the default mission per repeat, median of {ROUNDS}"
    )
    print(
        f"simulator: {rate:,.0f} steps/s ({1e6 / rate:.1f} us/step; best {max(ours):,.0f}), "
        f"target >= {TARGET_STEPS_PER_S:,}: {verdict(rate >= TARGET_STEPS_PER_S)}"
    )
    if not peer:
        print(f"ir-sim: not measured ({PEERS_PYTHON} missing: `make bench` sets it up)")
        return
    peer_rate = float(np.median([p["steps_per_s"] for p in peer]))
    p = peer[0]
    print(
        f"ir-sim {p['irsim']}: {peer_rate:,.0f} steps/s (median of {len(peer)}; {p['beams']}-beam "
        f"lidar2d, {p['steps']} steps, {p['echoes_per_step']:.1f} echoes per scan), "
        "10 x 10 m room, headless"
    )
    ratio = rate / peer_rate
    print(
        f"ratio ours / ir-sim: {ratio:.1f}x, target >= {TARGET_RATIO:.0f}x: "
        f"{verdict(ratio >= TARGET_RATIO)}"
    )


if __name__ == "__main__":
    main()
