"""ir-sim's steps per second in the peers' reference setting; run by ``bench_vs_irsim.py`` with
the Python of a benchmark-only environment that has ir-sim (never imported by the toolkit).

The world is the one of ``../shared/reference/peers.md`` section 3: a 10 x 10 m room (closed
wall polyline 0.1 m inside the border) with three boxes, step 0.1 s, collision mode "stop"; one
diff-drive robot (circle r = 0.25 m, start (5, 4, 0), limits 0.75 m/s and 1.75 rad/s) with a
16-beam ``lidar2d`` around the full circle (0.1-5 m, sigma 0.02 m); headless, seed 0; command
(0.4 m/s, 0.4 rad/s) every step and the scan read every step. Prints one JSON line.
"""

from __future__ import annotations

import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

BEAMS = 16


def world(beams: int) -> dict:
    wall = [[0.1, 0.1], [9.9, 0.1], [9.9, 9.9], [0.1, 9.9], [0.1, 0.1]]
    return {
        "world": {"height": 10, "width": 10, "step_time": 0.1, "collision_mode": "stop"},
        "robot": [
            {
                "kinematics": {"name": "diff"},
                "shape": {"name": "circle", "radius": 0.25},
                "state": [5, 4, 0],
                "vel_max": [0.75, 1.75],
                "sensors": [
                    {
                        "type": "lidar2d",
                        "range_min": 0.1,
                        "range_max": 5.0,
                        # beams are linspace(-a/2, a/2, n): a full ring needs a = 2 pi (n-1)/n
                        "angle_range": 2 * math.pi * (beams - 1) / beams,
                        "number": beams,
                        "noise": True,
                        "std": 0.02,
                    }
                ],
            }
        ],
        "obstacle": [
            {"shape": {"name": "linestring", "vertices": wall}, "state": [0, 0, 0]},
            {"shape": {"name": "rectangle", "length": 1.0, "width": 0.6}, "state": [2, 2, 0]},
            {"shape": {"name": "rectangle", "length": 1.5, "width": 0.8}, "state": [8, 7, 0.5]},
            {"shape": {"name": "rectangle", "length": 0.8, "width": 0.8}, "state": [2, 8, 0]},
        ],
    }


def main(steps: int = 2000, beams: int = BEAMS) -> None:
    import irsim  # the peer, in its own environment

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "room.yaml"
        path.write_text(yaml.safe_dump(world(beams)), encoding="utf-8")
        env = irsim.make(str(path), display=False, headless=True, seed=0, log_level="WARNING")
    action = np.array([[0.4], [0.4]])
    finite = 0
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(action)
        scan = env.get_lidar_scan()
        finite += int(np.sum(np.asarray(scan["ranges"]) < 5.0))
    dt = time.perf_counter() - t0
    print(
        json.dumps(
            {
                "irsim": irsim.__version__,
                "steps": steps,
                "beams": beams,
                "seconds": dt,
                "steps_per_s": steps / dt,
                "echoes_per_step": finite / steps,
                "collided": bool(env.robot.collision),
            }
        )
    )


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:]))
