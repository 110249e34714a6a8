"""A scene compiled once into numpy arrays: surface segments, normals, flags, a broad phase.

Sonar and collision queries run every step, so everything they need is built here once per
scene: the segments that bound the union of the sonar-visible bodies (edges hidden inside
another body are removed, so a cone never sees a face buried in a wall) and, separately, the
segments of the bodies that block the robot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sim import geometry as geo
from sim.robot import RobotSpec
from sim.scene import Scene, SceneError

_EPS_OFFSET = 1e-6  # m: how far outside an edge we test whether another body covers it


@dataclass(frozen=True)
class Segments:
    """Surface segments (N): start ``a`` and end ``b`` (N, 2) [m], unit outward normals ``n``
    (N, 2), and the index of the body each belongs to (N,)."""

    a: np.ndarray
    b: np.ndarray
    n: np.ndarray
    owner: np.ndarray

    def __len__(self) -> int:
        return len(self.a)


def _exposed_segments(polys: list[np.ndarray], owners: list[int]) -> Segments:
    """Edges of the union of the polygons: each edge minus the parts covered by another polygon."""
    a_out, b_out, n_out, o_out = [], [], [], []
    boxes = np.array([[p[:, 0].min(), p[:, 0].max(), p[:, 1].min(), p[:, 1].max()] for p in polys])
    for i, poly in enumerate(polys):
        starts, ends = geo.polygon_edges(poly)
        for p0, p1 in zip(starts, ends, strict=True):
            d = p1 - p0
            length = math.hypot(d[0], d[1])
            normal = np.array([d[1], -d[0]]) / length  # outward for counter-clockwise polygons
            q0, q1 = p0 + _EPS_OFFSET * normal, p1 + _EPS_OFFSET * normal
            lo, hi = np.minimum(q0, q1), np.maximum(q0, q1)
            near = np.nonzero(
                (boxes[:, 0] <= hi[0])
                & (boxes[:, 1] >= lo[0])
                & (boxes[:, 2] <= hi[1])
                & (boxes[:, 3] >= lo[1])
            )[0]
            keep = [(0.0, 1.0)]
            for j in near:
                if j == i:
                    continue
                for cut in geo.segment_intervals_inside(q0, q1, polys[j]):
                    keep = geo.subtract_intervals(keep, cut)
                if not keep:
                    break
            for t0, t1 in keep:
                if (t1 - t0) * length < 1e-6:
                    continue
                a_out.append(p0 + t0 * d)
                b_out.append(p0 + t1 * d)
                n_out.append(normal)
                o_out.append(owners[i])
    if not a_out:
        empty = np.zeros((0, 2))
        return Segments(empty, empty, empty, np.zeros(0, dtype=int))
    return Segments(np.array(a_out), np.array(b_out), np.array(n_out), np.array(o_out, dtype=int))


def _point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances (P, N) from points p (P, 2) to segments a-b (N, 2)."""
    d = b - a
    len2 = np.maximum(np.sum(d * d, axis=1), 1e-300)
    rel = p[:, None, :] - a[None, :, :]
    t = np.clip(np.sum(rel * d[None], axis=2) / len2[None], 0.0, 1.0)
    foot = a[None] + t[..., None] * d[None]
    return np.hypot(p[:, None, 0] - foot[..., 0], p[:, None, 1] - foot[..., 1])


@dataclass(frozen=True)
class SegmentGrid:
    """Uniform-grid broad phase: per cell, the segments within ``radius`` of any point in it."""

    origin: np.ndarray
    cell: float
    shape: tuple[int, int]
    cells: tuple[np.ndarray, ...]
    n_segments: int

    @classmethod
    def build(cls, seg: Segments, bounds, radius: float, cell: float = 0.25) -> SegmentGrid:
        xmin, xmax, ymin, ymax = bounds
        nx = max(1, math.ceil((xmax - xmin) / cell))
        ny = max(1, math.ceil((ymax - ymin) / cell))
        cx = xmin + (np.arange(nx) + 0.5) * cell
        cy = ymin + (np.arange(ny) + 0.5) * cell
        centres = np.column_stack([np.repeat(cx, ny), np.tile(cy, nx)])  # row-major in (ix, iy)
        reach = radius + cell * math.sqrt(0.5)
        cells = []
        for chunk in np.array_split(np.arange(len(centres)), max(1, len(centres) // 512)):
            if len(seg) == 0:
                cells.extend(np.zeros(0, dtype=np.intp) for _ in chunk)
                continue
            near = _point_segment_distance(centres[chunk], seg.a, seg.b) <= reach
            cells.extend(np.nonzero(row)[0].astype(np.intp) for row in near)
        return cls(np.array([xmin, ymin]), cell, (nx, ny), tuple(cells), len(seg))

    def cell_index(self, x: float, y: float) -> int | None:
        """Index of the cell holding (x, y); None outside the grid (then every segment counts)."""
        ix = int((x - self.origin[0]) // self.cell)
        iy = int((y - self.origin[1]) // self.cell)
        if 0 <= ix < self.shape[0] and 0 <= iy < self.shape[1]:
            return ix * self.shape[1] + iy
        return None


@dataclass(frozen=True)
class Body:
    name: str
    polygons: tuple[np.ndarray, ...]
    sonar_visible: bool
    blocks_robot: bool


@dataclass(frozen=True)
class CompiledScene:
    """Arrays derived from a Scene, in the world frame."""

    scene: Scene
    source: str
    bodies: tuple[Body, ...]
    sonar: Segments
    blocking: Segments
    f0_pose: np.ndarray = field(repr=False)  # pose of F0 in the world frame
    start_pose: np.ndarray = field(repr=False)  # world frame
    # The broad phases built so far, by (kind, radius): built once per scene, not per run.
    _grids: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    @property
    def name(self) -> str:
        return self.scene.name

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        return self.scene.bounds

    def segment_grid(self, kind: str, radius: float) -> SegmentGrid:
        """The broad phase of the ``kind`` ("sonar" or "blocking") segments within
        ``radius``, built on first use and kept."""
        key = (kind, float(radius))
        if key not in self._grids:
            seg = {"sonar": self.sonar, "blocking": self.blocking}[kind]
            self._grids[key] = SegmentGrid.build(seg, self.bounds, radius)
        return self._grids[key]

    def f0_to_world(self, pose_f0: np.ndarray) -> np.ndarray:
        """Pose(s) given in F0 expressed in the world frame."""
        return geo.transform_poses(self.f0_pose, pose_f0).reshape(np.shape(pose_f0))

    def world_to_f0(self, pose_world: np.ndarray) -> np.ndarray:
        """Pose(s) given in the world frame expressed in F0."""
        return geo.transform_poses(geo.inverse(self.f0_pose), pose_world).reshape(
            np.shape(pose_world)
        )

    def faces_near(self, centre: np.ndarray, radius: float, frame: np.ndarray) -> np.ndarray:
        """The sonar-visible faces (K, 3, 2: ends a, b and the outward normal) that come
        within ``radius`` of ``centre`` (world frame), expressed in the frame whose pose in the
        world is ``frame``."""
        seg = self.sonar
        near = geo.segments_near(seg.a, seg.b, centre, radius)
        faces = np.stack([seg.a[near], seg.b[near], seg.n[near]], axis=1)
        return geo.transform_faces(geo.inverse(np.asarray(frame, dtype=float)), faces)

    def f0_extent(self) -> tuple[float, float, float, float]:
        """Bounding box ``[xmin, xmax, ymin, ymax]`` in F0 of the scene's bounds."""
        xmin, xmax, ymin, ymax = self.bounds
        f0 = self.world_to_f0(np.array([[x, y, 0.0] for x in (xmin, xmax) for y in (ymin, ymax)]))
        return (f0[:, 0].min(), f0[:, 0].max(), f0[:, 1].min(), f0[:, 1].max())

    def goal_world(self, name: str) -> np.ndarray:
        return self.f0_to_world(self.scene.goal(name).as_array())

    def blocking_polygons(self) -> list[tuple[str, np.ndarray]]:
        return [(b.name, p) for b in self.bodies if b.blocks_robot for p in b.polygons]

    def footprint_contacts(
        self,
        pose: np.ndarray,
        robot: RobotSpec,
        candidates: np.ndarray | None = None,
        inside_check: bool = True,
    ) -> list[str]:
        """Names of the blocking bodies that the robot's footprint touches at a world pose.

        ``candidates``: indices of the blocking segments to test (a broad phase; default all).
        ``inside_check`` also catches a footprint lying wholly inside a body, which crosses no
        edge; a robot that moves continuously from a free pose cannot get there, so the
        simulator skips it.
        """
        seg = self.blocking
        a, b, owner = (
            (seg.a, seg.b, seg.owner)
            if candidates is None
            else (seg.a[candidates], seg.b[candidates], seg.owner[candidates])
        )
        names: set[str] = set()
        if len(a):
            inv = geo.inverse(pose)
            hx, hy = 0.5 * robot.footprint_m[0], 0.5 * robot.footprint_m[1]
            hit = geo.segments_hit_box(
                geo.transform_points(inv, a), geo.transform_points(inv, b), (-hx, hx), hy
            )
            names = {self.bodies[o].name for o in owner[hit]}
        if inside_check:
            for name, poly in self.blocking_polygons():
                if geo.points_in_polygon(pose[None, :2], poly)[0]:
                    names.add(name)
        return sorted(names)


def compile_scene(scene: Scene, robot: RobotSpec, source: str = "<scene>") -> CompiledScene:
    """Build the per-scene arrays and check that the start and goals are free for ``robot``."""
    bodies = tuple(
        Body(name, tuple(polys), vis, blocks) for name, polys, vis, blocks in scene.bodies()
    )
    polys_s, own_s, polys_b, own_b = [], [], [], []
    for i, body in enumerate(bodies):
        for p in body.polygons:
            if body.sonar_visible:
                polys_s.append(p)
                own_s.append(i)
            if body.blocks_robot:
                polys_b.append(p)
                own_b.append(i)
    compiled = CompiledScene(
        scene=scene,
        source=source,
        bodies=bodies,
        sonar=_exposed_segments(polys_s, own_s),
        blocking=_exposed_segments(polys_b, own_b),
        f0_pose=scene.f0_world.pose_world,
        start_pose=scene.start_world.as_array(),
    )
    _check_free(compiled, robot, source)
    return compiled


def _inside_bounds(scene: Scene, xy) -> bool:
    xmin, xmax, ymin, ymax = scene.bounds
    return xmin <= xy[0] <= xmax and ymin <= xy[1] <= ymax


def _check_free(c: CompiledScene, robot: RobotSpec, source: str) -> None:
    checks = [("start_world", c.start_pose)]
    checks += [
        (f"{group}[{i}] '{g.name}'", c.f0_to_world(g.as_array()))
        for group, poses in (("goals_f0", c.scene.goals_f0), ("waypoints_f0", c.scene.waypoints_f0))
        for i, g in enumerate(poses)
    ]
    for what, pose in checks:
        if not _inside_bounds(c.scene, pose):
            raise SceneError(f"{source}: {what}: pose {_fmt(pose)} lies outside the scene bounds")
        hits = c.footprint_contacts(pose, robot)
        if hits:
            raise SceneError(
                f"{source}: {what}: the robot footprint at {_fmt(pose)} (world) overlaps "
                f"{', '.join(repr(h) for h in hits)}"
            )


def _fmt(pose: np.ndarray) -> str:
    return f"({pose[0]:.3f}, {pose[1]:.3f}, {math.degrees(pose[2]):.1f} deg)"
