"""The whole run, wired in one place: backend -> localiser -> navigator -> wheels -> logger.

``run(cfg, logger)`` simulates a mission and returns a ``RunResult``; ``write_outputs`` puts
the result in a run folder. Each control period:

1. the localiser takes the encoders and the sonar ranges (odometry, scan buffer, wall lines,
   the F0 corner while bootstrapping, then the EKF);
2. the navigator takes a pose (the EKF estimate by default; the true pose as an oracle, or
   dead reckoning) and the ranges, and returns wheel speeds: the mission's bootstrap
   behaviours run in the odometry frame until F0 is found, then the mission's steps in F0;
3. the backend applies the wheel speeds and returns the next frame;
4. everything is logged; the true pose is used only for evaluation.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from navigation.navigator import Doorway, NavCommand, Navigator, StepOutcome, Task
from sim import geometry as geo
from sim.backend import Backend
from sim.compiled import CompiledScene, compile_scene
from sim.coppelia import CoppeliaBackend, CoppeliaError
from sim.mission import ApproachWallStep, DoorStep, GoalStep, ScanStep, TurnStep, ViaStep
from sim.robot import RobotSpec
from sim.scene import load_scene, resolve_scene_path
from sim.simulator import Simulator
from slam import metrics as mx
from slam.config import ConfigError, RunConfig, dump_config
from slam.files import atomic_write_npy, atomic_write_text
from slam.grid import OccupancyGrid, interpolate_poses, make_grid
from slam.localizer import Localizer, scene_line_map
from slam.logger import NullLogger
from slam.mapio import save_map
from slam.mapquality import map_quality, reference
from slam.posegraph import GraphResult, PoseGraph
from slam.sonarfilter import make_sonar_filter
from slam.trajectory import write_tum

# A goal counts as truly reached when the true pose ends its step within this distance of the
# goal: about half the robot's width (0.415 m), so the body covers the goal point.
TRUE_ARRIVAL_M = 0.2


@dataclass
class RunResult:
    """What a run produced. Poses are in F0 (NaN where unknown); ``t`` in simulated seconds."""

    t: np.ndarray  # (N,)
    truth_f0: np.ndarray  # (N, 3)
    wheel_cmd: np.ndarray  # (N, 2) request sent after frame k [rad/s]
    outcomes: list[StepOutcome]  # one per mission step
    collisions: int
    collision_steps: int
    wall_time_s: float  # the whole run, the final batch optimisation and maps included
    complete: bool
    scene_name: str
    seed: int
    odometry_f0: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    ekf_f0: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    ekf_cov: np.ndarray = field(default_factory=lambda: np.zeros((0, 3, 3)))
    online_wall_time_s: float = math.nan  # the step loop alone (simulator to iSAM2 and logger)
    nis: list[float] = field(default_factory=list)
    f0_found_t: float = math.nan
    f0_est_world: np.ndarray | None = None
    f0_true_world: np.ndarray | None = None
    pose_source: str = "ekf"
    graph_f0: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    graph: GraphResult | None = None
    grid: OccupancyGrid | None = None  # the final map (from the graph poses, else the EKF's)
    grid_poses: str = ""  # which poses built it
    map_quality: dict = field(default_factory=dict)  # poses -> MapQuality.as_dict()
    ranges: np.ndarray = field(default_factory=lambda: np.zeros((0, 16)))  # (N, S) sonar [m]
    door_fixes: dict = field(default_factory=dict)  # fused / relocalised / refused / not_free
    divergences: int = 0  # times the NIS test found the localiser lost (map growth paused)
    echo_updates: int = 0  # single echoes fused (localisation.echo_updates)
    map_walls_added: int = 0  # walls the line map gained during the run
    walls_in_state: int = 0  # ... of them in the filter's state (localisation.wall_states)
    heading_relocalisations: int = 0  # ... and the map match re-localised it (heading, position)
    encoder_glitches: int = 0  # encoder increments the odometry refused (faster than the wheel)
    lost_alarms: int = 0  # losses the navigator's scene check declared
    found_by_scene: int = 0  # losses the scene check ended
    graph_error: str | None = None  # the pose graph failed: the outputs use the EKF instead
    interrupted: bool = False  # stopped by a signal before the mission ended
    backend: str = "builtin"
    backend_error: str | None = None  # the robot failed mid-run (CoppeliaSim gone)
    faults: list[tuple[float, str]] = field(default_factory=list)  # injected: (t, what)
    goal_poses: list[np.ndarray | None] = field(default_factory=list)  # per step, F0; None: no goal

    @property
    def steps(self) -> int:
        return len(self.t) - 1

    @property
    def path_length_m(self) -> float:
        return float(np.sum(np.hypot(*np.diff(self.truth_f0[:, :2], axis=0).T)))

    @property
    def goals(self) -> list[StepOutcome]:
        return [s for s in self.outcomes if s.kind == "goal"]

    def localisation_metrics(self) -> dict:
        out: dict = {"pose_source": self.pose_source, "f0_found_t_s": self.f0_found_t}
        if self.f0_est_world is not None and self.f0_true_world is not None:
            origin, axis = mx.f0_error(self.f0_est_world, self.f0_true_world)
            out.update(f0_origin_error_m=origin, f0_axis_error_deg=axis)
        if len(self.ekf_f0):
            ok = np.all(np.isfinite(self.ekf_f0), axis=1)
            out["ekf_ate_rmse_m"] = mx.ate_rmse(self.ekf_f0, self.truth_f0)
            out["odometry_ate_rmse_m"] = mx.ate_rmse(
                np.where(ok[:, None], self.odometry_f0, np.nan), self.truth_f0
            )
            if len(self.ranges) == len(self.truth_f0):
                e = mx.echo_oracle_errors(
                    self.truth_f0, self.odometry_f0, np.isfinite(self.ranges).any(axis=1), ok
                )
                out["echo_oracle_ate_rmse_m"] = (
                    float(np.sqrt(np.nanmean(e * e))) if ok.any() else math.nan
                )
            if ok.any():
                last = np.nonzero(ok)[0][-1]
                out["ekf_final_heading_error_deg"] = math.degrees(
                    abs(geo.wrap_angle(float(self.ekf_f0[last, 2] - self.truth_f0[last, 2])))
                )
                out["ekf_final_position_error_m"] = float(
                    np.hypot(*(self.ekf_f0[last, :2] - self.truth_f0[last, :2]))
                )
                e = mx.nees(self.ekf_f0, self.ekf_cov, self.truth_f0)
                out["nees_mean"] = float(np.nanmean(e))
            out["nis_mean"] = float(np.mean(self.nis)) if self.nis else math.nan
            out["line_updates"] = len(self.nis)
            out["echo_updates"] = self.echo_updates
            out["map_walls_added"] = self.map_walls_added
            out["walls_in_state"] = self.walls_in_state
            out["door_fixes_fused"] = self.door_fixes.get("fused", 0)
            out["door_fixes_relocalised"] = self.door_fixes.get("relocalised", 0)
            out["place_fixes_refused"] = self.door_fixes.get("refused", 0)
            out["place_fixes_not_free"] = self.door_fixes.get("not_free", 0)
            out["divergences"] = self.divergences
            out["heading_relocalisations"] = self.heading_relocalisations
            out["encoder_glitches"] = self.encoder_glitches
            out["lost_alarms"] = self.lost_alarms
            out["found_by_scene"] = self.found_by_scene
        return _clean(out, 5)

    def mapping_metrics(self) -> dict:
        out: dict = {"map_from": self.grid_poses or None, "graph_error": self.graph_error}
        if self.graph is not None:
            out["graph_ate_rmse_m"] = mx.ate_rmse(self.graph_f0, self.truth_f0)
            ok = np.all(np.isfinite(self.graph_f0), axis=1)
            if ok.any():
                last = np.nonzero(ok)[0][-1]
                out["graph_final_heading_error_deg"] = math.degrees(
                    abs(geo.wrap_angle(float(self.graph_f0[last, 2] - self.truth_f0[last, 2])))
                )
            K = self.graph.key_steps
            e = mx.nees(self.graph.optimised, self.graph.cov, self.truth_f0[K])
            out["graph_nees_mean"] = float(np.nanmean(e)) if np.isfinite(e).any() else math.nan
            out["graph"] = _clean(self.graph.stats)
        out["map_quality"] = {k: _clean(v) for k, v in self.map_quality.items()}
        return _clean(out, 5)

    def _fault_metrics(self) -> dict:
        """The injected faults and, after each kidnapping, how long the EKF took to be back
        within 10 cm and 3 deg of the true pose (None: not in the rest of the run)."""
        out: dict = {"injected": [{"t_s": round(t, 2), "what": w} for t, w in self.faults]}
        kidnaps = [t for t, w in self.faults if "kidnapped" in w]
        if kidnaps and len(self.ekf_f0):
            err = np.hypot(*(self.ekf_f0[:, :2] - self.truth_f0[:, :2]).T)
            dth = np.abs(
                np.remainder(self.ekf_f0[:, 2] - self.truth_f0[:, 2] + np.pi, 2 * np.pi) - np.pi
            )
            good = (err < 0.10) & (dth < math.radians(3.0))
            rec = []
            for t_k in kidnaps:
                after = np.nonzero((self.t >= t_k) & good)[0]
                rec.append(round(float(self.t[after[0]] - t_k), 2) if len(after) else None)
            out["kidnap_recovery_s"] = rec
        return out

    def true_arrival(self) -> list[tuple[float, float]]:
        """Per mission step, where the robot truly ended it: the true pose's distance [m] and
        heading error [deg] to the goal posture when the step ended (NaN: no goal, or not
        ended). The navigator judges "reached" on the pose it drives with; this is the check."""
        out = []
        for k, s in enumerate(self.outcomes):
            goal = self.goal_poses[k] if k < len(self.goal_poses) else None
            if goal is None or not math.isfinite(s.t_end) or not len(self.t):
                out.append((math.nan, math.nan))
                continue
            true = self.truth_f0[min(np.searchsorted(self.t, s.t_end), len(self.t) - 1)]
            out.append(
                (
                    float(np.hypot(*(true[:2] - goal[:2]))),
                    math.degrees(geo.wrap_angle(float(true[2] - goal[2]))),
                )
            )
        return out

    def metrics(self) -> dict:
        arrival = self.true_arrival()
        return {
            "complete": self.complete,
            "interrupted": self.interrupted,
            "backend": self.backend,
            "backend_error": self.backend_error,
            "faults": self._fault_metrics(),
            "scene": self.scene_name,
            "seed": self.seed,
            "steps": self.steps,
            "sim_time_s": round(float(self.t[-1]), 4),
            "wall_time_s": round(self.wall_time_s, 3),
            "real_time_factor": round(float(self.t[-1]) / max(self.wall_time_s, 1e-9), 1),
            "online_wall_time_s": round(self.online_wall_time_s, 3),
            "goals_reached": sum(s.status == "reached" for s in self.goals),
            "goals_reached_true": sum(
                s.status == "reached" and e[0] <= TRUE_ARRIVAL_M
                for s, e in zip(self.outcomes, arrival, strict=True)
                if s.kind == "goal"
            ),
            "goals_total": len(self.goals),
            "true_arrival_m": TRUE_ARRIVAL_M,
            "steps_done": sum(s.status == "reached" for s in self.outcomes),
            "steps_total": len(self.outcomes),
            "collisions": self.collisions,
            "collision_steps": self.collision_steps,
            "path_length_m": round(self.path_length_m, 3),
            "localisation": self.localisation_metrics(),
            "mapping": self.mapping_metrics(),
            "mission": [
                _clean(asdict(s) | {"true_distance_m": d, "true_heading_error_deg": h})
                for s, (d, h) in zip(self.outcomes, arrival, strict=True)
            ],
        }


def _clean(d: dict, digits: int = 4) -> dict:
    """JSON-safe: NaN becomes null, floats are rounded."""
    return {
        k: (
            None
            if isinstance(v, float) and not math.isfinite(v)
            else round(v, digits)
            if isinstance(v, float)
            else v
        )
        for k, v in d.items()
    }


@dataclass(frozen=True)
class Prepared:
    """The checked inputs of a run: the compiled scene, the navigator's tasks in F0, the
    bootstrap tasks (odometry frame, run until F0 is found; empty when the start is known in
    F0) and the start pose (world frame)."""

    scene: CompiledScene
    tasks: list[Task]
    bootstrap: list[Task]
    start_world: np.ndarray


def prepare(cfg: RunConfig) -> Prepared:
    """Load the scene and resolve the mission; raises SceneError/ConfigError on bad input."""
    path = resolve_scene_path(cfg.scene)
    scene = compile_scene(load_scene(path), cfg.robot, str(path))
    try:
        mission = scene.scene.mission(cfg.mission)
    except KeyError as e:
        raise ConfigError(f"mission: {e.args[0]}") from None
    return Prepared(
        scene,
        mission_tasks(scene, mission.normalised_steps(), cfg),
        mission_tasks(scene, list(mission.bootstrap), cfg),
        scene.start_pose,
    )


def make_backend(cfg: RunConfig, prepared: Prepared) -> Backend:
    """The robot ``cfg.backend`` names: the built-in simulator (its random stream seeded
    from ``cfg.seed``) or a CoppeliaSim, connected and checked here (raises CoppeliaError)."""
    if cfg.backend == "coppeliasim":
        robot = CoppeliaBackend(cfg.coppelia, cfg.robot, prepared.scene, cfg.sim.dt_s)
        robot.connect()
        return robot
    rng = np.random.default_rng(np.random.SeedSequence(cfg.seed))
    return Simulator(prepared.scene, cfg.robot, cfg.sim, rng, start_pose=prepared.start_world)


def _odom_extent(scene: CompiledScene) -> tuple[float, float, float, float]:
    """Room for the odometry frame (origin at the start): any start, any heading."""
    xmin, xmax, ymin, ymax = scene.bounds
    d = math.hypot(xmax - xmin, ymax - ymin)
    return (-d, d, -d, d)


def mission_tasks(scene: CompiledScene, steps: list, cfg: RunConfig) -> list[Task]:
    """Mission (or bootstrap) steps as navigator tasks, goals and doorways in F0."""
    nav = cfg.navigation
    to_f0 = geo.inverse(scene.f0_pose)
    tasks = []
    for step in steps:
        if isinstance(step, GoalStep | ViaStep):
            via = isinstance(step, ViaStep)
            name = step.via if via else step.goal
            pose = (scene.scene.waypoint(name) if via else scene.scene.goal(name)).as_array()
            faces = None  # the surroundings, for approach fixes on the way
            if nav.door_model == "scene":
                centre = geo.compose(scene.f0_pose, pose)[:2]
                faces = scene.faces_near(centre, nav.door_model_radius_m, scene.f0_pose)
            tasks.append(
                Task(
                    "via" if via else "goal",
                    name,
                    pose=pose,
                    tol_m=step.tolerance_m,
                    tol_deg=math.inf if via else step.tolerance_deg,  # a waypoint: any heading
                    timeout_s=step.timeout_s or nav.goal_timeout_s,
                    faces=faces,
                )
            )
        elif isinstance(step, DoorStep):
            d = scene.scene.doorway(step.door)
            opening = geo.transform_points(to_f0, np.asarray(d.opening, dtype=float))
            leaves = tuple(geo.transform_points(to_f0, p) for p in scene.scene.leaves_of(d))
            centre = np.mean(np.asarray(d.opening, dtype=float), axis=0)
            faces = scene.faces_near(centre, nav.door_model_radius_m, scene.f0_pose)
            tasks.append(
                Task(
                    "door",
                    d.name,
                    door=Doorway(d.name, opening, d.depth, leaves, faces),
                    timeout_s=step.timeout_s or nav.door_timeout_s,
                )
            )
        elif isinstance(step, ScanStep | TurnStep):  # both turn in place
            kind, deg = (
                ("scan", step.scan_deg) if isinstance(step, ScanStep) else ("turn", step.turn_deg)
            )
            tasks.append(
                Task(
                    kind,
                    f"{kind} {deg:g} deg",
                    scan_rad=math.radians(deg),
                    timeout_s=nav.goal_timeout_s,
                )
            )
        elif isinstance(step, ApproachWallStep):
            tasks.append(
                Task(
                    "approach",
                    f"approach a wall to {step.approach_wall_m:g} m",
                    approach_m=step.approach_wall_m,
                    timeout_s=step.timeout_s or nav.goal_timeout_s,
                )
            )
        else:
            tasks.append(
                Task(
                    "wall_follow",
                    f"{step.wall_follow} wall",
                    wall=(step.wall_follow, step.distance_m, step.length_m, step.until_corner),
                    timeout_s=step.timeout_s or nav.goal_timeout_s,
                )
            )
    return tasks


def _free_pose(scene: CompiledScene, robot: RobotSpec, margin_m: float):
    """Whether the robot, its footprint shrunk by ``margin_m`` on every side, can stand at a
    pose in F0: clear of the scene's blocking bodies (``CompiledScene.footprint_contacts``)."""
    x, y = robot.footprint_m
    inner = robot.model_copy(
        update={"footprint_m": (max(x - 2 * margin_m, 0.01), max(y - 2 * margin_m, 0.01))}
    )

    def free(pose_f0: np.ndarray) -> bool:
        pose = geo.compose(scene.f0_pose, np.asarray(pose_f0, dtype=float))
        return not scene.footprint_contacts(pose, inner)

    return free


def run(
    cfg: RunConfig,
    logger=None,
    progress: bool = False,
    prepared: Prepared | None = None,
    stop=None,
    backend: Backend | None = None,
) -> RunResult:
    """Run ``cfg``'s mission; log to ``logger`` (default: nothing). ``stop``: a callable
    polled after every control step; when it returns true the run ends there (interrupted)
    and everything up to that step is returned as usual. ``backend``: the robot (default:
    ``make_backend(cfg, prepared)``), closed at the end of the step loop."""
    logger = logger or NullLogger()
    prepared = prepared or prepare(cfg)
    scene = prepared.scene
    sim = backend or make_backend(cfg, prepared)
    world_to_f0 = geo.inverse(scene.f0_pose)
    source = cfg.localisation.pose_source
    start_f0 = None if prepared.bootstrap else geo.compose(world_to_f0, prepared.start_world)
    known_map = (
        scene_line_map(scene, cfg.localisation.scene_map_min_length_m)
        if cfg.localisation.line_map == "scene"
        else None
    )
    localizer = Localizer(
        cfg.robot, cfg.localisation, start_f0, known_map, dt=sim.dt, sonar=cfg.sim.sonar
    )
    navigator = Navigator(
        prepared.tasks,
        cfg.robot,
        cfg.controller,
        cfg.navigation,
        scene.f0_extent(),
        sim.dt,
        sonar=cfg.sim.sonar,  # its cone, and the door approach fixes' model
        scene_faces=(  # for the fixes of a lost estimate
            scene.faces_near(np.zeros(2), math.inf, scene.f0_pose)
            if cfg.navigation.door_model == "scene"
            else None
        ),
        free_pose=(
            _free_pose(scene, cfg.robot, cfg.navigation.fix_free_margin_m)
            if cfg.navigation.door_model == "scene" and cfg.navigation.fix_free_margin_m is not None
            else None
        ),
    )
    boot_nav = cfg.navigation.model_copy(update={"avoider": "none"})
    bootstrap = (
        Navigator(
            prepared.bootstrap, cfg.robot, cfg.controller, boot_nav, _odom_extent(scene), sim.dt
        )
        if prepared.bootstrap
        else None
    )
    n_max = round(cfg.duration_s / sim.dt)
    grid = make_grid(cfg.grid, scene.f0_extent(), cfg.robot, cfg.sim.sonar)
    localizer.grid = grid
    graph = (
        PoseGraph(cfg.graph, cfg.robot, cfg.localisation.odometry) if cfg.graph.enabled else None
    )
    n_keys_logged = 0

    # Every row up to the last step is written (the EKF's NaN until F0 is known); np.zeros
    # leaves the pages of the steps a shorter run never takes untouched.
    t = np.zeros(n_max + 1)
    truth = np.zeros((n_max + 1, 3))
    odom = np.zeros((n_max + 1, 3))
    ekf = np.zeros((n_max + 1, 3))
    ekf_cov = np.zeros((n_max + 1, 3, 3))
    cmds = np.zeros((n_max + 1, 2))
    ranges = np.zeros((n_max + 1, cfg.robot.n_sonars))
    nis: list[float] = []
    door_fixes = {"fused": 0, "relocalised": 0, "refused": 0, "not_free": 0}
    f0_found_t, f0_est_world = math.nan, None
    logger.start(scene, cfg.robot, cfg.sim.sonar.range_max_m)
    frame = sim.reset()
    sonar_filter = make_sonar_filter(cfg.sonar_filter)
    collision_steps = n_contacts = n_walls = 0
    shown_goal = None
    wall0 = time.perf_counter()
    bar = tqdm(total=n_max, disable=None if progress else True, unit="step", leave=False)
    k = 0
    complete, interrupted = True, False
    backend_error: str | None = None
    graph_error: str | None = None
    fault_log: list[tuple[float, str]] = []  # faults the simulator injected (t, text)
    while True:
        logger.set_time(k, frame.t)
        if frame.collided:
            collision_steps += 1
            if sim.collisions > n_contacts:  # a new contact, not the same one going on
                n_contacts = sim.collisions
                logger.event(
                    f"t={frame.t:.2f} s: collision with {', '.join(frame.contacts)}", "ERROR"
                )
        true_f0 = geo.compose(world_to_f0, frame.true_pose)
        sonar = sonar_filter(frame.sonar_ranges)  # what the estimator and navigator use
        est = localizer.step(frame.wheel_angles, sonar)
        for _kind, text in est.events:
            logger.event(f"t={frame.t:.2f} s: {text}")
        for t_fault, text in _drain(sim.fault_events):
            logger.event(f"t={t_fault:.2f} s: {text}", "WARN")
            fault_log.append((t_fault, text))
        if est.corner is not None:
            f0_found_t = frame.t
            f0_est_world = geo.compose(frame.true_pose, est.corner.f0_in_base)
        t[k], truth[k], odom[k], ranges[k] = frame.t, true_f0, est.odom_pose, sonar
        if not est.f0_known:  # no estimate in F0 yet
            ekf[k], ekf_cov[k] = np.nan, np.nan
        nis.extend(est.nis)
        if est.f0_known:
            # F0 just found, or lines extracted: the map is new or may have changed.
            if est.corner is not None or est.scan_base is not None:
                walls = _known_walls(localizer.ekf.map)
                if len(walls) != n_walls or est.nis:  # new walls, or known ones seen further
                    n_walls = len(walls)
                    navigator.set_known_walls(walls)
            odom_f0_now = geo.compose(localizer.f0_from_odom, est.odom_pose)
            pose = {"ekf": est.pose_f0, "truth": true_f0, "odometry": odom_f0_now}[source]
            # Whoever drives, the fixes and the scene check serve the EKF: around its estimate.
            command = navigator.update(
                pose, sonar, frame.t, odom_f0_now, est.cov_f0, localizer.lost, est.pose_f0
            )
            done = navigator.done
            if command.scene_check is not None:
                kind, text = command.scene_check
                if kind == "lost":
                    localizer.declare_lost()
                elif not localizer.declare_found():
                    text += ", not taken: a lost fix waits to be confirmed"
                logger.event(f"t={frame.t:.2f} s: {text}", "WARN" if kind == "lost" else "INFO")
            fix = None
            if command.position_fix is not None and cfg.localisation.door_fix:
                fix = command.position_fix
                kind, text = localizer.position_fix(
                    *fix,
                    confirm=command.position_fix_confirm,
                    echoes=command.position_fix_echoes or None,
                )
                door_fixes[kind] += 1
                logger.event(f"t={frame.t:.2f} s: {text}")
                est.pose_f0, est.cov_f0 = localizer.ekf.pose, localizer.ekf.cov
            ekf[k], ekf_cov[k] = est.pose_f0, est.cov_f0
            grid.update(est.pose_f0, sonar)
            if k % cfg.grid.log_every_steps == 0:
                logger.grid(grid)
            if graph is not None:
                try:
                    if not graph.started:
                        graph.start(k, est.pose_f0, est.cov_f0)
                    else:
                        graph.step(
                            k,
                            *est.increments,
                            est.pose_f0,
                            est.fused,
                            est.headings,
                            est.added,
                            localizer.ekf.map,
                            est.candidates,
                            fix,
                        )
                        if len(graph.key_steps) >= n_keys_logged + cfg.graph.log_every_keyframes:
                            n_keys_logged = len(graph.key_steps)
                            logger.graph(graph.online_poses())
                except RuntimeError as e:  # gtsam: e.g. an indeterminant system
                    graph, graph_error = None, _graph_failed(e, frame.t, logger)
        elif est.settling:  # F0's corner is being measured standing still
            command = NavCommand(np.zeros(2), 0.0, 0.0, math.nan, "settle")
            done = False
        else:
            command = bootstrap.update(est.odom_pose, sonar, frame.t)
            done = False
            if bootstrap.done:
                logger.event(f"t={frame.t:.2f} s: bootstrap finished without finding F0", "ERROR")
                done, complete = True, False
        for ev in command.events:
            logger.event(f"t={ev.t:.2f} s: {ev.text}", ev.level)
            door_fixes["not_free"] += ev.kind == "fix_impossible"
        goal = navigator.current_goal() if est.f0_known else None
        if goal is not None and goal[0] != shown_goal:
            shown_goal = goal[0]
            logger.goal(*goal)
        cmds[k] = command.wheels
        logger.step(true_f0, frame.sonar_ranges, command.wheels, command.goal_distance)
        if est.f0_known:
            logger.estimate(est.pose_f0, est.cov_f0, true_f0, odom_f0_now)
            if est.echo_nis:
                logger.echoes(est.echo_nis)
            if est.scan_base is not None:
                logger.lines(est.pose_f0, est.scan_base, est.lines_base, localizer.ekf.map, est.nis)
        if stop is not None and stop():
            logger.event(f"t={frame.t:.2f} s: interrupted", "WARN")
            interrupted, complete = True, False
            break
        if done or k == n_max:
            break
        try:
            frame = sim.step(command.wheels)
        except CoppeliaError as e:  # the robot is gone: keep what was done
            logger.event(f"t={frame.t:.2f} s: {e}", "ERROR")
            backend_error, complete = str(e), False
            break
        k += 1
        bar.update()
    bar.close()
    online_s = time.perf_counter() - wall0
    sim.close()
    n = k + 1
    odom_f0 = localizer.odom_to_f0(odom[:n]) if localizer.f0_known else np.full((n, 3), np.nan)
    graph_res, graph_f0 = None, np.full((n, 3), np.nan)
    if graph is not None and graph.started:
        try:
            graph_res = graph.finish(localizer.ekf.map)
            graph_f0 = interpolate_poses(graph_res.key_steps, graph_res.optimised, odom[:n])
        except RuntimeError as e:
            graph_error = _graph_failed(e, float(t[n - 1]), logger)
    poses = {"graph": graph_f0, "ekf": ekf[:n], "odometry": odom_f0, "truth": truth[:n]}
    final_grid, final_from, quality = _final_maps(cfg, scene, poses, ranges[:n], grid)
    if graph_res is not None:
        logger.graph(graph_res.optimised, final=True)
        logger.trajectory("graph", graph_f0)
    logger.grid(final_grid)
    logger.close()
    return RunResult(
        t=t[:n],
        truth_f0=truth[:n],
        wheel_cmd=cmds[:n],
        outcomes=navigator.outcomes,
        goal_poses=[task.pose if task.kind == "goal" else None for task in navigator.tasks],
        collisions=sim.collisions,
        collision_steps=collision_steps,
        wall_time_s=time.perf_counter() - wall0,
        online_wall_time_s=online_s,
        complete=complete,
        scene_name=scene.name,
        seed=cfg.seed,
        odometry_f0=odom_f0,
        ekf_f0=ekf[:n],
        ekf_cov=ekf_cov[:n],
        nis=nis,
        f0_found_t=f0_found_t,
        f0_est_world=f0_est_world,
        f0_true_world=scene.f0_pose.copy(),
        pose_source=source,
        graph_f0=graph_f0,
        graph=graph_res,
        grid=final_grid,
        grid_poses=final_from,
        map_quality=quality,
        ranges=ranges[:n],
        door_fixes=door_fixes,
        divergences=localizer.divergences,
        echo_updates=localizer.echo_fused,
        map_walls_added=localizer.walls_added,
        walls_in_state=localizer.walls_in_state,
        heading_relocalisations=localizer.heading_relocalisations,
        encoder_glitches=len(localizer.odometry.glitches),
        lost_alarms=localizer.lost_alarms,
        found_by_scene=localizer.found_by_scene,
        graph_error=graph_error,
        interrupted=interrupted,
        backend=cfg.backend,
        backend_error=backend_error,
        faults=fault_log,
    )


def _final_maps(
    cfg: RunConfig, scene: CompiledScene, poses: dict, ranges: np.ndarray, online: OccupancyGrid
) -> tuple[OccupancyGrid, str, dict]:
    """The map to write — rebuilt from the pose graph's trajectory when there is one, else the
    grid built online with the EKF — and, with ``grid.evaluate``, the quality of the map each
    pose source (graph, EKF, odometry, truth) gives against the scene, every one rebuilt the
    same way (``OccupancyGrid.rebuild``). With ``grid.rebuild: plain`` the online grid is the
    EKF's map already (the same poses, in the same order), so it is not built again."""
    ref = reference(scene, online) if cfg.grid.evaluate else None
    final, final_from, quality = online, "ekf", {}
    for name, p in poses.items():
        if not np.isfinite(p).any() or (ref is None and name != "graph"):
            continue
        if name == "ekf" and cfg.grid.rebuild == "plain":
            g = online
        else:
            g = make_grid(cfg.grid, scene.f0_extent(), cfg.robot, cfg.sim.sonar)
            g.rebuild(p, ranges)
        if ref is not None:
            quality[name] = map_quality(g, ref).as_dict()
        if name == "graph":
            final, final_from = g, "graph"
    return final, final_from, quality


def _graph_failed(e: RuntimeError, t: float, logger) -> str:
    """Log a gtsam failure; the run goes on, its outputs from the EKF."""
    msg = (str(e).strip().splitlines() or ["RuntimeError"])[0]
    logger.event(f"t={t:.2f} s: pose graph failed ({msg}): the EKF trajectory is used", "ERROR")
    return msg


def _drain(events: list) -> list:
    """Take every queued item out of ``events``."""
    out = list(events)
    events.clear()
    return out


def _known_walls(line_map) -> np.ndarray:
    """The seen stretches of the map's walls as segments (K, 2, 2) in F0."""
    segs = [s for s in (m.segment() for m in line_map) if s is not None]
    return np.array(segs) if segs else np.zeros((0, 2, 2))


def write_outputs(result: RunResult, cfg: RunConfig, out_dir: Path) -> None:
    """config.yaml, the truth/odometry/ekf/graph TUM files (F0) and the EKF's covariances,
    the map files and metrics.json (run.rrd is streamed)."""
    atomic_write_text(out_dir / "config.yaml", dump_config(cfg))
    write_tum(out_dir / "truth.tum", result.t, result.truth_f0)
    for name, poses in (
        ("odometry", result.odometry_f0),
        ("ekf", result.ekf_f0),
        ("graph", result.graph_f0),
    ):
        ok = np.all(np.isfinite(poses), axis=1)
        if ok.any():
            write_tum(out_dir / f"{name}.tum", result.t[ok], poses[ok])
            if name == "ekf":  # its covariance, one 3 x 3 per line of ekf.tum
                atomic_write_npy(out_dir / "ekf_cov.npy", result.ekf_cov[ok])
    if result.grid is not None and result.grid.observed().any():
        g = result.grid
        save_map(
            out_dir, g.logodds, g.resolution, g.origin, g.cfg.occupied_thresh, g.cfg.free_thresh
        )
    atomic_write_text(out_dir / "metrics.json", json.dumps(result.metrics(), indent=2) + "\n")
