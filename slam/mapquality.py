"""Map quality against the scene rasterised at sonar height.

The reference is the scene file itself: the faces a sonar can see (``CompiledScene.sonar``)
rasterised into the grid's cells are the occupied cells; the cells inside the rooms and not
inside any body are the free ones. Over the observed area (cells the run updated, with a
tolerance of ``tol_cells``):

* precision: occupied map cells within ``tol_cells`` of an occupied reference cell;
* recall: observed reference cells within ``tol_cells`` of an occupied map cell;
* chamfer: mean (and 95th percentile) distance from each occupied map cell to the nearest
  reference cell and from each observed reference cell to the nearest map cell, averaged;
* coverage: the fraction of the reference free area that was observed;
* cross-entropy of p(occupied) over the observed cells that the reference classifies.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import cv2
import numpy as np

from sim import geometry as geo
from sim.compiled import CompiledScene
from slam.grid import OccupancyGrid


@dataclass(frozen=True)
class Reference:
    occupied: np.ndarray  # bool (H, W)
    free: np.ndarray  # bool (H, W)


@dataclass(frozen=True)
class MapQuality:
    precision: float
    recall: float
    f1: float
    chamfer_m: float
    chamfer_p95_m: float
    coverage: float
    cross_entropy: float
    occupied_cells: int
    reference_cells_observed: int

    def as_dict(self) -> dict:
        return {k: round(v, 4) if isinstance(v, float) else v for k, v in asdict(self).items()}


def _to_pixels(grid: OccupancyGrid, xy: np.ndarray) -> np.ndarray:
    """F0 points as (col, row) pixel coordinates, pixel centres at integers."""
    return (np.asarray(xy, dtype=float) - grid.origin) / grid.resolution - 0.5


def _fill(mask: np.ndarray, grid: OccupancyGrid, polys: list[np.ndarray], value: int) -> None:
    shift = 8
    pts = [np.rint(_to_pixels(grid, p) * (1 << shift)).astype(np.int32) for p in polys]
    if pts:
        cv2.fillPoly(mask, pts, value, lineType=cv2.LINE_8, shift=shift)


def reference(scene: CompiledScene, grid: OccupancyGrid) -> Reference:
    """The scene's sonar-visible faces and its free floor, as cells of ``grid`` (F0)."""
    to_f0 = geo.inverse(scene.f0_pose)
    seg_a = geo.transform_points(to_f0, scene.sonar.a)
    seg_b = geo.transform_points(to_f0, scene.sonar.b)
    # Sample every face at a quarter cell and mark the cells the samples fall in.
    step = 0.25 * grid.resolution
    n = np.maximum(np.ceil(np.hypot(*(seg_b - seg_a).T) / step).astype(int), 1) + 1
    t = np.concatenate([np.linspace(0.0, 1.0, k) for k in n])
    a = np.repeat(seg_a, n, axis=0)
    b = np.repeat(seg_b, n, axis=0)
    rc = grid.cell_of(a + t[:, None] * (b - a))
    ok = (rc[:, 0] >= 0) & (rc[:, 0] < grid.height) & (rc[:, 1] >= 0) & (rc[:, 1] < grid.width)
    occupied = np.zeros((grid.height, grid.width), dtype=bool)
    occupied[rc[ok, 0], rc[ok, 1]] = True
    free = np.zeros((grid.height, grid.width), dtype=np.uint8)
    rooms = []
    for room in scene.scene.rooms:
        x0, x1, y0, y1 = room.rect
        rooms.append(geo.transform_points(to_f0, geo.rect_polygon(x0, x1, y0, y1)))
    _fill(free, grid, rooms, 1)
    bodies = [
        geo.transform_points(to_f0, p)
        for b in scene.bodies
        for p in b.polygons
        if b.blocks_robot or b.sonar_visible
    ]
    _fill(free, grid, bodies, 0)
    return Reference(occupied, free.astype(bool) & ~occupied)


def _distance_to(mask: np.ndarray) -> np.ndarray:
    """Distance in cells from every cell to the nearest True cell of ``mask``."""
    if not mask.any():
        return np.full(mask.shape, np.inf, dtype=np.float32)
    return cv2.distanceTransform((~mask).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)


def map_quality(grid: OccupancyGrid, ref: Reference, tol_cells: int = 1) -> MapQuality:
    res = grid.resolution
    observed = grid.observed()
    occ = grid.occupied()
    kernel = np.ones((2 * tol_cells + 1, 2 * tol_cells + 1), np.uint8)
    seen = cv2.dilate(observed.astype(np.uint8), kernel).astype(bool)
    ref_seen = ref.occupied & seen
    d_ref = _distance_to(ref.occupied)
    d_map = _distance_to(occ)
    tol = tol_cells * math.sqrt(2) + 1e-6  # the square neighbourhood, diagonals included
    n_occ, n_ref = int(occ.sum()), int(ref_seen.sum())
    precision = float(np.mean(d_ref[occ] <= tol)) if n_occ else math.nan
    recall = float(np.mean(d_map[ref_seen] <= tol)) if n_ref else math.nan
    f1 = (
        2 * precision * recall / (precision + recall)
        if n_occ and n_ref and precision + recall > 0
        else math.nan
    )
    both = np.concatenate([d_ref[occ], d_map[ref_seen]]) * res if n_occ and n_ref else None
    chamfer = (
        0.5 * (float(np.mean(d_ref[occ])) + float(np.mean(d_map[ref_seen]))) * res
        if both is not None
        else math.nan
    )
    p95 = float(np.percentile(both, 95)) if both is not None else math.nan
    n_free = int(ref.free.sum())
    coverage = float((observed & ref.free).sum() / n_free) if n_free else math.nan
    label = np.where(ref.occupied, 1.0, np.where(ref.free, 0.0, np.nan))
    use = observed & np.isfinite(label)
    p = np.clip(grid.probability()[use], 1e-6, 1 - 1e-6)
    y = label[use]
    bce = float(-np.mean(y * np.log(p) + (1 - y) * np.log(1 - p))) if use.any() else math.nan
    return MapQuality(precision, recall, f1, chamfer, p95, coverage, bce, n_occ, n_ref)
