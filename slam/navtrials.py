"""Navigation trials: random start/goal pairs in a room, each driven by the navigator.

Used to compare avoiders (``benchmarks/nav_trials.py`` for the full 100-trial table, the tests
for a small seeded version). Starts and goals are drawn uniformly in a named room, with a
uniform heading, and kept only if the robot's footprint there is at least ``clearance_m`` from
every body the sonars see or the robot hits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from navigation.navigator import Task
from sim import geometry as geo
from sim.cli import OneLineParser, markdown_table
from sim.compiled import CompiledScene
from sim.render import rasterize
from slam import pipeline
from slam.config import RunConfig

_RES = 0.02


@dataclass(frozen=True)
class Trial:
    start_world: np.ndarray
    goal_f0: np.ndarray


@dataclass(frozen=True)
class TrialResult:
    reached: bool
    collisions: int
    time_s: float
    path_m: float
    escapes: int
    final_error_m: float  # the true pose's distance from the goal at the end


def _clearance_field(scene: CompiledScene) -> tuple[np.ndarray, tuple[float, float]]:
    grid = rasterize(scene, _RES, "all")
    dist = cv2.distanceTransform((~grid.data).astype(np.uint8), cv2.DIST_L2, 5) * _RES
    return dist, grid.origin


def _footprint_clearance(pose, robot, dist, origin) -> float:
    hx, hy = 0.5 * robot.footprint_m[0], 0.5 * robot.footprint_m[1]
    u = np.linspace(-hx, hx, 27)
    w = np.linspace(-hy, hy, 21)
    border = np.vstack(
        [
            np.column_stack([u, np.full_like(u, -hy)]),
            np.column_stack([u, np.full_like(u, hy)]),
            np.column_stack([np.full_like(w, -hx), w]),
            np.column_stack([np.full_like(w, hx), w]),
        ]
    )
    pts = geo.transform_points(pose, border)
    ij = np.floor((pts - np.asarray(origin)) / _RES).astype(int)
    rows, cols = dist.shape
    if np.any((ij[:, 0] < 0) | (ij[:, 0] >= cols) | (ij[:, 1] < 0) | (ij[:, 1] >= rows)):
        return 0.0
    return float(dist[ij[:, 1], ij[:, 0]].min())


def draw_trials(
    scene: CompiledScene,
    robot,
    n: int,
    seed: int,
    room: str = "main_room",
    clearance_m: float = 0.5,
    min_distance_m: float = 1.0,
) -> list[Trial]:
    """``n`` seeded start/goal pairs in ``room``, both clear by ``clearance_m``."""
    rect = next(r.rect for r in scene.scene.rooms if r.name == room)
    dist, origin = _clearance_field(scene)
    rng = np.random.default_rng(seed)

    def draw() -> np.ndarray:
        while True:
            p = np.array(
                [
                    rng.uniform(rect[0], rect[1]),
                    rng.uniform(rect[2], rect[3]),
                    rng.uniform(-math.pi, math.pi),
                ]
            )
            if _footprint_clearance(p, robot, dist, origin) >= clearance_m:
                return p

    trials = []
    while len(trials) < n:
        start, goal = draw(), draw()
        if math.dist(start[:2], goal[:2]) >= min_distance_m:
            trials.append(Trial(start, scene.world_to_f0(goal)))
    return trials


def run_trial(
    cfg: RunConfig, scene: CompiledScene, trial: Trial, timeout_s: float = 120.0, seed: int = 0
) -> TrialResult:
    """Drive from the trial's start to its goal with ``cfg``'s navigator and pose source (the
    estimator, if it drives, starts from the known start pose)."""
    task = Task("goal", "goal", pose=trial.goal_f0, timeout_s=timeout_s)
    prepared = pipeline.Prepared(scene, [task], [], trial.start_world)
    cfg = cfg.model_copy(update={"seed": seed, "duration_s": timeout_s + 1.0})
    result = pipeline.run(cfg, prepared=prepared)
    outcome = result.outcomes[0]
    return TrialResult(
        reached=outcome.status == "reached" and result.collisions == 0,
        collisions=result.collisions,
        time_s=float(result.t[-1]),
        path_m=result.path_length_m,
        escapes=outcome.escapes,
        final_error_m=float(np.hypot(*(result.truth_f0[-1, :2] - trial.goal_f0[:2]))),
    )


# --------------------------------------------------------------------------------------------
# python -m slam.navtrials: the avoider comparison table
# --------------------------------------------------------------------------------------------

AVOIDER_VARIANTS = {
    "dwa": {"avoider": "dwa"},
    "braitenberg": {"avoider": "braitenberg"},
    "braitenberg-stock": {"avoider": "braitenberg", "braitenberg": {"preset": "coppeliasim"}},
    "none": {"avoider": "none"},
}


def compare(
    n: int,
    seed: int,
    variants: list[str],
    timeout_s: float = 120.0,
    clearance_m: float = 0.5,
    pose_source: str = "truth",
) -> list[dict]:
    """Run the same ``n`` trials for each avoider variant, driven by ``pose_source``; one
    summary row per variant."""
    base = RunConfig.model_validate({"localisation": {"pose_source": pose_source}})
    scene = pipeline.prepare(base).scene
    trials = draw_trials(scene, base.robot, n, seed, clearance_m=clearance_m)
    rows = []
    for name in variants:
        nav = base.navigation.model_validate(
            {**base.navigation.model_dump(), **AVOIDER_VARIANTS[name]}
        )
        cfg = base.model_copy(update={"navigation": nav})
        results = [run_trial(cfg, scene, tr, timeout_s, seed=i) for i, tr in enumerate(trials)]
        ok = [r for r in results if r.reached]
        rows.append(
            {
                "avoider": name,
                "success": len(ok),
                "trials": n,
                "collisions": sum(r.collisions for r in results),
                "runs_with_collision": sum(r.collisions > 0 for r in results),
                "median_time_s": float(np.median([r.time_s for r in ok])) if ok else math.nan,
                "median_path_m": float(np.median([r.path_m for r in ok])) if ok else math.nan,
                "escapes": sum(r.escapes for r in results),
                "median_final_error_m": float(np.median([r.final_error_m for r in ok]))
                if ok
                else math.nan,
            }
        )
    return rows


def results_table(rows: list[dict]) -> str:
    header = [
        "avoider",
        "success",
        "runs with a collision",
        "collisions",
        "median time [s]",
        "median path [m]",
        "escapes",
        "median true error at the goal [cm]",
    ]
    return markdown_table(
        header,
        [
            [
                r["avoider"],
                f"{r['success']}/{r['trials']} ({100 * r['success'] / r['trials']:.0f} %)",
                r["runs_with_collision"],
                r["collisions"],
                f"{r['median_time_s']:.1f}",
                f"{r['median_path_m']:.2f}",
                r["escapes"],
                f"{100 * r['median_final_error_m']:.1f}",
            ]
            for r in rows
        ],
    )


def main(argv: list[str] | None = None) -> int:

    p = OneLineParser(
        prog="python -m slam.navtrials",
        description="Random start/goal trials in the advRob main room.",
    )
    p.add_argument("--trials", type=int, default=100, help="number of start/goal pairs")
    p.add_argument("--seed", type=int, default=1, help="seed of the draw")
    p.add_argument(
        "--avoiders", nargs="+", default=list(AVOIDER_VARIANTS), choices=list(AVOIDER_VARIANTS)
    )
    p.add_argument(
        "--clearance",
        type=float,
        default=0.5,
        help="least distance of start and goal footprints to any body [m]",
    )
    p.add_argument(
        "--pose-source",
        choices=["truth", "ekf"],
        default="truth",
        help="what the navigator drives by (ekf: the line EKF, started at the known start)",
    )
    args = p.parse_args(argv)
    if args.trials <= 0:
        p.error("--trials must be positive")
    if not args.clearance >= 0:
        p.error("--clearance must be >= 0")
    rows = compare(
        args.trials, args.seed, args.avoiders, clearance_m=args.clearance,
        pose_source=args.pose_source,
    )  # fmt: skip
    print(results_table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
