"""The navigator: runs a mission step by step with a pose estimate and the sonar ranges.

Each control period it takes (pose, ranges, t) and returns wheel speeds, the twist they come
from, and the events of the period (goal reached, goal timed out, stuck, escaped, door passed,
corner, mission complete). It does not know where the pose comes from: the simulator's true
pose, odometry or a filter all work. Everything is in the frame of that pose (F0 for the
pipeline): goal postures, doorway openings and the memory's extent.

Obstacle avoidance during goal steps is chosen by ``NavigationConfig.avoider``:
``none`` (the posture controller alone), ``braitenberg`` (eq. 2.3 added to its wheel speeds)
or ``dwa`` (``navigation.dwa``). Any of them can get stuck; a step that makes no progress for
``stuck_s``, or stays on one spot that long away from its goal, triggers an escape (back off
if the rear is clear, turn in place the way the body clears the remembered echoes), at most
``max_escapes`` times before the goal is given up.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from pydantic import Field

from navigation.behaviours import (
    ApproachWall,
    DoorPass,
    Output,
    ScanTurn,
    WallFollow,
    door_frame,
)
from navigation.braitenberg import Braitenberg, BraitenbergConfig
from navigation.doorfix import DoorModel, SceneCheck, pose_fix
from navigation.dwa import DWAConfig, DynamicWindow, outside_footprint
from navigation.kinematics import saturate_wheels, wheel_command
from navigation.memory import EchoMemory
from navigation.posture import PostureConfig, PostureController
from sim import geometry as geo
from sim.robot import RobotSpec
from sim.sonar import SonarConfig
from sim.strict import StrictModel

# A place fix's 1-sigma (x and y in the place's frame, heading): the RMS error of 108 fixes on
# 20 tours driven with the EKF (seeds 0-19) searched over the door pass's whole window (a
# goal's surroundings 8.1 cm and 3.9 deg, a doorway's approach 4.9 cm and 3.0 deg); searched
# within 3 sigma as now, 65 fixes: 6.7 cm and 3.2 deg, 3.0 cm and 1.9 deg.
PLACE_FIX_SIGMA = (0.08, 0.08, math.radians(4.0))
LOST_FIX_MIN_ECHOES = 40  # a lost fix's window needs this many (``_lost_fix``)


def _ring_points(rings: int, spacing: float) -> np.ndarray:
    """(M, 2) offsets: the origin, then ``rings`` rings, ring i of 6 i points at i
    ``spacing`` from it (a hexagonal cover), nearest first."""
    pts = [np.zeros(2)]
    for i in range(1, rings + 1):
        a = np.arange(6 * i) * (2 * math.pi / (6 * i))
        pts.extend(i * spacing * np.column_stack([np.cos(a), np.sin(a)]))
    return np.array(pts)


def _beyond(door: Doorway, pose: np.ndarray, target: np.ndarray) -> bool | None:
    """Whether ``target`` (x, y, ...) lies beyond ``door``'s doorway from the robot at
    ``pose``; None when the robot stands within the wall's depth of the opening."""
    center, normal = door_frame(door.opening, pose[:2])
    if float(normal @ (center - pose[:2])) < 0.5 * door.depth:
        return None
    return float(normal @ (target[:2] - center)) > 0


def _lost_centres(rings: int, spacing: float) -> np.ndarray:
    """The lost searches' centres in turn, as offsets from the estimate: the estimate itself
    every other time, the ring points (``_ring_points``) in between. Going round the rings
    alone, 1 try in 19 (2 rings) was around the estimate, and a robot lost 22 cm off stood
    at its goal until the tries were spent on ring points (consistent-profile tour seed 22)."""
    ring = _ring_points(rings, spacing)[1:]
    out = np.zeros((2 * len(ring) or 1, 2))
    out[1::2] = ring
    return out


class NavigationConfig(StrictModel):
    """How the navigator avoids obstacles, gets unstuck and passes doors."""

    avoider: Literal["dwa", "braitenberg", "none"] = "dwa"
    braitenberg: BraitenbergConfig = BraitenbergConfig()
    dwa: DWAConfig = DWAConfig()
    dwa_every_steps: int = Field(2, ge=1, description="DWA decision period in control steps")
    memory_horizon_s: float = Field(30.0, gt=0, description="how long an echo is remembered")
    memory_cell_m: float = Field(0.05, gt=0)
    memory_min_hits: int = Field(
        1,
        ge=1,
        le=2,
        description="readings that must echo from a cell (2: within 0.5 s) to make it an obstacle",
    )
    memory_arc_half_angle_deg: float = Field(
        12.0, ge=0, le=15.0, description="bearing spread of the arc each echo stamps"
    )
    memory_arc_trim: bool = Field(
        True,
        description="leave out the parts of an echo's arc inside another sonar's cone that "
        "that sonar sees through (no echo within its reach, or one beyond them); the "
        "eighteenth session's default (the arcs' ends smeared a door leaf's end into the "
        "robot's turning circle)",
    )
    memory_frame: Literal["odometry", "pose"] = Field(
        "pose",
        description="the echo memory's frame: 'odometry' (dead reckoning, which never jumps; "
        "echoes follow the robot through a correction of the estimate) or 'pose' (the "
        "navigator's pose)",
    )
    memory_forget_jump_m: float = Field(
        0.2,
        ge=0,
        description="with memory_frame 'pose': when the pose jumps against the odometry by "
        "more than this between two periods (a place fix, a re-localisation; the base point's "
        "move plus 0.5 m times the turn), the echo memory forgets what it holds, since those "
        "echoes sit where the old estimate put them; the nineteenth session's default; 0: "
        "never)",
    )
    posture_restart_jump_m: float = Field(
        0.05,
        ge=0,
        description="when the pose jumps against the odometry by more than this between two "
        "periods (measured as for memory_forget_jump_m), the posture controller chooses its "
        "driving direction again, as for a new goal: a fix that puts the goal behind the robot "
        "then has it back up, not loop round at the turn-rate limit (the twenty-first "
        "session's default; 0: never)",
    )
    goal_timeout_s: float = Field(120.0, gt=0)
    stuck_s: float = Field(10.0, gt=0, description="no progress for this long = stuck")
    stuck_progress_m: float = Field(0.15, gt=0, description="progress that resets the clock")
    stuck_place_fix: bool = Field(
        True,
        description="after an escape, try the next place fix window whatever the estimate's "
        "std (place_fix_sigma_m): an estimate 10 cm off with a std of 7.5 cm kept the robot "
        "from a goal beside a plant",
    )
    stuck_radius_m: float = Field(
        0.1,
        ge=0,
        description="... and stuck too when, more than stuck_far_m from the goal, the robot "
        "stayed within this of where it is for stuck_s, whatever the progress measure says "
        "(tour seed 6: a dance in front of the ghost's foliage for 120 s, the navigation "
        "function's value falling as the echo memory changed; 0: off)",
    )
    stuck_far_m: float = Field(0.5, ge=0, description="... (the goal's own final turn is not)")
    max_escapes: int = Field(4, ge=0)
    door_staging_m: float = Field(1.2, gt=0, description="staging pose distance from a doorway")
    door_speed_m_s: float = Field(0.25, gt=0)
    door_timeout_s: float = Field(90.0, gt=0)
    door_approach_fix: bool = Field(
        True,
        description="locate the robot across a doorway from the sonars before it enters "
        "(navigation.doorfix; needs the ring's model)",
    )
    door_model: str = Field(
        "scene",
        pattern="^(doorway|scene)$",
        description="what the approach fix matches the echoes against: the doorway alone (its "
        "wall face, posts and open leaves) or every face the scene file has within "
        "door_model_radius_m of it (walls, furniture: the default; on the way out of the west "
        "office the office's west wall, 0.5 m beside the door, left the doorway alone "
        "explaining too few echoes for a fix)",
    )
    door_model_radius_m: float = Field(
        2.0, gt=0, description="... the scene's faces this close to the opening's centre"
    )
    door_retries: int = Field(
        3, ge=0, description="times a blocked crossing backs off and tries again"
    )
    door_lost_wait_s: float = Field(
        10.0,
        ge=0,
        description="while the localiser says it is lost, a door step aligned in front of its "
        "doorway stands this long before it crosses, the lost fixes going on meanwhile (a "
        "kidnapped robot 0.8 m off had crossed into the post four times in a row; the "
        "twenty-first session's default; 0: crosses at once); a crossing blocked while lost "
        "(by an echo ahead or a stall, not by the approach fix's lateral error) backs off, "
        "waits again, and is given up if the robot is still lost then",
    )
    place_fix_m: float = Field(
        2.0,
        ge=0,
        description="approach fixes also on the way to a doorway's staging pose (the goal "
        "before a door step, the door step's approach) within this of the opening, and to a "
        "goal within this of it (against the scene's faces within door_model_radius_m of the "
        "goal), while the estimate is too uncertain for where it is going (0: only the door "
        "pass's own, once it drives through). An estimate 30 cm off after the open room put a "
        "staging pose beside an open leaf, a goal beside a plant, where the robot could not "
        "get to",
    )
    place_fix_sigma_m: float = Field(
        0.1,
        gt=0,
        description="... tried while the estimate's position std (its larger axis) exceeds "
        "this; none without a covariance (the pipeline gives the EKF's, whatever drives)",
    )
    scene_fix_sigma_m: float = Field(
        0.0,
        ge=0,
        description="scene fixes: place fixes also away from goals and doors, wherever the "
        "scene has faces within door_model_radius_m of the estimate, while its position std "
        "exceeds this (0: off, the default: on tour seeds 0-19 0.02-0.05 took the EKF from "
        "0.10 to 0.07-0.08 m median, but cost goals and contacts under kidnapping and lost "
        "echoes)",
    )
    scene_fix_std_m: float = Field(0.08, gt=0, description="... their position std")
    scene_fix_std_deg: float = Field(4.0, gt=0, description="... and heading std")
    lost_fix_search_m: float = Field(
        0.75,
        ge=0,
        description="while the localiser says it is lost (its lines fit no wall): place fixes "
        "wherever the scene has faces within door_model_radius_m of the estimate, searched "
        "this far either way (0: off; needs the scene's faces)",
    )
    lost_fix_search_deg: float = Field(
        50.0,
        gt=0,
        le=60,
        description="... and this in heading (a pose found within 3 deg of the edge is "
        "refused: after a 20 deg kidnapping the estimate was 22-25 deg off on EKF-driven "
        "seed 5; seeds 5, 6 and 19 never recovered with 25; a slip burst in the open room "
        "turns the heading by up to 35-40 deg: with 50 and 3 rings the slip bursts reach 152 "
        "of 180 goals, with 35 and 2 rings 106)",
    )
    lost_fix_tries: int = Field(
        20,
        ge=0,
        description="... at most this many times around the estimate each time the localiser "
        "gets lost (with lost_fix_rings, each followed by one around a ring point)",
    )
    lost_fix_rings: int = Field(
        3,
        ge=0,
        description="... centred in turn, one window each, on the estimate and, every other "
        "window, on the next point of this many rings around it (ring i: 6 i points at i "
        "lost_fix_ring_m), back to the first point after a fix: the scene check may say lost "
        "only when the estimate is beyond the search (kidnapped consistent-profile seed 14: "
        "1.4 m off, 14 s later), where the scene often has no faces either. Needs "
        "localisation.lost_fix_adopt (else the fix that would confirm one found off the "
        "estimate is searched around the estimate again)",
    )
    lost_fix_ring_m: float = Field(1.0, gt=0, description="... the rings' spacing")
    scene_check_explained: float = Field(
        0.3,
        ge=0,
        lt=1,
        description="the scene check (needs the scene's faces and an estimate with a "
        "covariance): the localiser is told it is lost when, on scene_check_times checks in a "
        "row (one every 10 readings), fewer than this fraction of the last 30 readings' echoes "
        "lie where the scene's faces within door_model_radius_m put them, read from the "
        "estimate (0: off)",
    )
    scene_check_found: float = Field(
        0.7,
        ge=0,
        le=1,
        description="... and, while the localiser is lost (whatever said so), it is told the "
        "estimate is found when at least this fraction lie there on scene_check_times checks "
        "in a row (0: never)",
    )
    scene_check_times: int = Field(3, ge=1, description="... checks in a row")
    fix_free_margin_m: float | None = Field(
        0.03,
        ge=0,
        description="a place or lost fix is refused where the robot's footprint, shrunk by "
        "this on every side (a right fix is a few cm off), overlaps a blocking body of the "
        "scene file: the robot cannot stand there (None: not checked)",
    )
    wall_follow_speed_m_s: float = Field(0.25, gt=0)
    confirm_steps: int = Field(
        1,
        ge=1,
        le=20,
        description="a behaviour's sonar trigger (wall ahead, corner) must hold this many "
        "periods in a row (against false echoes)",
    )


@dataclass(frozen=True)
class Doorway:
    """A doorway in the navigator's frame: the two ends of the opening and the wall depth."""

    name: str
    opening: np.ndarray  # (2, 2)
    depth: float
    leaves: tuple[np.ndarray, ...] = ()  # open door leaves, polygons (N, 2)
    faces: np.ndarray | None = None  # (K, 3, 2): the scene's faces near it: a, b, outward normal


@dataclass
class StepOutcome:
    """How one mission step ended."""

    name: str
    kind: str  # the task's: goal | via | door | scan | turn | approach | wall_follow
    status: str = "pending"  # pending | active | reached | timeout | failed | skipped
    t_start: float = math.nan
    t_end: float = math.nan
    final_distance_m: float = math.nan
    final_heading_error_deg: float = math.nan
    escapes: int = 0


@dataclass(frozen=True)
class Event:
    t: float
    kind: str
    text: str
    level: str = "INFO"


@dataclass
class NavCommand:
    wheels: np.ndarray  # [left, right] rad/s
    v: float
    omega: float
    goal_distance: float
    mode: str
    events: list[Event] = field(default_factory=list)
    # Measured by the sonars at a doorway: ((x, y) or (x, y, theta), covariance).
    position_fix: tuple[np.ndarray, np.ndarray] | None = None
    # The fix comes from a place fix (``place_fix_m``): a second one must confirm it before
    # it may re-localise the estimate.
    position_fix_confirm: bool = False
    # The echoes of a place or lost fix's window (``_place_fix``, ``_lost_fix``; 0 for the
    # door passes' own fixes).
    position_fix_echoes: int = 0
    # The scene check's verdict (``scene_check_explained``): ("lost" or "found", text).
    scene_check: tuple[str, str] | None = None


_DRIVEN_TO = ("goal", "via")  # the task kinds the posture controller drives to


@dataclass
class Task:
    kind: str  # goal, via (a waypoint), door, scan, turn, approach, wall_follow
    name: str
    pose: np.ndarray | None = None  # goal (or waypoint) posture
    tol_m: float | None = None  # None: the posture controller's tolerance
    tol_deg: float | None = None  # inf: any heading (a waypoint)
    timeout_s: float = 120.0
    door: Doorway | None = None
    scan_rad: float = 0.0
    wall: tuple[str, float, float, bool] | None = None  # side, distance, length, until corner
    approach_m: float = 0.0
    faces: np.ndarray | None = None  # a goal's surroundings: the scene's faces near it (K, 3, 2)


def turn_contact_deg(
    points: np.ndarray,
    footprint_m: tuple[float, float],
    axle_x_m: float,
    sign: int,
    margin_m: float = 0.03,
    max_deg: float = 90.0,
    step_deg: float = 3.0,
) -> float:
    """How far [deg] the robot can turn in place (about its axle centre, ``axle_x_m`` ahead of
    the base point) towards ``sign`` (+1 counter-clockwise) before an obstacle point (N, 2),
    in the base frame, enters its footprint grown by ``margin_m``; inf if none does within
    ``max_deg``. Turning counter-clockwise the front sweeps to the left and the rear to the
    right, so an echo close behind on the right blocks that turn though the left is free."""
    if not len(points):
        return math.inf
    hx, hy = 0.5 * footprint_m[0] + margin_m, 0.5 * footprint_m[1] + margin_m
    rel = points - np.array([axle_x_m, 0.0])
    reach = math.hypot(hx + abs(axle_x_m), hy)
    rel = rel[np.einsum("ij,ij->i", rel, rel) <= reach * reach]
    if not len(rel):
        return math.inf
    angles = np.radians(np.arange(step_deg, max_deg + 1e-9, step_deg))
    c, s = np.cos(-sign * angles)[:, None], np.sin(-sign * angles)[:, None]
    x = c * rel[:, 0] - s * rel[:, 1] + axle_x_m  # the points seen from the turned robot
    y = s * rel[:, 0] + c * rel[:, 1]
    hit = np.any((np.abs(x) <= hx) & (np.abs(y) <= hy), axis=1)
    return float(np.degrees(angles[np.argmax(hit)])) if hit.any() else math.inf


class _Track:
    """Times and positions (t, x, y) since a reset, read every period by the stuck-on-one-spot
    test: rows [start, end) of one array that grows when full."""

    def __init__(self, capacity: int = 512):
        self.rows = np.empty((capacity, 3))
        self.start = self.end = 0

    def clear(self) -> None:
        self.start = self.end = 0

    def append(self, t: float, x: float, y: float) -> None:
        if self.end == len(self.rows):
            n = self.end - self.start
            if 2 * n > len(self.rows):
                self.rows = np.concatenate([self.rows[self.start :], np.empty_like(self.rows)])
            else:
                self.rows[:n] = self.rows[self.start : self.end].copy()
            self.start, self.end = 0, n
        self.rows[self.end] = (t, x, y)
        self.end += 1


class _Escape:
    """Back off (if the rear is clear), then turn in place: the way the remembered echoes let
    the body turn farther (``turn_contact_deg``), or when both are free, or equally blocked,
    towards the freer side. A turn the pose does not follow (something the sonars missed, such
    as a thin door leaf, blocks the body: the wheels stall) is tried the other way once, then
    given up."""

    STALL_S = 1.0  # turning this long ...
    STALL_RAD = 0.05  # ... by less than this is a blocked turn

    def __init__(self, ranges: np.ndarray, back: bool, free_deg: tuple[float, float] | None):
        """``free_deg``: how far the body can turn (clockwise, counter-clockwise) [deg]."""
        left = np.nan_to_num(ranges[[0, 1, 2, 13, 14, 15]], posinf=1.5).sum()
        right = np.nan_to_num(ranges[[5, 6, 7, 8, 9, 10]], posinf=1.5).sum()
        sign = 1 if left >= right else -1
        if free_deg is not None and free_deg[0] != free_deg[1]:
            sign = 1 if free_deg[1] > free_deg[0] else -1
        self.turn = ScanTurn((math.pi / 2) * sign, omega=0.8)
        self.back_left = 1.0 if back else 0.0  # seconds of backing off
        self._turning_s, self._turned, self._last, self._reversed = 0.0, 0.0, None, False

    def update(self, pose, ranges, t, dt) -> Output:
        if self.back_left > 0:
            self.back_left -= dt
            rear = np.min(ranges[9:15])
            if rear > 0.35:
                return Output(-0.15, 0.0)
            self.back_left = 0.0
        if self._last is not None:
            self._turned += abs(geo.wrap_angle(float(pose[2]) - self._last))
        self._last = float(pose[2])
        if self._turning_s >= self.STALL_S:
            if self._turned < self.STALL_RAD:
                if self._reversed:
                    return Output(0.0, 0.0, True, [("escape_blocked", "escape turn blocked")])
                self.turn = ScanTurn(-self.turn.sign * math.pi / 2, omega=0.8)
                self._reversed = True
            self._turning_s, self._turned = 0.0, 0.0
        self._turning_s += dt
        return self.turn.update(pose, ranges, t)


class Navigator:
    """Runs mission steps; see the module docstring."""

    def __init__(
        self,
        tasks: list[Task],
        robot: RobotSpec,
        posture: PostureConfig,
        cfg: NavigationConfig,
        extent: tuple[float, float, float, float],
        dt: float,
        cone_half_angle_rad: float = math.radians(15.0),
        sonar: SonarConfig | None = None,
        scene_faces: np.ndarray | None = None,
        free_pose: Callable[[np.ndarray], bool] | None = None,
    ):
        """``sonar``: the ring's model (range, cone, incidence), for the door passes'
        approach fixes (none without it). ``scene_faces``: every face (K, 3, 2: ends and
        outward normal) the scene's sonars can see, in the pose's frame, for the fixes of a
        lost estimate (none without them). ``free_pose``: whether the robot can stand at a
        pose of that frame (its footprint clear of the scene's blocking bodies); a place or
        lost fix where it cannot is refused (none refused without it)."""
        self.robot = robot
        self._free_pose = free_pose
        self.sonar = sonar
        self._mounts = np.column_stack([robot.sonar_xy, robot.sonar_yaw])  # for the fixes' models
        self.cone_half_angle = (
            cone_half_angle_rad if sonar is None else math.radians(sonar.cone_half_angle_deg)
        )
        self.cfg = cfg
        self.dt = dt
        self.tasks = tasks
        self.outcomes = [StepOutcome(t.name, t.kind) for t in self.tasks]
        self.posture = PostureController(posture, robot.axle_offset_m)
        self.memory = EchoMemory(
            extent,
            robot.sonar_xy,
            robot.sonar_yaw,
            cfg.memory_cell_m,
            cfg.memory_horizon_s,
            cfg.memory_arc_half_angle_deg,
            min_hits=cfg.memory_min_hits,
            trim_cone_deg=math.degrees(self.cone_half_angle) if cfg.memory_arc_trim else 0.0,
            trim_range_m=sonar.range_max_m if sonar is not None else 1.0,
        )
        self.braitenberg = Braitenberg(cfg.braitenberg, robot.n_sonars)
        self.dwa = (
            DynamicWindow(cfg.dwa, extent, robot.footprint_m, robot.axle_offset_m)
            if cfg.avoider == "dwa"
            else None
        )
        self.index = -1
        self._k = 0
        self._behaviour = None
        self._escape: _Escape | None = None
        self._held: tuple[float, float] | None = None
        self._mem_pose: np.ndarray | None = None
        self._jump_ref: tuple | None = None  # (pose, odometry) of the last period
        self._mem_to_pose: np.ndarray | None = None
        self._odom: np.ndarray | None = None
        self._est: np.ndarray | None = None  # the localiser's estimate (``update``)
        self._best_progress = math.inf
        self._progress_t = 0.0
        self._track = _Track()  # (t, x, y) since the reset
        # Approach fixes on the way (``_place_fix``): the last readings, the periods until the
        # next try, the pose's covariance and the places' models with their frames.
        self._place_hist: deque[tuple[np.ndarray, np.ndarray]] = deque(maxlen=30)
        self._place_wait = 0
        self._pose_cov: np.ndarray | None = None
        self._lost = False
        self._door_blocked_lost = -1  # the door step whose crossing was blocked while lost
        self._lost_tries = 0  # lost fixes tried since the localiser got lost
        self._door_wait_since: tuple[int, float] | None = None  # (step, t) of a lost wait
        self._lost_centre = 0  # the next lost fix's search centre (``_lost_centres``)
        self._fix_echoes = 0  # the echoes of this period's fix window (``_place_window``)
        self._lost_centres = _lost_centres(cfg.lost_fix_rings, cfg.lost_fix_ring_m)
        self._place_k = -1  # the period the place fixes' window last took a reading
        self._stuck_fix = False
        self._scene_faces = None if scene_faces is None else np.asarray(scene_faces, float)
        self._place_models: dict[tuple, tuple[DoorModel | None, np.ndarray]] = {}
        # The place models of the scene's faces, by the faces in reach (the scene check's and
        # the scene fixes').
        self._scene_models: dict[bytes, DoorModel] = {}
        self.scene_check = (
            SceneCheck(
                self._scene_faces,
                sonar,
                self._mounts,
                cfg.scene_check_explained,
                cfg.scene_check_found,
                cfg.scene_check_times,
                radius_m=cfg.door_model_radius_m,
                models=self._scene_models,
            )
            if self._scene_faces is not None and sonar is not None and cfg.scene_check_explained > 0
            else None
        )

    # ---------------------------------------------------------------------------------------
    @property
    def done(self) -> bool:
        return self.index >= len(self.tasks)

    @property
    def current(self) -> Task | None:
        return self.tasks[self.index] if 0 <= self.index < len(self.tasks) else None

    def current_goal(self) -> tuple[str, np.ndarray] | None:
        """Name and posture the robot is heading for now (a goal, or a door's staging pose)."""
        task = self.current
        if task is None:
            return None
        if task.kind in _DRIVEN_TO:
            return task.name, task.pose
        if task.kind == "door" and isinstance(self._behaviour, DoorPass):
            return f"{task.name} (staging)", self._behaviour.staging
        return None

    def _start(self, t: float, pose: np.ndarray, ranges: np.ndarray, events: list[Event]) -> None:
        self.index += 1
        self._escape = None
        self._stuck_fix = False  # no escape's place fix pending for the new step
        self._behaviour = None
        self._held = None
        self._place_hist.clear()
        if self.done:
            n_ok = sum(o.status == "reached" for o in self.outcomes)
            events.append(
                Event(
                    t, "mission_complete", f"mission complete: {n_ok}/{len(self.tasks)} steps done"
                )
            )
            return
        task, out = self.tasks[self.index], self.outcomes[self.index]
        out.status, out.t_start = "active", t
        skip = self._skip(task, pose)
        if skip is not None:
            kind, why = skip
            out.status, out.t_end = "skipped", t
            where = f"step {self.index + 1}/{len(self.tasks)}: {task.kind} '{task.name}'"
            events.append(Event(t, kind, f"{where} skipped: {why}", "WARN"))
            self._start(t, pose, ranges, events)
            return
        self._reset_progress(t)
        if task.kind in _DRIVEN_TO:
            self.posture.set_goal(task.pose, task.tol_m, task.tol_deg)
        elif task.kind == "door":
            self._behaviour = DoorPass(
                task.door.opening,
                task.door.depth,
                pose,
                self.cfg.door_staging_m,
                speed=self.cfg.door_speed_m_s,
                sonar_xy=self.robot.sonar_xy,
                cone_half_angle_rad=self.cone_half_angle,
                confirm_steps=self.cfg.confirm_steps,
                dt=self.dt,
            )
            self._behaviour.model = self._door_model(task.door, self._behaviour.door_pose)
            self.posture.set_goal(self._behaviour.staging, 0.04, 3.0)
        elif task.kind in ("scan", "turn"):
            self._behaviour = ScanTurn(task.scan_rad)
        elif task.kind == "approach":
            self._behaviour = ApproachWall(
                task.approach_m, self.cfg.wall_follow_speed_m_s, self.cfg.confirm_steps
            )
        elif task.kind == "wall_follow":
            side, dist, length, until_corner = task.wall
            self._behaviour = WallFollow(
                side,
                dist,
                length,
                self.robot.sonar_xy,
                self.cfg.wall_follow_speed_m_s,
                stop_at_corner=until_corner,
                confirm_steps=self.cfg.confirm_steps,
            )
        events.append(
            Event(
                t,
                "step_start",
                f"step {self.index + 1}/{len(self.tasks)}: {task.kind} '{task.name}'",
            )
        )

    def _skip(self, task: Task, pose: np.ndarray) -> tuple[str, str] | None:
        """(event kind, why) when ``task`` is to be skipped as it starts, else None.

        A step given up before (a goal beyond the door, or the door itself) can leave the
        robot on the far side already: crossing would take it away from the goal, and every
        later door step would flip it to the wrong side again. A goal beyond a door step
        given up cannot be reached: driving there would push along the wall the doorway is in
        (an EKF-driven robot that could not cross lost spent 85 s and 4 escapes against the
        partition)."""
        if task.kind == "door":
            here = self._next_goal_on_this_side(task, pose)
            if here is not None:
                return "door_skipped", f"the robot is on the side of the next goal '{here}' already"
        elif task.kind in _DRIVEN_TO:
            door = self._behind_failed_door(task, pose)
            if door is not None:
                return "goal_skipped", f"it lies beyond doorway '{door}', which was not crossed"
        return None

    def _behind_failed_door(self, task: Task, pose: np.ndarray) -> str | None:
        """The name of the door step given up (or timed out) just before ``task``, with no
        other door step between them, when ``task``'s pose lies beyond its doorway from the
        robot (not within the wall's depth of the opening); None otherwise. The door's next
        step (its way back) then finds the robot on the side of the goal after it and is
        skipped too (``_next_goal_on_this_side``)."""
        for k in range(self.index - 1, -1, -1):
            before = self.tasks[k]
            if before.kind != "door":
                continue
            if self.outcomes[k].status not in ("failed", "timeout"):
                return None
            return before.name if _beyond(before.door, pose, task.pose) else None
        return None

    def _next_goal_on_this_side(self, door: Task, pose: np.ndarray) -> str | None:
        """The name of the goal the door step ``door`` leads to (the next goal or waypoint
        step, if no other door step comes first) when it lies on the robot's side of the
        doorway already; None otherwise, and when the robot stands within the wall's depth of
        the opening."""
        for task in self.tasks[self.index + 1 :]:
            if task.kind == "door":
                return None
            if task.kind in _DRIVEN_TO:
                return task.name if _beyond(door.door, pose, task.pose) is False else None
        return None

    def _finish(
        self, t: float, status: str, text: str, events: list[Event], level: str = "INFO"
    ) -> None:
        out = self.outcomes[self.index]
        out.status, out.t_end = status, t
        kind = {"reached": "goal_reached", "timeout": "goal_timeout", "failed": "goal_failed"}
        events.append(
            Event(
                t,
                kind[status] if self.current.kind == "goal" else f"{self.current.kind}_{status}",
                text,
                level,
            )
        )

    # ---------------------------------------------------------------------------------------
    def update(
        self,
        pose: np.ndarray,
        ranges: np.ndarray,
        t: float,
        odom_pose: np.ndarray | None = None,
        pose_cov: np.ndarray | None = None,
        lost: bool = False,
        estimate: np.ndarray | None = None,
    ) -> NavCommand:
        """One control period. ``odom_pose``: dead reckoning in the frame of ``pose`` (it
        drifts but never jumps). With it, the door passes' approach fixes take the shape of
        their windows from it, and with ``memory_frame: odometry`` the echo memory is kept in
        its frame and brought into the pose's frame when used, so that a correction of the
        estimate moves every remembered echo with the robot instead of leaving them where the
        old estimate put them. ``pose_cov``: the estimate's covariance (3 x 3), when it has
        one; an uncertain estimate asks for approach fixes on the way to a doorway. ``lost``:
        the estimate's filter says it has lost track (``lost_fix_search_m``). ``estimate``:
        the localiser's pose in the frame of ``pose`` when the navigator drives with another
        one (the oracle, dead reckoning): the fixes and the scene check, which serve the
        localiser, are then worked out around it and ``pose_cov`` is its covariance (default:
        ``pose`` is the estimate)."""
        self._k += 1
        self._odom = odom_pose
        self._fix_echoes = 0
        self._est = est = pose if estimate is None else estimate
        lost = lost and pose_cov is not None
        if lost and not self._lost:
            self._lost_tries = self._lost_centre = 0
        self._pose_cov, self._lost = pose_cov, lost
        verdict = None
        if self.scene_check is not None and pose_cov is not None and odom_pose is not None:
            verdict = self.scene_check.update(odom_pose, ranges, est, lost)
        events: list[Event] = []
        jump = self._jump(pose, odom_pose)
        if jump > self.cfg.posture_restart_jump_m > 0:
            self.posture.restart()
        if odom_pose is None or self.cfg.memory_frame == "pose":
            if jump > self.cfg.memory_forget_jump_m > 0:
                self.memory.forget()
                events.append(
                    Event(t, "memory_forgotten", f"pose jumped {jump:.2f} m: echo memory cleared")
                )
            self._mem_pose, self._mem_to_pose = pose, None
        else:
            self._mem_pose = odom_pose
            self._mem_to_pose = geo.compose(pose, geo.inverse(odom_pose))
        self.memory.add(self._mem_pose, ranges, t)
        if self.index < 0:
            self._start(t, pose, ranges, events)
        while not self.done:
            cmd = self._step(pose, ranges, t, events)
            if cmd is not None:
                cmd.events, cmd.scene_check = events, verdict
                if self._lost_fixes() and self._place_k != self._k and cmd.position_fix is None:
                    # Not on the way to a goal (door crossings, behaviours): the lost fixes
                    # alone. (On the way, ``_place_fix`` tries them.)
                    window = self._place_window(est, ranges)
                    if window is not None:
                        cmd.position_fix = self._possible(self._lost_fix(est, *window), t, events)
                        cmd.position_fix_confirm = cmd.position_fix is not None
                if cmd.position_fix is not None:
                    cmd.position_fix_echoes = self._fix_echoes
                return cmd
            self._start(t, pose, ranges, events)
        return NavCommand(np.zeros(2), 0.0, 0.0, math.nan, "idle", events, scene_check=verdict)

    def _jump(self, pose: np.ndarray, odom_pose: np.ndarray | None) -> float:
        """How far the pose moved against the odometry since the last period [m]: the base
        point's move plus 0.5 m times the turn, a bound on the move of a point 0.5 m from the
        robot (0 without odometry)."""
        last, self._jump_ref = self._jump_ref, (pose, odom_pose)
        if odom_pose is None or last is None or last[1] is None:
            return 0.0
        moved = geo.compose(last[0], geo.between(last[1], odom_pose))
        d = pose - moved
        return math.hypot(d[0], d[1]) + 0.5 * abs(geo.wrap_angle(float(d[2])))

    def _step(self, pose, ranges, t, events) -> NavCommand | None:
        task, out = self.current, self.outcomes[self.index]
        timeout = task.timeout_s
        if t - out.t_start > timeout:
            self._finish(
                t,
                "timeout",
                f"{task.kind} '{task.name}' timed out after {timeout:.0f} s",
                events,
                "WARN",
            )
            return None
        if self._escape is not None:
            o = self._escape.update(pose, ranges, t, self.dt)
            if not o.done:
                return self._command(o.v, o.omega, math.nan, "escape")
            self._escape = None
            # The finished turn reports "scan_done"; only a turn given up is "escape_blocked"
            # (until the fourteenth session every finished escape was logged as blocked).
            blocked = any(kind == "escape_blocked" for kind, _ in o.events)
            how = "blocked both ways" if blocked else "done"
            events.append(Event(t, "escaped", f"escape manoeuvre {how}, resuming"))
            self._reset_progress(t)
        if task.kind in _DRIVEN_TO or (task.kind == "door" and self._behaviour.phase == "approach"):
            return self._goto(pose, ranges, t, events)
        if task.kind == "door":
            door = self._behaviour
            if door.phase == "retreat":
                o = door.retreat(pose, ranges, self._odom, self._est)
                if not o.done:
                    cmd = self._command(o.v, o.omega, math.nan, "door")
                    cmd.position_fix = o.fix
                    return cmd
                self.posture.set_goal(door.staging, 0.04, 3.0)
                self._reset_progress(t)
                return self._goto(pose, ranges, t, events)
            o = door.cross(pose, ranges, self._odom, self._est)
            if o.done:
                out.status, out.t_end = "reached", t
                events.append(Event(t, "door_passed", f"doorway '{task.name}' crossed"))
                return None
            for _kind, text in o.events:  # blocked before the doorway
                if door.retries > self.cfg.door_retries:
                    self._finish(
                        t,
                        "failed",
                        f"doorway '{task.name}' given up: {text} ({door.retries} attempts)",
                        events,
                        "WARN",
                    )
                    return None
                if self._lost and not door.realigning:
                    # Blocked by an echo or a stall, its next attempt would repeat its error
                    # (kidnapping with re-localisation, seed 7: four times into the same
                    # post): it waits again, aligned, and gives up if still lost then.
                    self._door_blocked_lost, self._door_wait_since = self.index, None
                events.append(
                    Event(
                        t,
                        "door_blocked",
                        f"doorway '{task.name}': {text}; backing off to try again",
                        "WARN",
                    )
                )
            cmd = self._command(o.v, o.omega, math.nan, "door")
            cmd.position_fix = o.fix
            return cmd
        o = self._behaviour.update(pose, ranges, t)
        for kind, text in o.events:
            events.append(Event(t, kind, text))
        if o.done:
            out.status, out.t_end = "reached", t
            return None
        return self._command(o.v, o.omega, math.nan, task.kind)

    def _goto(self, pose, ranges, t, events) -> NavCommand | None:
        task, out = self.current, self.outcomes[self.index]
        ref = self.posture(pose)
        out.final_distance_m = ref.rho
        out.final_heading_error_deg = math.degrees(ref.heading_error)
        if ref.reached:
            if task.kind == "door":
                if self._lost and self._door_wait(t, events):
                    return self._command(0.0, 0.0, ref.rho, "door_wait")
                if self._lost and self._door_blocked_lost == self.index:
                    text = f"doorway '{task.name}' given up: still lost after a crossing "
                    self._finish(t, "failed", text + "blocked while lost", events, "WARN")
                    return None
                self._behaviour.phase = "cross"
                events.append(Event(t, "door_staged", f"aligned in front of '{task.name}'"))
                return self._step(pose, ranges, t, events)
            took = f"after {t - out.t_start:.1f} s (error {100 * ref.rho:.1f} cm"
            if task.kind == "via":
                text = f"waypoint '{task.name}' passed {took})"
            else:
                text = f"goal '{task.name}' reached {took}, "
                text += f"{abs(out.final_heading_error_deg):.1f} deg)"
            self._finish(t, "reached", text, events)
            return None
        avoider = self.cfg.avoider
        if avoider == "dwa":
            goal_xy = self.posture.goal[:2]
            if self._k % self.cfg.dwa_every_steps == 0 or self._held is None:
                pts = self._to_pose(
                    self.memory.points_near(self._mem_pose[:2], self.dwa.reach_m, t)
                )
                self.dwa.maybe_replan(lambda: self.memory_points(t), goal_xy, pose, t)
                path = (
                    self.posture.predict(pose, self.cfg.dwa.horizon_s)
                    if ref.rho < self.cfg.dwa.handover_m
                    else None
                )
                choice = self.dwa.choose(pose, pts, (ref.v, ref.omega), ref.rho, path)
                self._held = (choice.v, choice.omega)
            progress = float(self.dwa.navfn.value(pose[None, :2])[0])
            cmd = self._command(*self._held, ref.rho, "dwa")
            progress += 0.25 * abs(ref.heading_error)
        elif avoider == "braitenberg":
            wheels = wheel_command(ref.v, ref.omega, self.robot) + self.braitenberg(ranges)
            wheels = saturate_wheels(wheels, self.robot.max_wheel_speed_rad_s)
            progress = ref.rho + 0.25 * abs(ref.heading_error)
            cmd = NavCommand(wheels, ref.v, ref.omega, ref.rho, "braitenberg")
        else:
            progress = ref.rho + 0.25 * abs(ref.heading_error)
            cmd = self._command(ref.v, ref.omega, ref.rho, "posture")
        if self._check_stuck(progress, ranges, pose, t, events, ref.rho):
            return None
        cmd.position_fix = self._possible(self._place_fix(self._est, ranges), t, events)
        cmd.position_fix_confirm = cmd.position_fix is not None
        return cmd

    def _possible(self, fix, t: float, events: list[Event]):
        """``fix`` ((pose, covariance) or None), or None when it puts the robot where it
        cannot stand. Beside a cupboard 0.6 m in front of the partition, the window of a lost
        robot also fitted a pose 2-6 cm into the cupboard's end, taken, then a wrong one
        that agreed with nothing: lost 2 m off for the rest of the tour (sweep seeds
        2981519830 and 2926905740)."""
        if fix is None or self._free_pose is None or self._free_pose(fix[0]):
            return fix
        p = fix[0]
        where = f"({p[0]:.3f}, {p[1]:.3f}, {math.degrees(p[2]):.1f} deg)"
        events.append(Event(t, "fix_impossible", f"place fix at {where} refused: not free"))
        return None

    def _door_wait(self, t: float, events: list[Event]) -> bool:
        """Whether a door step aligned while lost still waits (``door_lost_wait_s`` from its
        first period aligned and lost, once per step)."""
        if self._door_wait_since is None or self._door_wait_since[0] != self.index:
            self._door_wait_since = (self.index, t)
            if self.cfg.door_lost_wait_s > 0:
                events.append(
                    Event(t, "door_wait", f"lost in front of '{self.current.name}': waiting")
                )
        return t - self._door_wait_since[1] < self.cfg.door_lost_wait_s

    def _place(self, pose: np.ndarray) -> tuple[DoorModel, np.ndarray] | None:
        """The model the robot can be located against on its way, with its frame: the doorway
        ahead on the way to its staging pose (the door step's approach, or the goal before a
        door step), once within ``place_fix_m`` of the opening and before it; else the goal's
        surroundings within ``place_fix_m`` of the goal. None: nothing to locate against."""
        task = self.current
        nxt = self.tasks[self.index + 1] if self.index + 1 < len(self.tasks) else None
        radius = self.cfg.place_fix_m
        if task.kind == "door" and isinstance(self._behaviour, DoorPass):
            door = self._behaviour  # its own model, in its frame
            _, along = door.lateral_error(pose)
            near = np.hypot(*(pose[:2] - door.center)) <= radius and along <= -0.5 * door.depth
            return (door.model, door.door_pose) if near and door.model is not None else None
        if task.kind in _DRIVEN_TO and nxt is not None and nxt.kind == "door":
            centre, normal = door_frame(nxt.door.opening, task.pose[:2])
            rel = pose[:2] - centre
            if np.hypot(*rel) > radius or rel @ normal > -0.5 * nxt.door.depth:
                return None
            key = ("before door", self.index)
            if key not in self._place_models:
                door_pose = np.array([*centre, math.atan2(normal[1], normal[0])])
                self._place_models[key] = (self._door_model(nxt.door, door_pose), door_pose)
        elif task.kind in _DRIVEN_TO and task.faces is not None and len(task.faces):
            if np.hypot(*(pose[:2] - task.pose[:2])) > radius:
                return None
            key = ("goal", self.index)
            if key not in self._place_models:
                faces = geo.transform_faces(geo.inverse(task.pose), task.faces)
                model = DoorModel(0.0, 0.0, self.sonar, self._mounts, faces=faces, all_around=True)
                self._place_models[key] = (model, task.pose)
        else:
            return None
        model, frame = self._place_models[key]
        return None if model is None else (model, frame)

    def _place_fix(self, pose: np.ndarray, ranges: np.ndarray):
        """An approach fix on the way (``place_fix_m``, ``_place``): the last 30 readings
        against the place's model, while the estimate's position std exceeds
        ``place_fix_sigma_m``, searched within 3 sigma of the estimate (at most the door
        pass's search); then again a window later. Elsewhere, with ``scene_fix_sigma_m``, a
        scene fix: the same against the scene's faces around the estimate while its std
        exceeds that. Returns (pose, covariance) or None."""
        cfg = self.cfg
        if self._pose_cov is None or cfg.place_fix_m <= 0 or not cfg.door_approach_fix:
            return None
        window = self._place_window(pose, ranges)
        if window is None:
            return None
        frames, ranges_k = window
        if self._lost_fixes():
            return self._lost_fix(pose, frames, ranges_k)
        sd = math.sqrt(np.linalg.eigvalsh(self._pose_cov[:2, :2])[-1])
        # A robot stuck near its goal may be stuck because its estimate is off, however
        # certain: the first window after an escape is tried whatever the std.
        place = self._place(pose) if sd > cfg.place_fix_sigma_m or self._stuck_fix else None
        self._stuck_fix = False
        if place is None and 0 < cfg.scene_fix_sigma_m < sd and self._scene_faces is not None:
            model = DoorModel.around(
                self._scene_faces, pose[:2], cfg.door_model_radius_m, self.sonar,
                self._mounts, self._scene_models,
            )  # fmt: skip
            place = None if model is None else (model, np.zeros(3))
            sigma = (cfg.scene_fix_std_m, cfg.scene_fix_std_m, math.radians(cfg.scene_fix_std_deg))
        else:
            sigma = PLACE_FIX_SIGMA
        if place is None:
            return None
        model, frame = place
        across = 1.0 if model.all_around else 0.45
        sd_th = math.sqrt(self._pose_cov[2, 2])
        # Below 1 deg of heading std the heading grid is one value, within the edge: refused.
        # (A floor of 6 deg, which lets those through, made it worse: seeds 0-39 353/360 goals,
        # a mean NEES of 6.1 on seeds 0-19, twice the searching.)
        half = (min(1.0, 3.0 * sd), min(across, 3.0 * sd), min(math.radians(10.0), 3.0 * sd_th))
        # A pose found next to the edge of the search is refused (far from the place, its
        # readings also fit a pose turned by the search's half-width, where the true one lies
        # beyond it).
        fix = pose_fix(model, frame, frames, ranges_k, pose, half, 1.5, sigma)
        self._place_wait = self._place_hist.maxlen
        return fix

    def _place_window(self, pose: np.ndarray, ranges: np.ndarray):
        """The place fixes' window: this period's reading added; (frames, ranges) of the last
        30 when a fix is due, else None. The readings are those of consecutive periods: a
        window left for a while (a door crossing, a stretch not lost) starts again, since a
        kidnapping or a slip may lie in the gap (after a kidnapping at 120 s on EKF-driven
        seed 4 the first lost fix, its window partly read before it, put the robot near where
        its estimate was, 0.5 m off)."""
        if self.sonar is None:
            return None
        if self._place_k != self._k - 1:
            self._place_hist.clear()
        self._place_k = self._k
        self._place_hist.append(
            ((pose if self._odom is None else self._odom).copy(), ranges.copy())
        )
        self._place_wait -= 1
        if self._place_wait > 0 or len(self._place_hist) < self._place_hist.maxlen:
            return None
        ranges_k = np.array([h[1] for h in self._place_hist])
        self._fix_echoes = int(np.isfinite(ranges_k).sum())
        return np.array([h[0] for h in self._place_hist]), ranges_k

    def _lost_fixes(self) -> bool:
        """Whether a lost estimate is to be located wherever the scene has faces."""
        return (
            self._lost
            and self._scene_faces is not None
            and self.cfg.lost_fix_search_m > 0
            and self.cfg.door_approach_fix
            and self._lost_tries < self.cfg.lost_fix_tries * (2 if self.cfg.lost_fix_rings else 1)
        )

    def _lost_fix(self, pose: np.ndarray, frames: np.ndarray, ranges: np.ndarray):
        """A place fix for a lost estimate: the readings against the scene's faces within
        ``door_model_radius_m`` of the search's centre, searched within ``lost_fix_search_m``
        and ``lost_fix_search_deg`` (a lost filter's covariance says nothing of its error);
        the centre is the estimate, or with ``lost_fix_rings`` the estimate and the points
        around it in turn (``_lost_centres``), the next that has faces in reach; the next try
        a window later."""
        cfg = self.cfg
        self._place_wait = self._place_hist.maxlen
        if len(self._lost_centres) > 1 and np.isfinite(ranges).sum() < LOST_FIX_MIN_ECHOES:
            # Refused anyway: with rings no try, and the ring waits for a window that can tell
            # (in the open room an estimate that had taken a right fix went on round the rings,
            # windows of few echoes, and took a wrong one 2.9 m off: nominal tour seed 38).
            return None
        for _ in range(len(self._lost_centres)):
            centre = pose.copy()
            centre[:2] += self._lost_centres[self._lost_centre]
            self._lost_centre = (self._lost_centre + 1) % len(self._lost_centres)
            faces = geo.transform_faces(geo.inverse(centre), self._scene_faces)
            model = DoorModel.around(
                faces, np.zeros(2), cfg.door_model_radius_m, self.sonar, self._mounts
            )
            if model is not None:
                break
        else:
            return None
        half_m = cfg.lost_fix_search_m
        half = (half_m, half_m, math.radians(cfg.lost_fix_search_deg))
        self._lost_tries += 1
        # The wide search's coarse grid misses the true pose's narrow basin (a reading jumps
        # as a face leaves its cone): its 8 best local minima are refined. On 382 windows of
        # lost runs every 6th reading for the coarse grid did as well as every 3rd, in half
        # the time (0.27 s a fix at 25 deg); windows of fewer than 40 echoes (of 120 more
        # windows, 16 had 20-39: 9 wrong fixes, 3 right, 4 refused) are not tried. A fix is
        # refused when a minimum 8 cm or more away costs within 20 % of the best (on 622
        # windows at 35 deg: 196 right, 3 wrong; within 5 %: 198 right, 6 wrong). Within 5 %,
        # two wrong ones 9-10 cm / 9-11 deg off agreed on EKF-driven seed 12 and re-localised
        # it beside the right door's leaf, which it then pushed into.
        fix = pose_fix(
            model, centre, frames, ranges, centre, half, 1.5, PLACE_FIX_SIGMA,
            minima=8, stride=6, min_echoes=LOST_FIX_MIN_ECHOES, ambiguity=0.2,
        )  # fmt: skip
        if fix is not None:
            self._lost_centre = 0  # the next around the estimate, which takes it (adopt)
        return fix

    def _door_model(self, door: Doorway, door_pose: np.ndarray) -> DoorModel | None:
        """The approach fix's model of ``door`` seen from the side ``door_pose`` (the door
        frame: origin at the opening's centre, x through it) faces."""
        if self.sonar is None or not self.cfg.door_approach_fix:
            return None
        width = float(np.linalg.norm(door.opening[1] - door.opening[0]))
        to_door = geo.inverse(door_pose)
        leaves = tuple(geo.transform_points(to_door, poly) for poly in door.leaves)
        faces = None
        if self.cfg.door_model == "scene" and door.faces is not None:
            faces = geo.transform_faces(to_door, door.faces)
        return DoorModel(width, door.depth, self.sonar, self._mounts, leaves=leaves, faces=faces)

    def set_known_walls(self, walls: np.ndarray) -> None:
        """Wall segments (K, 2, 2) in the navigator's frame that the localiser can see when in
        range; the DWA's plans keep them in view (coastal navigation)."""
        if self.dwa is not None:
            self.dwa.set_known_walls(walls)

    def memory_points(self, t: float) -> np.ndarray:
        """The remembered obstacle cells' centres (N, 2) in the frame of the current pose."""
        occ = self.memory.occupied(t)
        rows, cols = np.nonzero(occ)
        return self._to_pose(
            self.memory.origin + (np.column_stack([cols, rows]) + 0.5) * self.memory.cell
        )

    def _to_pose(self, pts: np.ndarray) -> np.ndarray:
        return pts if self._mem_to_pose is None else geo.transform_points(self._mem_to_pose, pts)

    def _turn_room(self, pose: np.ndarray, t: float) -> tuple[float, float]:
        """How far [deg] the body can turn in place clockwise and counter-clockwise among the
        remembered echoes (``turn_contact_deg``). Echoes inside the body as it stands are arc
        smear and left out, as the window leaves them out: kept, they block both turns at
        the first step, and the escape then turns blind (tour seed 34 with the rotation shim
        touched the partition so)."""
        fp, ax = self.robot.footprint_m, self.robot.axle_offset_m
        near = self._to_pose(self.memory.points_near(self._mem_pose[:2], 0.6, t))
        near = outside_footprint(pose, near, 0.5 * fp[0], 0.5 * fp[1])
        pts = geo.transform_points(geo.inverse(pose), near)
        return turn_contact_deg(pts, fp, ax, -1), turn_contact_deg(pts, fp, ax, 1)

    def _reset_progress(self, t: float) -> None:
        self._best_progress, self._progress_t = math.inf, t
        self._track.clear()

    def _dancing(self, pose: np.ndarray, t: float, goal_distance: float) -> bool:
        """Whether the robot stayed within ``stuck_radius_m`` of its position for the last
        ``stuck_s``, more than ``stuck_far_m`` from the goal."""
        track, cfg = self._track, self.cfg
        track.append(t, float(pose[0]), float(pose[1]))
        if cfg.stuck_radius_m <= 0 or goal_distance <= cfg.stuck_far_m:
            return False
        rows = track.rows
        if t - rows[track.start, 0] < cfg.stuck_s:
            return False
        while t - rows[track.start + 1, 0] >= cfg.stuck_s:
            track.start += 1
        w = rows[track.start : track.end]
        return bool(np.all(np.hypot(w[:, 1] - pose[0], w[:, 2] - pose[1]) < cfg.stuck_radius_m))

    def _check_stuck(
        self, progress: float, ranges, pose, t: float, events, goal_distance: float
    ) -> bool:
        """Watch the progress measure and the robot's spot; start an escape when either stalls
        (``_dancing``). True = step given up."""
        dancing = self._dancing(pose, t, goal_distance)
        needed = min(self.cfg.stuck_progress_m, 0.5 * self._best_progress)
        if progress < self._best_progress - needed and not dancing:
            self._best_progress, self._progress_t = progress, t
            return False
        if t - self._progress_t < self.cfg.stuck_s and not dancing:
            return False
        out = self.outcomes[self.index]
        if out.escapes >= self.cfg.max_escapes:
            self._finish(
                t,
                "failed",
                f"'{self.current.name}' given up: stuck after {out.escapes} escapes",
                events,
                "WARN",
            )
            return True
        out.escapes += 1
        events.append(
            Event(
                t,
                "stuck",
                (f"within {self.cfg.stuck_radius_m:g} m of one spot" if dancing else "no progress")
                + f" for {self.cfg.stuck_s:.0f} s on '{self.current.name}': escape {out.escapes}",
                "WARN",
            )
        )
        self._escape = _Escape(ranges, back=True, free_deg=self._turn_room(pose, t))
        self._stuck_fix = self.cfg.stuck_place_fix
        self._progress_t = t
        self._track.clear()
        return False

    def _command(self, v: float, omega: float, goal_distance: float, mode: str) -> NavCommand:
        return NavCommand(wheel_command(v, omega, self.robot), v, omega, goal_distance, mode)
