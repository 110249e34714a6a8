"""Odometry calibration: UMBmark squares, straights and spins. ``python -m slam.calibrate``.

Borenstein & Feng's UMBmark (1996): the robot drives a square of side L by its odometry, n
times clockwise and n times counter-clockwise, and the position where it really ends is
measured each time (a tape on the floor; here the simulator's true pose). With a perfect
odometry every run ends where it started. Unequal wheel radii bend each straight the same way
in both directions, a wrong track over- or under-turns each corner, opposite ways in the two
directions, so the two directions' mean return errors separate the two. A square says nothing
about the mean wheel radius (a square drawn 1 % too large still closes), so n straight runs of
known length are measured too, as the usual scaling calibration does, and n spins of several
turns on the spot, whose end heading (a protractor's reading) shows the track's error most
directly.

UMBmark solves its two errors in closed form from the mean return errors; here the three
factors of ``OdometryConfig`` (left and right wheel radius and the track, against the robot's
nominal values) are fitted by least squares to every run's measured end pose (position, and
heading at 1 m per radian), integrating the encoder readings with the odometry model itself.
The drive's slip noise scatters the runs; more runs narrow the estimate (``--runs``). The
result is printed as the YAML a run configuration takes, and checked on as many new runs:
UMBmark's measure of the systematic error, the larger of the two directions' mean return
errors, before and after.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from scipy.optimize import least_squares

from sim.cli import OneLineParser, fail
from sim.compiled import CompiledScene, compile_scene
from sim.robot import RobotSpec
from sim.scene import parse_scene
from sim.simulator import SimConfig, Simulator
from slam.config import ConfigError, RunConfig, load_config
from slam.odometry import OdometryConfig

KINDS = ("cw", "ccw", "straight", "spin")
_SPINS = 5  # full turns on the spot of a "spin" run
_HEADING_M = 1.0  # weight of a heading error [m/rad] against the position errors
_FLOOR = {
    "name": "calibration_floor",
    "description": "an empty floor for the odometry calibration runs",
    "bounds": [-10.0, 10.0, -10.0, 10.0],
    "f0_world": {"origin": [0.0, 0.0], "x_axis": [1.0, 0.0], "y_axis": [0.0, 1.0]},
    "start_world": {"x": 0.0, "y": 0.0, "yaw_deg": 0.0},
    "rooms": [{"name": "floor", "rect": [-10.0, 10.0, -10.0, 10.0]}],
}


@dataclass(frozen=True)
class Run:
    """One calibration run: its kind, the encoder angles at every step (N, 2) [left, right],
    and the true start and end poses."""

    kind: str
    wheel_angles: np.ndarray
    start: np.ndarray
    end: np.ndarray


def commands(
    kind: str, robot: RobotSpec, side_m: float, dt: float, speed: float = 4.0, turn: float = 2.0
) -> np.ndarray:
    """Wheel speed requests (N, 2) [rad/s] for a square of side ``side_m`` driven clockwise or
    counter-clockwise (straights at ``speed``, turns on the spot at ``turn`` rad/s, computed
    with the nominal radius and track), one straight of that length, or ``_SPINS`` turns on
    the spot; then a rest, so the latency's last request is carried out."""
    r, b = robot.wheel_radius_m, robot.track_m
    n_line = round(side_m / (r * speed * dt))
    n_turn = round(0.5 * math.pi * 0.5 * b / (r * turn * dt))
    line = np.tile([speed, speed], (n_line, 1))
    rest = np.zeros((5, 2))
    if kind == "straight":
        return np.vstack([line, rest])
    if kind == "spin":
        n_spin = round(_SPINS * 2.0 * math.pi * 0.5 * b / (r * turn * dt))
        return np.vstack([np.tile([-turn, turn], (n_spin, 1)), rest])
    sign = 1.0 if kind == "ccw" else -1.0
    corner = np.tile([-sign * turn, sign * turn], (n_turn, 1))
    return np.vstack([line, corner] * 4 + [rest])


def floor(robot: RobotSpec) -> CompiledScene:
    """The empty floor the calibration runs drive on."""
    return compile_scene(parse_scene(_FLOOR, "calibration floor"), robot, "calibration floor")


def drive(
    kind: str, scene: CompiledScene, robot: RobotSpec, sim_cfg: SimConfig, side_m: float, rng
) -> Run:
    """One run in the simulator."""
    sim = Simulator(scene, robot, sim_cfg, rng)
    frame = sim.reset()
    start = frame.true_pose.copy()
    angles = [frame.wheel_angles.copy()]
    for cmd in commands(kind, robot, side_m, sim.dt):
        frame = sim.step(cmd)
        angles.append(frame.wheel_angles.copy())
    return Run(kind, np.array(angles), start, frame.true_pose.copy())


def dead_reckon(
    wheel_angles: np.ndarray, start: np.ndarray, robot: RobotSpec, cfg: OdometryConfig
) -> np.ndarray:
    """The odometry's final reference-point pose from the encoder angles (N, 2), the same
    steps as ``slam.odometry.Odometry`` integrated at once."""
    d = np.diff(np.asarray(wheel_angles, dtype=float), axis=0)
    ds_l = d[:, 0] * (robot.wheel_radius_m * cfg.radius_scale_left)
    ds_r = d[:, 1] * (robot.wheel_radius_m * cfg.radius_scale_right)
    ds, dth = 0.5 * (ds_r + ds_l), (ds_r - ds_l) / cfg.track_m(robot)
    th = start[2] + np.concatenate([[0.0], np.cumsum(dth)])
    mid = th[:-1] + 0.5 * dth
    off = robot.axle_offset_m
    ax = start[0] + off * math.cos(start[2]) + np.sum(ds * np.cos(mid))
    ay = start[1] + off * math.sin(start[2]) + np.sum(ds * np.sin(mid))
    return np.array([ax - off * math.cos(th[-1]), ay - off * math.sin(th[-1]), th[-1]])


def _scaled(base: OdometryConfig, x: np.ndarray) -> OdometryConfig:
    """``x``: the three factors' deviations from 1, in units of 1e-3."""
    s = 1.0 + 1e-3 * np.asarray(x, dtype=float)
    return base.model_copy(
        update={
            "radius_scale_left": float(s[0]),
            "radius_scale_right": float(s[1]),
            "track_scale": float(s[2]),
        }
    )


def fit(runs: list[Run], robot: RobotSpec, base: OdometryConfig) -> OdometryConfig:
    """The factors whose dead reckoning puts every run's end where it was measured (least
    squares on the end positions [m] and headings [rad] times ``_HEADING_M``)."""

    def residuals(x):
        cfg = _scaled(base, x)
        out = []
        for r in runs:
            e = dead_reckon(r.wheel_angles, r.start, robot, cfg) - r.end
            out.append([e[0], e[1], _HEADING_M * math.remainder(e[2], 2 * math.pi)])
        return np.concatenate(out)

    sol = least_squares(residuals, np.zeros(3), x_scale=1.0, method="lm")
    return _scaled(base, sol.x)


def umbmark_error(runs: list[Run], robot: RobotSpec, cfg: OdometryConfig) -> float:
    """UMBmark's E_max,syst [m]: the larger of the clockwise and counter-clockwise squares'
    mean return errors (odometry's end against the measured end)."""
    out = []
    for kind in ("cw", "ccw"):
        err = [dead_reckon(r.wheel_angles, r.start, robot, cfg)[:2] - r.end[:2]
               for r in runs if r.kind == kind]  # fmt: skip
        out.append(float(np.hypot(*np.mean(err, axis=0))))
    return max(out)


def calibrate(cfg: RunConfig, n_runs: int, side_m: float, seed: int):
    """Fit on ``n_runs`` runs of each kind, check on as many new ones: (calibrated config,
    E_max,syst before and after on the check runs)."""
    rng, scene = np.random.default_rng(seed), floor(cfg.robot)
    sets = [[drive(k, scene, cfg.robot, cfg.sim, side_m, rng) for k in KINDS for _ in range(n_runs)]
            for _ in range(2)]  # fmt: skip
    fitted = fit(sets[0], cfg.robot, cfg.localisation.odometry)
    nominal = cfg.localisation.odometry.model_copy(
        update={"radius_scale_left": 1.0, "radius_scale_right": 1.0, "track_scale": 1.0}
    )
    check = sets[1]
    return fitted, umbmark_error(check, cfg.robot, nominal), umbmark_error(check, cfg.robot, fitted)


def main(argv: list[str] | None = None) -> int:
    p = OneLineParser(prog="python -m slam.calibrate", description=__doc__.split("\n")[0])
    p.add_argument("--config", help="run configuration YAML (its robot and simulated drive)")
    p.add_argument("--runs", type=int, default=30, help="runs of each kind (default 30)")
    p.add_argument("--side", type=float, default=3.0, help="square side and straight [m]")
    p.add_argument("--seed", type=int, default=0, help="seed of the drive's noise")
    p.add_argument("--out", help="also write the YAML to this file")
    args = p.parse_args(argv)
    if args.runs < 2:
        p.error("--runs must be at least 2")
    if not 0.5 <= args.side <= 8.0:  # NaN too
        p.error("--side must be between 0.5 and 8 m")
    if args.seed < 0:
        p.error("--seed must not be negative")
    try:
        cfg = load_config(args.config) if args.config else RunConfig()
    except ConfigError as e:
        return fail(str(e))
    fitted, before, after = calibrate(cfg, args.runs, args.side, args.seed)
    snippet = {
        "localisation": {
            "odometry": {
                "radius_scale_left": round(fitted.radius_scale_left, 6),
                "radius_scale_right": round(fitted.radius_scale_right, 6),
                "track_scale": round(fitted.track_scale, 6),
            }
        }
    }
    text = yaml.safe_dump(snippet, sort_keys=False)
    print(
        f"# fitted on {args.runs} squares of {args.side:g} m each way, {args.runs} straights and "
        f"{args.runs} spins of {_SPINS} turns; UMBmark E_max,syst on {args.runs} new squares "
        f"each way: {100 * before:.1f} cm with the nominal odometry, {100 * after:.1f} cm "
        "calibrated"
    )
    print(text, end="")
    if args.out:
        from slam.files import atomic_write_text

        try:
            atomic_write_text(Path(args.out), text)
        except OSError as e:
            return fail(f"--out {args.out}: {e.strerror}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
