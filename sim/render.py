"""Scene rasterisation (ground-truth occupancy) and a top-view PNG rendering, with OpenCV."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from sim import geometry as geo
from sim.compiled import CompiledScene
from sim.robot import RobotSpec

_SHIFT = 4  # OpenCV fixed-point bits for sub-pixel polygon vertices


@dataclass(frozen=True)
class RasterGrid:
    """A boolean grid over the plane: ``data[row, col]`` covers the cell whose lower-left corner
    is ``origin + (col, row) * resolution`` (row 0 is the *lowest* y, as in a ROS map)."""

    data: np.ndarray
    origin: tuple[float, float]
    resolution: float

    @property
    def shape(self) -> tuple[int, int]:
        return self.data.shape

    def cell_centers(self) -> tuple[np.ndarray, np.ndarray]:
        rows, cols = self.data.shape
        x = self.origin[0] + (np.arange(cols) + 0.5) * self.resolution
        y = self.origin[1] + (np.arange(rows) + 0.5) * self.resolution
        return x, y


def _to_fixed(poly: np.ndarray, origin, resolution: float) -> np.ndarray:
    # Pixel (col, row) covers [col, col+1) in OpenCV's coordinates, whose pixel centres sit at
    # integers: shift by half a cell so that a cell centre maps to an integer.
    px = (poly - np.asarray(origin)) / resolution - 0.5
    return np.round(px * (1 << _SHIFT)).astype(np.int32).reshape(-1, 1, 2)


def rasterize(
    scene: CompiledScene,
    resolution: float,
    which: str = "sonar",
    extent: tuple[float, float, float, float] | None = None,
) -> RasterGrid:
    """Occupancy of the scene at sonar height on a grid of ``resolution`` [m].

    ``which``: ``"sonar"`` (what the sonars can see), ``"blocking"`` (what stops the robot) or
    ``"all"``. A cell is occupied if a body covers any part of it (filled polygon plus its
    outline), so thin bodies such as door leaves are never lost. ``extent`` defaults to the
    scene bounds, ``[xmin, xmax, ymin, ymax]`` in the world frame.
    """
    if resolution <= 0 or not math.isfinite(resolution):
        raise ValueError(f"resolution must be a positive number, got {resolution}")
    xmin, xmax, ymin, ymax = extent if extent is not None else scene.bounds
    cols = max(1, math.ceil((xmax - xmin) / resolution - 1e-9))
    rows = max(1, math.ceil((ymax - ymin) / resolution - 1e-9))
    img = np.zeros((rows, cols), dtype=np.uint8)
    pick = {
        "sonar": lambda b: b.sonar_visible,
        "blocking": lambda b: b.blocks_robot,
        "all": lambda b: b.sonar_visible or b.blocks_robot,
    }[which]
    polys = [
        _to_fixed(p, (xmin, ymin), resolution) for b in scene.bodies if pick(b) for p in b.polygons
    ]
    for p in polys:  # one call each: fillPoly applies the even-odd rule across its polygons
        cv2.fillPoly(img, [p], 1, lineType=cv2.LINE_8, shift=_SHIFT)
    if polys:
        cv2.polylines(img, polys, True, 1, thickness=1, lineType=cv2.LINE_8, shift=_SHIFT)
    return RasterGrid(img.astype(bool), (xmin, ymin), resolution)


# --------------------------------------------------------------------------------------------
# Top-view rendering
# --------------------------------------------------------------------------------------------

_BG = (255, 255, 255)
_GRID = (235, 235, 235)
_SOLID = (60, 60, 60)  # blocks the robot and is seen by the sonars
_SEEN_ONLY = (120, 190, 120)  # seen by the sonars, the robot can pass (foliage)
_UNSEEN = (170, 170, 170)  # out of the sonar plane (table tops): outline only
_DOOR = (0, 160, 0)
_START = (30, 30, 210)
_GOAL = (190, 110, 0)
_F0 = (200, 0, 200)


class _Canvas:
    """World coordinates to image pixels, north up."""

    def __init__(self, bounds, px_per_m: float, margin_px: int = 20):
        self.xmin, self.xmax, self.ymin, self.ymax = bounds
        self.s = px_per_m
        self.m = margin_px
        w = math.ceil((self.xmax - self.xmin) * px_per_m) + 2 * margin_px
        h = math.ceil((self.ymax - self.ymin) * px_per_m) + 2 * margin_px
        self.img = np.full((h, w, 3), _BG, dtype=np.uint8)

    def px(self, pts) -> np.ndarray:
        pts = np.atleast_2d(np.asarray(pts, dtype=float))
        u = (pts[:, 0] - self.xmin) * self.s + self.m
        v = (self.ymax - pts[:, 1]) * self.s + self.m
        return np.round(np.column_stack([u, v]) * (1 << _SHIFT)).astype(np.int32)

    def pt(self, p) -> tuple[int, int]:
        q = self.px(p)[0] >> _SHIFT
        return int(q[0]), int(q[1])


def _draw_pose(cv: _Canvas, pose, color, label: str, radius_m: float = 0.2) -> None:
    c = cv.pt(pose[:2])
    r = max(3, int(radius_m * cv.s))
    tip = cv.pt(pose[:2] + 1.6 * radius_m * np.array([math.cos(pose[2]), math.sin(pose[2])]))
    cv2.circle(cv.img, c, r, color, 2, cv2.LINE_AA)
    cv2.line(cv.img, c, tip, color, 2, cv2.LINE_AA)
    if label:
        cv2.putText(
            cv.img,
            label,
            (c[0] + r + 3, c[1] + 4),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.4,
            color,
            1,
            cv2.LINE_AA,
        )


def render_scene(
    scene: CompiledScene,
    px_per_m: float = 50.0,
    robot: RobotSpec | None = None,
    robot_pose: np.ndarray | None = None,
    path: np.ndarray | None = None,
) -> np.ndarray:
    """A top view (BGR image, north up): bodies by kind, open doorways, goals, start, F0."""
    cv = _Canvas(scene.bounds, px_per_m)
    # 1 m grid for scale.
    for x in range(math.ceil(cv.xmin), math.floor(cv.xmax) + 1):
        cv2.line(cv.img, cv.pt((x, cv.ymin)), cv.pt((x, cv.ymax)), _GRID, 1)
    for y in range(math.ceil(cv.ymin), math.floor(cv.ymax) + 1):
        cv2.line(cv.img, cv.pt((cv.xmin, y)), cv.pt((cv.xmax, y)), _GRID, 1)
    for body in scene.bodies:
        polys = [cv.px(p).reshape(-1, 1, 2) for p in body.polygons]
        if body.blocks_robot and body.sonar_visible:
            for p in polys:
                cv2.fillPoly(cv.img, [p], _SOLID, cv2.LINE_AA, shift=_SHIFT)
        elif body.sonar_visible or body.blocks_robot:
            cv2.polylines(cv.img, polys, True, _SEEN_ONLY, 2, cv2.LINE_AA, shift=_SHIFT)
        else:
            cv2.polylines(cv.img, polys, True, _UNSEEN, 1, cv2.LINE_AA, shift=_SHIFT)
    for door in scene.scene.doorways:
        if door.state == "open":
            cv2.line(cv.img, cv.pt(door.opening[0]), cv.pt(door.opening[1]), _DOOR, 3, cv2.LINE_AA)
    for g in scene.scene.goals_f0:
        _draw_pose(cv, scene.f0_to_world(g.as_array()), _GOAL, g.name)
    for w in scene.scene.waypoints_f0:  # smaller, unlabelled: a route, not a goal
        _draw_pose(cv, scene.f0_to_world(w.as_array()), _GOAL, "", radius_m=0.1)
    _draw_pose(cv, scene.start_pose, _START, "start")
    # F0 axes, 1 m long.
    f0 = scene.f0_pose
    o = f0[:2]
    for k, name in ((0, "x0"), (1, "y0")):
        ang = f0[2] + k * math.pi / 2
        end = o + np.array([math.cos(ang), math.sin(ang)])
        cv2.arrowedLine(cv.img, cv.pt(o), cv.pt(end), _F0, 2, cv2.LINE_AA, tipLength=0.15)
        cv2.putText(cv.img, name, cv.pt(end), cv2.FONT_HERSHEY_SIMPLEX, 0.4, _F0, 1, cv2.LINE_AA)
    if path is not None and len(path) > 1:
        cv2.polylines(
            cv.img,
            [cv.px(path[:, :2]).reshape(-1, 1, 2)],
            False,
            _START,
            1,
            cv2.LINE_AA,
            shift=_SHIFT,
        )
    if robot is not None and robot_pose is not None:
        foot = geo.transform_points(robot_pose, robot.footprint_polygon())
        cv2.polylines(
            cv.img, [cv.px(foot).reshape(-1, 1, 2)], True, _START, 2, cv2.LINE_AA, shift=_SHIFT
        )
    return cv.img


def save_png(img: np.ndarray, path: str | Path) -> None:
    """Write an image (BGR or grey) to a PNG file; raises OSError if it cannot be written."""
    if not cv2.imwrite(str(path), img):
        raise OSError(f"{path}: cannot write the image")
