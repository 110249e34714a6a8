"""The whole run, wired in one place: backend -> pose -> navigator -> wheels -> logger.

``run(cfg, logger)`` simulates a mission and returns a ``RunResult``; ``write_outputs`` puts
the result in a run folder. Each step of the loop is one call. For now the navigator uses the
simulator's true pose (the "oracle"); the estimators take its place in later stages.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from navigation.navigator import Doorway, Navigator, StepOutcome, Task
from sim import geometry as geo
from sim.compiled import CompiledScene, compile_scene
from sim.scene import DoorStep, GoalStep, Mission, ScanStep, load_scene, resolve_scene_path
from sim.simulator import Simulator
from slam.config import ConfigError, RunConfig, dump_config
from slam.files import atomic_write_text
from slam.logger import NullLogger
from slam.trajectory import write_tum


@dataclass
class RunResult:
    """What a run produced. Poses are in F0; ``t`` in simulated seconds."""

    t: np.ndarray  # (N,)
    truth_f0: np.ndarray  # (N, 3)
    wheel_cmd: np.ndarray  # (N, 2) request sent after frame k [rad/s]
    outcomes: list[StepOutcome]  # one per mission step
    collisions: int
    collision_steps: int
    wall_time_s: float
    complete: bool
    scene_name: str
    seed: int

    @property
    def steps(self) -> int:
        return len(self.t) - 1

    @property
    def path_length_m(self) -> float:
        return float(np.sum(np.hypot(*np.diff(self.truth_f0[:, :2], axis=0).T)))

    def metrics(self) -> dict:
        return {
            "complete": self.complete,
            "scene": self.scene_name,
            "seed": self.seed,
            "steps": self.steps,
            "sim_time_s": round(float(self.t[-1]), 4),
            "wall_time_s": round(self.wall_time_s, 3),
            "real_time_factor": round(float(self.t[-1]) / max(self.wall_time_s, 1e-9), 1),
            "goals_reached": sum(s.status == "reached" for s in self.goals),
            "goals_total": len(self.goals),
            "steps_done": sum(s.status == "reached" for s in self.outcomes),
            "steps_total": len(self.outcomes),
            "collisions": self.collisions,
            "collision_steps": self.collision_steps,
            "path_length_m": round(self.path_length_m, 3),
            "mission": [_clean(asdict(s)) for s in self.outcomes],
        }

    @property
    def goals(self) -> list[StepOutcome]:
        return [s for s in self.outcomes if s.kind == "goal"]


def _clean(d: dict) -> dict:
    """JSON-safe: NaN becomes null, floats are rounded."""
    return {
        k: (
            None
            if isinstance(v, float) and not math.isfinite(v)
            else round(v, 4)
            if isinstance(v, float)
            else v
        )
        for k, v in d.items()
    }


@dataclass(frozen=True)
class Prepared:
    """The checked inputs of a run: the compiled scene, the navigator's tasks (in F0), an
    optional bootstrap behaviour and the start pose (world frame)."""

    scene: CompiledScene
    tasks: list[Task]
    bootstrap: str | None
    start_world: np.ndarray


def prepare(cfg: RunConfig) -> Prepared:
    """Load the scene and resolve the mission; raises SceneError/ConfigError on bad input."""
    path = resolve_scene_path(cfg.scene)
    scene = compile_scene(load_scene(path), cfg.robot, str(path))
    try:
        mission = scene.scene.mission(cfg.mission)
    except KeyError as e:
        raise ConfigError(f"mission: {e.args[0]}") from None
    return Prepared(scene, mission_tasks(scene, mission, cfg), mission.bootstrap, scene.start_pose)


def f0_extent(scene: CompiledScene) -> tuple[float, float, float, float]:
    """Bounding box in F0 of the scene's bounds."""
    xmin, xmax, ymin, ymax = scene.bounds
    corners = np.array([[xmin, ymin, 0], [xmax, ymin, 0], [xmax, ymax, 0], [xmin, ymax, 0]])
    f0 = scene.world_to_f0(corners)
    return (f0[:, 0].min(), f0[:, 0].max(), f0[:, 1].min(), f0[:, 1].max())


def mission_tasks(scene: CompiledScene, mission: Mission, cfg: RunConfig) -> list[Task]:
    """The mission's steps as navigator tasks, everything expressed in F0."""
    nav = cfg.navigation
    to_f0 = geo.inverse(scene.f0_pose)
    tasks = []
    for step in mission.normalised_steps():
        if isinstance(step, GoalStep):
            tasks.append(
                Task(
                    "goal",
                    step.goal,
                    pose=scene.scene.goal(step.goal).as_array(),
                    tol_m=step.tolerance_m,
                    tol_deg=step.tolerance_deg,
                    timeout_s=step.timeout_s or nav.goal_timeout_s,
                )
            )
        elif isinstance(step, DoorStep):
            d = scene.scene.doorway(step.door)
            opening = geo.transform_points(to_f0, np.asarray(d.opening, dtype=float))
            tasks.append(
                Task(
                    "door",
                    d.name,
                    door=Doorway(d.name, opening, d.depth),
                    timeout_s=step.timeout_s or nav.door_timeout_s,
                )
            )
        elif isinstance(step, ScanStep):
            tasks.append(
                Task(
                    "scan",
                    f"scan {step.scan_deg:g} deg",
                    scan_rad=np.radians(step.scan_deg),
                    timeout_s=nav.goal_timeout_s,
                )
            )
        else:
            tasks.append(
                Task(
                    "wall_follow",
                    f"{step.wall_follow} wall",
                    wall=(step.wall_follow, step.distance_m, step.length_m),
                    timeout_s=step.timeout_s or nav.goal_timeout_s,
                )
            )
    return tasks


def run(
    cfg: RunConfig, logger=None, progress: bool = False, prepared: Prepared | None = None
) -> RunResult:
    """Simulate ``cfg``'s mission; log to ``logger`` (default: nothing)."""
    logger = logger or NullLogger()
    prepared = prepared or prepare(cfg)
    scene = prepared.scene
    rng = np.random.default_rng(np.random.SeedSequence(cfg.seed))
    sim = Simulator(scene, cfg.robot, cfg.sim, rng, start_pose=prepared.start_world)
    navigator = Navigator(
        prepared.tasks,
        cfg.robot,
        cfg.controller,
        cfg.navigation,
        f0_extent(scene),
        sim.dt,
        bootstrap=prepared.bootstrap,
    )
    world_to_f0 = geo.inverse(scene.f0_pose)
    n_max = round(cfg.duration_s / sim.dt)

    t = np.zeros(n_max + 1)
    truth = np.zeros((n_max + 1, 3))
    cmds = np.zeros((n_max + 1, 2))
    logger.start(scene, cfg.robot, cfg.sim.sonar.range_max_m)
    frame = sim.reset()
    collision_steps = n_contacts = 0
    shown_goal = None
    wall0 = time.perf_counter()
    bar = tqdm(total=n_max, disable=None if progress else True, unit="step", leave=False)
    k = 0
    while True:
        logger.set_time(k, frame.t)
        if frame.collided:
            collision_steps += 1
            if sim.collisions > n_contacts:  # a new contact, not the same one going on
                n_contacts = sim.collisions
                logger.event(
                    f"t={frame.t:.2f} s: collision with {', '.join(frame.contacts)}", "ERROR"
                )
        pose = geo.compose(world_to_f0, frame.true_pose)
        t[k], truth[k] = frame.t, pose
        command = navigator.update(pose, frame.sonar_ranges, frame.t)
        for ev in command.events:
            logger.event(f"t={ev.t:.2f} s: {ev.text}", ev.level)
        goal = navigator.current_goal()
        if goal is not None and goal[0] != shown_goal:
            shown_goal = goal[0]
            logger.goal(*goal)
        wheels = command.wheels
        cmds[k] = wheels
        logger.step(pose, frame.sonar_ranges, wheels, command.goal_distance)
        if navigator.done or k == n_max:
            break
        frame = sim.step(wheels)
        k += 1
        bar.update()
    bar.close()
    logger.close()
    return RunResult(
        t=t[: k + 1],
        truth_f0=truth[: k + 1],
        wheel_cmd=cmds[: k + 1],
        outcomes=navigator.outcomes,
        collisions=sim.collisions,
        collision_steps=collision_steps,
        wall_time_s=time.perf_counter() - wall0,
        complete=True,
        scene_name=scene.name,
        seed=cfg.seed,
    )


def write_outputs(result: RunResult, cfg: RunConfig, out_dir: Path) -> None:
    """config.yaml, truth.tum (F0) and metrics.json into ``out_dir`` (run.rrd is streamed)."""
    atomic_write_text(out_dir / "config.yaml", dump_config(cfg))
    write_tum(out_dir / "truth.tum", result.t, result.truth_f0)
    atomic_write_text(out_dir / "metrics.json", json.dumps(result.metrics(), indent=2) + "\n")
