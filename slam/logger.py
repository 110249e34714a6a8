"""Run logging: a Rerun recording streamed while the run goes, or a logger that does nothing.

Both classes have the same methods, so the pipeline never asks whether it is logging.

Entity layout of ``run.rrd`` (timelines ``step`` (sequence) and ``sim_time`` (seconds)):

    /world                       the simulator's world frame; static transform y -> -y so that
                                 the 2D view (whose y axis points down) shows north up
    /world/scene/...             static: bodies by kind, open doorways, goals, start
    /world/F0                    static transform F0 -> world; everything below is in F0
    /world/F0/axes               the x0 and y0 axes of F0
    /world/F0/goal               the current goal posture
    /world/F0/truth/robot        the true pose (transform); footprint and sonar cones below it,
                                 cones coloured by hit / no echo, hit points in the base frame
    /world/F0/truth/path/cNNN    the true path, in chunks so the file grows linearly
    /metrics/wheel_cmd           commanded wheel speeds [rad/s] (left, right)
    /metrics/goal_distance       distance to the current goal [m]
    /log                         events (goal reached, timeout, collision)
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from sim.compiled import CompiledScene
from sim.robot import RobotSpec

_PATH_CHUNK_POINTS = 200
_COL_SOLID = (200, 200, 200)
_COL_SEEN_ONLY = (110, 190, 110)
_COL_UNSEEN = (90, 90, 90)
_COL_DOOR = (60, 200, 60)
_COL_GOAL = (90, 160, 255)
_COL_TRUTH = (255, 90, 70)
_COL_HIT = (255, 170, 0)
_COL_NO_ECHO = (110, 110, 110)
_COL_F0 = (230, 60, 230)


class NullLogger:
    """Accepts every call and does nothing."""

    def start(self, scene: CompiledScene, robot: RobotSpec, sonar_range_m: float) -> None: ...

    def set_time(self, k: int, t: float) -> None: ...

    def step(
        self,
        pose_f0: np.ndarray,
        ranges: np.ndarray,
        wheel_cmd: np.ndarray,
        goal_distance: float,
    ) -> None: ...

    def goal(self, name: str, pose_f0: np.ndarray) -> None: ...

    def event(self, text: str, level: str = "INFO") -> None: ...

    def close(self) -> None: ...


def _cone_strips(robot: RobotSpec, range_m: float, n_arc: int = 9) -> list[np.ndarray]:
    """Outline of each sonar cone in the base frame: apex, arc, apex."""
    strips = []
    half = math.radians(15.0)
    for (x, y), yaw in zip(robot.sonar_xy, robot.sonar_yaw, strict=True):
        a = yaw + np.linspace(-half, half, n_arc)
        arc = np.column_stack([x + range_m * np.cos(a), y + range_m * np.sin(a)])
        strips.append(np.vstack([[x, y], arc, [x, y]]))
    return strips


class RerunLogger:
    """Streams a run into an ``.rrd`` file (``rr.save`` at the start, flushed on ``close``)."""

    def __init__(self, path: str | Path, path_every_steps: int = 10, recording_id: str = "run"):
        import rerun as rr

        self._rr = rr
        self._path = Path(path)
        self._rec = rr.RecordingStream("advrob_sonar", recording_id=recording_id)
        self._path_every = path_every_steps
        self._path_pts: list[np.ndarray] = []
        self._chunk = 0

    # ---------------------------------------------------------------------------------------
    def _blueprint(self, scene: CompiledScene):
        import rerun.blueprint as rrb

        xmin, xmax, ymin, ymax = scene.bounds
        return rrb.Blueprint(
            rrb.Horizontal(
                rrb.Spatial2DView(
                    origin="/",
                    contents="/world/**",
                    name="map (north up)",
                    visual_bounds=rrb.VisualBounds2D(x_range=[xmin, xmax], y_range=[-ymax, -ymin]),
                ),
                rrb.Vertical(
                    rrb.TimeSeriesView(origin="/metrics/wheel_cmd", name="wheel speeds [rad/s]"),
                    rrb.TimeSeriesView(origin="/metrics/goal_distance", name="goal distance [m]"),
                    rrb.TextLogView(origin="/log", name="events"),
                ),
                column_shares=[3, 2],
            ),
            collapse_panels=True,
        )

    def start(self, scene: CompiledScene, robot: RobotSpec, sonar_range_m: float) -> None:
        rr, rec = self._rr, self._rec
        rec.save(str(self._path), default_blueprint=self._blueprint(scene))
        rec.log("world", rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
        groups: dict[str, list[np.ndarray]] = {"solid": [], "seen_only": [], "unseen": []}
        for body in scene.bodies:
            kind = (
                "solid"
                if body.blocks_robot and body.sonar_visible
                else "seen_only"
                if (body.sonar_visible or body.blocks_robot)
                else "unseen"
            )
            groups[kind].extend(np.vstack([p, p[:1]]) for p in body.polygons)
        colours = {"solid": _COL_SOLID, "seen_only": _COL_SEEN_ONLY, "unseen": _COL_UNSEEN}
        for kind, strips in groups.items():
            if strips:
                rec.log(
                    f"world/scene/{kind}",
                    rr.LineStrips2D(strips, colors=colours[kind], radii=0.015),
                    static=True,
                )
        doors = [np.asarray(d.opening) for d in scene.scene.doorways if d.state == "open"]
        if doors:
            rec.log(
                "world/scene/doorways",
                rr.LineStrips2D(doors, colors=_COL_DOOR, radii=0.03),
                static=True,
            )
        goals = scene.scene.goals_f0
        if goals:
            gw = np.array([scene.f0_to_world(g.as_array()) for g in goals])
            rec.log(
                "world/scene/goals",
                rr.Arrows2D(
                    origins=gw[:, :2],
                    vectors=0.3 * np.column_stack([np.cos(gw[:, 2]), np.sin(gw[:, 2])]),
                    labels=[g.name for g in goals],
                    colors=_COL_GOAL,
                    radii=0.02,
                ),
                static=True,
            )
        f0 = scene.f0_pose
        rec.log(
            "world/F0",
            rr.Transform3D(
                translation=[f0[0], f0[1], 0.0],
                rotation_axis_angle=rr.RotationAxisAngle(axis=[0, 0, 1], radians=float(f0[2])),
            ),
            static=True,
        )
        rec.log(
            "world/F0/axes",
            rr.Arrows2D(
                origins=[[0, 0], [0, 0]],
                vectors=[[1, 0], [0, 1]],
                labels=["x0", "y0"],
                colors=_COL_F0,
                radii=0.03,
            ),
            static=True,
        )
        foot = robot.footprint_polygon()
        rec.log(
            "world/F0/truth/robot/footprint",
            rr.LineStrips2D(
                [np.vstack([foot, foot[:1]]), [[0, 0], [0.35, 0]]], colors=_COL_TRUTH, radii=0.012
            ),
            static=True,
        )
        rec.log(
            "world/F0/truth/robot/sonar/cones",
            rr.LineStrips2D(_cone_strips(robot, sonar_range_m), radii=0.004),
            static=True,
        )
        self._sonar_xy = robot.sonar_xy
        self._sonar_dir = np.column_stack([np.cos(robot.sonar_yaw), np.sin(robot.sonar_yaw)])
        rec.log("metrics/wheel_cmd", rr.SeriesLines(names=["left", "right"]), static=True)
        rec.log("metrics/goal_distance", rr.SeriesLines(names=["distance"]), static=True)

    # ---------------------------------------------------------------------------------------
    def set_time(self, k: int, t: float) -> None:
        """Everything logged from now on belongs to control step ``k`` at ``t`` [s]."""
        self._rec.set_time("step", sequence=k)
        self._rec.set_time("sim_time", duration=t)

    def step(self, pose_f0, ranges, wheel_cmd, goal_distance) -> None:
        """The true pose in F0, the sonar ranges (S,) [m] and the wheel request [rad/s]."""
        rr, rec = self._rr, self._rec
        rec.log(
            "world/F0/truth/robot",
            rr.Transform3D(
                translation=[pose_f0[0], pose_f0[1], 0.0],
                rotation_axis_angle=rr.RotationAxisAngle(axis=[0, 0, 1], radians=float(pose_f0[2])),
            ),
        )
        hit = np.isfinite(ranges)
        colours = np.where(hit[:, None], _COL_HIT, _COL_NO_ECHO).astype(np.uint8)
        rec.log("world/F0/truth/robot/sonar/cones", rr.LineStrips2D.from_fields(colors=colours))
        pts = self._sonar_xy[hit] + ranges[hit, None] * self._sonar_dir[hit]
        rec.log("world/F0/truth/robot/sonar/hits", rr.Points2D(pts, colors=_COL_HIT, radii=0.03))
        rec.log("metrics/wheel_cmd", rr.Scalars(np.asarray(wheel_cmd, dtype=float)))
        if math.isfinite(goal_distance):
            rec.log("metrics/goal_distance", rr.Scalars(goal_distance))
        self._path_pts.append(np.asarray(pose_f0[:2], dtype=float))
        if len(self._path_pts) % self._path_every == 0 or len(self._path_pts) >= _PATH_CHUNK_POINTS:
            self._flush_path()

    def _flush_path(self) -> None:
        if len(self._path_pts) < 2:
            return
        rr = self._rr
        self._rec.log(
            f"world/F0/truth/path/c{self._chunk:03d}",
            rr.LineStrips2D([np.array(self._path_pts)], colors=_COL_TRUTH, radii=0.01),
        )
        if len(self._path_pts) >= _PATH_CHUNK_POINTS:
            self._chunk += 1
            self._path_pts = self._path_pts[-1:]  # keep the path continuous across chunks

    def goal(self, name: str, pose_f0: np.ndarray) -> None:
        rr = self._rr
        self._rec.log(
            "world/F0/goal",
            rr.Arrows2D(
                origins=[pose_f0[:2]],
                vectors=[0.5 * np.array([math.cos(pose_f0[2]), math.sin(pose_f0[2])])],
                labels=[name],
                colors=_COL_GOAL,
                radii=0.04,
            ),
        )

    def event(self, text: str, level: str = "INFO") -> None:
        self._rec.log("log", self._rr.TextLog(text, level=level))

    def close(self) -> None:
        self._flush_path()
        self._rec.flush()
        self._rec.disconnect()
