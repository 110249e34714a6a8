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
    /world/F0/ekf/pose           the EKF estimate (arrow) and its 2-sigma position ellipse
    /world/F0/ekf/path/cNNN      the estimated path; /world/F0/odometry/path/cNNN dead reckoning
    /world/F0/scan               the scan buffer's points, at each line extraction
    /world/F0/lines              the walls extracted then; /world/F0/line_map the line map
    /world/F0/grid/image         the occupancy grid (PNG, under everything else; unknown cells
                                 transparent), every ``grid.log_every_steps`` and at the end
    /world/F0/graph/nodes        pose-graph keyframes and their odometry edges (iSAM2, every
                                 ``graph.log_every_keyframes``; the batch optimum at the end)
    /world/F0/graph/path         the optimised trajectory, at the end
    /metrics/wheel_cmd           commanded wheel speeds [rad/s] (left, right)
    /metrics/goal_distance       distance to the current goal [m]
    /metrics/position_error      |EKF - truth| [m] and the 2-sigma bound (sqrt of 4 x trace)
    /metrics/nis                 normalised innovation squared of each line update
    /metrics/echo_nis            ... of the single echoes fused, their mean per reading
    /metrics/nees                normalised estimation error squared against the truth
    /log                         events (steps, goals, F0 found, new walls, collisions)
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from sim.compiled import CompiledScene
from sim.robot import RobotSpec

_PATH_CHUNK_POINTS = 200
_COLUMN_FLUSH_STEPS = 200  # per-step data is sent in columns of this many steps
_COL_SOLID = (200, 200, 200)
_COL_SEEN_ONLY = (110, 190, 110)
_COL_UNSEEN = (90, 90, 90)
_COL_DOOR = (60, 200, 60)
_COL_GOAL = (90, 160, 255)
_COL_TRUTH = (255, 90, 70)
_COL_HIT = (255, 170, 0)
_COL_NO_ECHO = (110, 110, 110)
_COL_F0 = (230, 60, 230)
_COL_EKF = (70, 200, 255)
_COL_ODOM = (200, 200, 60)
_COL_LINE = (255, 255, 255)
_COL_MAP = (170, 120, 255)
_COL_GRAPH = (120, 255, 160)
_COL_GRAPH_FINAL = (40, 255, 120)
_COL_GRID_FREE = np.array([40.0, 55.0, 75.0])
_COL_GRID_OCC = np.array([255.0, 245.0, 215.0])


class _PathLog:
    """A growing path logged in chunks: each chunk is re-logged every ``every`` points and
    frozen at ``_PATH_CHUNK_POINTS``, so the file grows linearly with the run. A chunk's rows
    are kept and sent in one ``send_columns`` when it is frozen (and at the end): the same rows
    as one ``log`` each, without the cost of building an archetype per row."""

    def __init__(self, rec, rr, entity: str, colour, every: int):
        self._rec, self._rr, self._entity, self._colour = rec, rr, entity, colour
        self._every = every
        self._pts: list[np.ndarray] = []
        self._chunk = 0
        self._rows: list[tuple[int, float, np.ndarray]] = []  # (step, time, strip) unsent
        self._logged = 0  # points in the last row

    def add(self, xy, k: int, t: float) -> None:
        self._pts.append(np.asarray(xy[:2], dtype=float))
        if len(self._pts) % self._every == 0 or len(self._pts) >= _PATH_CHUNK_POINTS:
            self._row(k, t)
        if len(self._pts) >= _PATH_CHUNK_POINTS:
            self.flush()
            self._chunk += 1
            self._pts = self._pts[-1:]  # keep the path continuous across chunks
            self._logged = 0

    def _row(self, k: int, t: float) -> None:
        if len(self._pts) >= 2:
            self._rows.append((k, t, np.array(self._pts)))
            self._logged = len(self._pts)

    def flush(self, k: int | None = None, t: float | None = None) -> None:
        """Send the chunk's rows; with a time, first add a row for points not yet in one."""
        if k is not None and len(self._pts) != self._logged:
            self._row(k, t)
        if not self._rows:
            return
        # A chunk is sent once, when it is frozen or at the end: its style with it.
        rr, entity = self._rr, f"{self._entity}/c{self._chunk:03d}"
        self._rec.log(
            entity, rr.LineStrips2D.from_fields(colors=self._colour, radii=0.01), static=True
        )
        ks, ts, strips = zip(*self._rows, strict=True)
        self._rec.send_columns(
            entity,
            indexes=_time_columns(rr, ks, ts),
            columns=rr.LineStrips2D.columns(strips=strips),
        )
        self._rows = []


class _StepColumns:
    """The per-step data of one run, kept in memory and sent with ``send_columns`` every
    ``_COLUMN_FLUSH_STEPS`` steps and at the end: the recording holds the same rows as one
    ``log`` per step would give, for a small fraction of the cost."""

    def __init__(self, rec, rr):
        self._rec, self._rr = rec, rr
        self._clear()

    def _clear(self) -> None:
        self.k: list[int] = []
        self.t: list[float] = []
        self.pose: list[np.ndarray] = []
        self.hit: list[np.ndarray] = []  # (S,) bool per step
        self.hits: list[np.ndarray] = []  # (M_k, 2) echo points per step
        self.wheel: list[np.ndarray] = []
        self.goal: list[tuple[int, float, float]] = []  # (step, time, distance), finite only
        self.error: list[tuple[int, float, float, float, float]] = []  # step, t, err, bound, nees
        self.echo: list[tuple[int, float, float]] = []  # (step, time, mean NIS of its echoes)
        self.estimate: list[tuple[np.ndarray, np.ndarray]] = []  # EKF pose and its ellipse

    def add(self, k, t, pose, hit, hits, wheel, goal_distance) -> None:
        self.k.append(k)
        self.t.append(t)
        self.pose.append(np.asarray(pose, dtype=float)[:3])
        self.hit.append(hit)
        self.hits.append(hits)
        self.wheel.append(np.asarray(wheel, dtype=float))
        if math.isfinite(goal_distance):
            self.goal.append((k, t, goal_distance))
        if len(self.k) >= _COLUMN_FLUSH_STEPS:
            self.flush()

    def flush(self) -> None:
        rr, rec = self._rr, self._rec
        if self.k:
            n = len(self.k)
            idx = _time_columns(rr, self.k, self.t)
            pose = np.array(self.pose)
            half = 0.5 * pose[:, 2]
            rec.send_columns(
                "world/F0/truth/robot",
                indexes=idx,
                columns=rr.Transform3D.columns(
                    translation=np.column_stack([pose[:, :2], np.zeros(n)]),
                    quaternion=np.column_stack(
                        [np.zeros(n), np.zeros(n), np.sin(half), np.cos(half)]
                    ),
                ),
            )
            hit = np.array(self.hit)
            colours = np.where(hit.reshape(-1, 1), _COL_HIT, _COL_NO_ECHO).astype(np.uint8)
            rec.send_columns(
                "world/F0/truth/robot/sonar/cones",
                indexes=idx,
                columns=rr.LineStrips2D.columns(colors=colours).partition([hit.shape[1]] * n),
            )
            rec.send_columns(
                "world/F0/truth/robot/sonar/hits",
                indexes=idx,
                columns=rr.Points2D.columns(positions=np.concatenate(self.hits)).partition(
                    [len(h) for h in self.hits]
                ),
            )
            wheel = np.array(self.wheel)
            rec.send_columns(
                "metrics/wheel_cmd",
                indexes=idx,
                columns=rr.Scalars.columns(scalars=wheel.ravel()).partition([wheel.shape[1]] * n),
            )
        for entity, rows in (("metrics/goal_distance", self.goal), ("metrics/echo_nis", self.echo)):
            if rows:
                k, t, value = zip(*rows, strict=True)
                rec.send_columns(
                    entity,
                    indexes=_time_columns(rr, k, t),
                    columns=rr.Scalars.columns(scalars=np.array(value)),
                )
        if self.error:
            k, t, err, bound, nees = (np.array(c) for c in zip(*self.error, strict=True))
            idx = _time_columns(rr, k, t)
            rec.send_columns(
                "metrics/position_error",
                indexes=idx,
                columns=rr.Scalars.columns(scalars=np.column_stack([err, bound]).ravel()).partition(
                    [2] * len(k)
                ),
            )
            rec.send_columns("metrics/nees", indexes=idx, columns=rr.Scalars.columns(scalars=nees))
            pose = np.array([p for p, _ in self.estimate])
            heading = 0.4 * np.column_stack([np.cos(pose[:, 2]), np.sin(pose[:, 2])])
            rec.send_columns(
                "world/F0/ekf/pose",
                indexes=idx,
                columns=rr.Arrows2D.columns(origins=pose[:, :2], vectors=heading),
            )
            rec.send_columns(
                "world/F0/ekf/ellipse",
                indexes=idx,
                columns=rr.LineStrips2D.columns(strips=[e for _, e in self.estimate]),
            )
        self._clear()


def _time_columns(rr, k, t) -> list:
    return [
        rr.TimeColumn("step", sequence=np.asarray(k, dtype=np.int64)),
        rr.TimeColumn("sim_time", duration=np.asarray(t, dtype=float)),
    ]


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

    def estimate(self, pose_f0, cov_f0, true_f0, odom_f0) -> None: ...

    def lines(self, pose_f0, scan_base, lines_base, line_map, nis) -> None: ...

    def echoes(self, nis) -> None: ...

    def grid(self, grid) -> None: ...

    def graph(self, poses: np.ndarray, final: bool = False) -> None: ...

    def trajectory(self, name: str, poses: np.ndarray) -> None: ...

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
        self._file = Path(path)
        self._rec = rr.RecordingStream("advrob_sonar", recording_id=recording_id)
        self._path_every = path_every_steps
        self._paths: dict[str, _PathLog] = {}
        self._k = 0
        self._step_k, self._step_t = 0, 0.0
        self._columns = _StepColumns(self._rec, rr)
        self._map_size = -1
        self._grid_placed = False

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
                    rrb.TimeSeriesView(
                        origin="/metrics/position_error", name="EKF position error [m]"
                    ),
                    rrb.TextLogView(origin="/log", name="events"),
                ),
                column_shares=[3, 2],
            ),
            collapse_panels=True,
        )

    def start(self, scene: CompiledScene, robot: RobotSpec, sonar_range_m: float) -> None:
        rr, rec = self._rr, self._rec
        rec.save(str(self._file), default_blueprint=self._blueprint(scene))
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
        for path, poses, length, radius in (
            ("world/scene/goals", scene.scene.goals_f0, 0.3, 0.02),
            ("world/scene/waypoints", scene.scene.waypoints_f0, 0.15, 0.01),
        ):
            if not poses:
                continue
            gw = np.array([scene.f0_to_world(g.as_array()) for g in poses])
            rec.log(
                path,
                rr.Arrows2D(
                    origins=gw[:, :2],
                    vectors=length * np.column_stack([np.cos(gw[:, 2]), np.sin(gw[:, 2])]),
                    labels=[g.name for g in poses],
                    colors=_COL_GOAL,
                    radii=radius,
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
        # Styles of the entities whose data is sent in columns.
        rec.log(
            "world/F0/truth/robot/sonar/hits",
            rr.Points2D.from_fields(colors=_COL_HIT, radii=0.03),
            static=True,
        )
        rec.log(
            "world/F0/ekf/pose", rr.Arrows2D.from_fields(colors=_COL_EKF, radii=0.02), static=True
        )
        rec.log(
            "world/F0/ekf/ellipse",
            rr.LineStrips2D.from_fields(colors=_COL_EKF, radii=0.008),
            static=True,
        )
        self._sonar_xy = robot.sonar_xy
        self._sonar_dir = np.column_stack([np.cos(robot.sonar_yaw), np.sin(robot.sonar_yaw)])
        rec.log("metrics/wheel_cmd", rr.SeriesLines(names=["left", "right"]), static=True)
        rec.log("metrics/goal_distance", rr.SeriesLines(names=["distance"]), static=True)
        rec.log(
            "metrics/position_error",
            rr.SeriesLines(names=["|EKF - truth|", "2 sigma"]),
            static=True,
        )
        rec.log("metrics/nis", rr.SeriesLines(names=["NIS"]), static=True)
        rec.log("metrics/echo_nis", rr.SeriesLines(names=["echo NIS (mean)"]), static=True)
        rec.log("metrics/nees", rr.SeriesLines(names=["NEES (3 dof)"]), static=True)
        self._extent = scene.f0_extent()

    # ---------------------------------------------------------------------------------------
    def set_time(self, k: int, t: float) -> None:
        """Everything logged from now on belongs to control step ``k`` at ``t`` [s]."""
        self._rec.set_time("step", sequence=k)
        self._rec.set_time("sim_time", duration=t)
        self._step_k, self._step_t = k, t

    def step(self, pose_f0, ranges, wheel_cmd, goal_distance) -> None:
        """The true pose in F0, the sonar ranges (S,) [m] and the wheel request [rad/s]."""
        self._k += 1
        hit = np.isfinite(ranges)
        pts = self._sonar_xy[hit] + ranges[hit, None] * self._sonar_dir[hit]
        self._columns.add(
            self._step_k, self._step_t, pose_f0, hit, pts, wheel_cmd, float(goal_distance)
        )
        self._path("world/F0/truth/path", _COL_TRUTH).add(pose_f0, self._step_k, self._step_t)

    def _path(self, entity: str, colour) -> _PathLog:
        if entity not in self._paths:
            self._paths[entity] = _PathLog(self._rec, self._rr, entity, colour, self._path_every)
        return self._paths[entity]

    def estimate(self, pose_f0, cov_f0, true_f0, odom_f0) -> None:
        """The EKF pose with its 2-sigma ellipse, the error against the truth, dead reckoning."""
        k, t = self._step_k, self._step_t
        self._path("world/F0/ekf/path", _COL_EKF).add(pose_f0, k, t)
        self._path("world/F0/odometry/path", _COL_ODOM).add(odom_f0, k, t)
        if self._k % 5 == 0:
            self._columns.estimate.append(
                (np.asarray(pose_f0[:3], dtype=float), _ellipse(pose_f0[:2], cov_f0[:2, :2], 2.0))
            )
            err = float(np.hypot(*(pose_f0[:2] - true_f0[:2])))
            bound = 2.0 * math.sqrt(max(float(np.trace(cov_f0[:2, :2])), 0.0))
            e = np.asarray(pose_f0, dtype=float) - true_f0
            e[2] = math.remainder(e[2], 2 * math.pi)
            nees = float(e @ np.linalg.solve(cov_f0, e))
            self._columns.error.append((self._step_k, self._step_t, err, bound, nees))

    def echoes(self, nis) -> None:
        """The NIS of the single echoes the EKF fused at this reading (1 dof each)."""
        self._columns.echo.append((self._step_k, self._step_t, float(np.mean(nis))))

    def lines(self, pose_f0, scan_base, lines_base, line_map, nis) -> None:
        """At a line extraction: the buffer points and the walls (in F0 by the estimate), and
        the line map when it has changed."""
        rr, rec = self._rr, self._rec
        c, s = math.cos(pose_f0[2]), math.sin(pose_f0[2])
        R = np.array([[c, -s], [s, c]])
        rec.log(
            "world/F0/scan",
            rr.Points2D(scan_base @ R.T + pose_f0[:2], radii=0.012, colors=_COL_HIT),
        )
        segs = [ln.endpoints() @ R.T + pose_f0[:2] for ln in lines_base]
        rec.log("world/F0/lines", rr.LineStrips2D(segs, colors=_COL_LINE, radii=0.02))
        if len(line_map) != self._map_size:
            self._map_size = len(line_map)
            strips = [_clip_line(m.alpha, m.r, self._extent) for m in line_map]
            rec.log(
                "world/F0/line_map",
                rr.LineStrips2D(
                    [s for s in strips if s is not None],
                    colors=_COL_MAP,
                    radii=0.01,
                    labels=[m.name for m in line_map],
                ),
            )
        for v in nis:
            rec.log("metrics/nis", rr.Scalars(v))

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

    def grid(self, grid) -> None:
        """The occupancy grid as an RGBA PNG, one pixel per cell, placed by a transform."""
        import cv2

        rr, rec = self._rr, self._rec
        if not self._grid_placed:
            self._grid_placed = True
            x0, y0 = grid.origin
            rec.log(
                "world/F0/grid",
                rr.Transform3D(translation=[x0, y0, 0.0], scale=[grid.resolution] * 2 + [1.0]),
                static=True,
            )
        p = grid.probability()[..., None]
        rgb = (1.0 - p) * _COL_GRID_FREE + p * _COL_GRID_OCC
        alpha = np.where(grid.observed(), 255, 0)[..., None]
        rgba = np.concatenate([rgb, alpha], axis=2).astype(np.uint8)
        ok, png = cv2.imencode(".png", rgba[..., [2, 1, 0, 3]])  # opencv wants BGRA
        if ok:
            rec.log(
                "world/F0/grid/image",
                rr.EncodedImage(contents=png.tobytes(), media_type="image/png", draw_order=-10.0),
            )

    def graph(self, poses: np.ndarray, final: bool = False) -> None:
        """Keyframe nodes and the odometry edges between them (F0)."""
        rr, rec = self._rr, self._rec
        colour = _COL_GRAPH_FINAL if final else _COL_GRAPH
        rec.log("world/F0/graph/nodes", rr.Points2D(poses[:, :2], radii=0.025, colors=colour))
        rec.log("world/F0/graph/edges", rr.LineStrips2D([poses[:, :2]], radii=0.006, colors=colour))

    def trajectory(self, name: str, poses: np.ndarray) -> None:
        ok = np.all(np.isfinite(poses), axis=1)
        self._rec.log(
            f"world/F0/{name}/path",
            self._rr.LineStrips2D([poses[ok, :2]], colors=_COL_GRAPH_FINAL, radii=0.012),
        )

    def event(self, text: str, level: str = "INFO") -> None:
        self._rec.log("log", self._rr.TextLog(text, level=level))

    def close(self) -> None:
        self._columns.flush()
        for path in self._paths.values():
            path.flush(self._step_k, self._step_t)
        self._rec.flush()
        self._rec.disconnect()


def _ellipse(centre: np.ndarray, cov: np.ndarray, k_sigma: float, n: int = 32) -> np.ndarray:
    """Closed polyline of the k-sigma ellipse of a 2 x 2 covariance."""
    vals, vecs = np.linalg.eigh(0.5 * (cov + cov.T))
    a = np.linspace(0.0, 2 * math.pi, n + 1)
    unit = np.column_stack([np.cos(a), np.sin(a)]) * (k_sigma * np.sqrt(np.maximum(vals, 0)))
    return centre + unit @ vecs.T


def _clip_line(alpha: float, r: float, extent) -> np.ndarray | None:
    """The part of the line (alpha, r) inside the box ``extent`` [xmin, xmax, ymin, ymax]."""
    n = np.array([math.cos(alpha), math.sin(alpha)])
    d = np.array([-n[1], n[0]])
    foot = r * n
    xmin, xmax, ymin, ymax = extent
    t_lo, t_hi = -1e9, 1e9
    for k, lo, hi in ((0, xmin, xmax), (1, ymin, ymax)):
        if abs(d[k]) < 1e-12:
            if not lo <= foot[k] <= hi:
                return None
            continue
        t0, t1 = sorted(((lo - foot[k]) / d[k], (hi - foot[k]) / d[k]))
        t_lo, t_hi = max(t_lo, t0), min(t_hi, t1)
    if t_lo >= t_hi:
        return None
    return np.array([foot + t_lo * d, foot + t_hi * d])
