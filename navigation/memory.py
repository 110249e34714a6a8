"""Short-term memory of sonar echoes, registered by the pose estimate.

The ring is sparse (16 cones) and reaches only 1 m, so what the robot saw a few seconds ago
matters for avoidance. Each echo says "something lies on this arc" (the whole +/-15 deg cone at
the measured range); the arc is sampled at a few bearings and the cells it touches are stamped
with the time. Obstacles are the cells stamped within the last ``horizon_s`` (with
``min_hits`` 2, by two readings less than ``confirm_s`` apart: a false echo is no obstacle).
Nothing is ever cleared by a missing echo, because a smooth surface seen at more than 45 deg
incidence gives no echo although it is there. Within one reading, though, the part of an arc
that a neighbouring sonar sees through is not stamped (``trim_cone_deg``): a wall echoes in
the part of a cone nearest its normal, so the part a silent neighbour covers is the far side
of the arc, and the arcs' ends smeared edges into the robot's way.

The grid lives in the frame of the poses it is given (the room frame F0 for the pipeline).
"""

from __future__ import annotations

import math

import numba
import numpy as np


class EchoMemory:
    """Time-stamped echo cells on a fixed grid covering ``extent`` [xmin, xmax, ymin, ymax]."""

    def __init__(
        self,
        extent: tuple[float, float, float, float],
        sonar_xy: np.ndarray,
        sonar_yaw: np.ndarray,
        cell_m: float = 0.05,
        horizon_s: float = 30.0,
        arc_half_angle_deg: float = 12.0,
        arc_samples: int = 5,
        min_hits: int = 1,
        confirm_s: float = 0.5,
        trim_cone_deg: float = 0.0,
        trim_range_m: float = 1.0,
        trim_margin_m: float = 0.05,
    ):
        """``trim_cone_deg`` > 0: an arc sample inside another sonar's cone (this half-angle)
        that the other sonar sees through (no echo within ``trim_range_m``, or one more than
        ``trim_margin_m`` beyond the sample) is not stamped, unless that leaves no sample."""
        xmin, xmax, ymin, ymax = extent
        self.origin = np.array([xmin, ymin], dtype=float)
        self.cell = cell_m
        self.shape = (math.ceil((ymax - ymin) / cell_m) + 1, math.ceil((xmax - xmin) / cell_m) + 1)
        self.stamp = np.full(self.shape, -np.inf)  # [row = y, col = x], last echo time [s]
        # With min_hits 2: when a second reading echoed from the cell within confirm_s.
        self.confirmed = np.full(self.shape, -np.inf)
        if min_hits not in (1, 2):
            raise ValueError(f"min_hits must be 1 or 2, got {min_hits}")
        self.min_hits, self.confirm_s = min_hits, confirm_s
        self.horizon_s = horizon_s
        self._sonar_xy = np.asarray(sonar_xy, dtype=float)
        self._sonar_yaw = np.asarray(sonar_yaw, dtype=float)
        half = math.radians(arc_half_angle_deg)
        self._arc = np.linspace(-half, half, arc_samples) if arc_samples > 1 else np.zeros(1)
        self._trim = (math.radians(trim_cone_deg), trim_range_m, trim_margin_m)

    def add(self, pose: np.ndarray, ranges: np.ndarray, t: float) -> None:
        """Stamp the cells under the echo arcs of one reading taken at ``pose`` at time ``t``."""
        _stamp(
            self.stamp,
            self.confirmed,
            np.asarray(pose, dtype=float),
            np.asarray(ranges, dtype=float),
            self._sonar_xy,
            self._sonar_yaw,
            self._arc,
            self.origin[0],
            self.origin[1],
            self.cell,
            t,
            self.confirm_s,
            *self._trim,
        )

    def forget(self) -> None:
        """Drop every echo held."""
        self.stamp.fill(-np.inf)
        self.confirmed.fill(-np.inf)

    def points_near(self, xy: np.ndarray, radius: float, t: float) -> np.ndarray:
        """Centres (N, 2) of the cells within ``radius`` of ``xy`` stamped in the last horizon
        (row by row)."""
        return _near(
            self._times(), t - self.horizon_s, float(xy[0]), float(xy[1]), radius,
            self.origin[0], self.origin[1], self.cell,
        )  # fmt: skip

    def occupied(self, t: float) -> np.ndarray:
        """Boolean grid [row = y, col = x] of the cells stamped within the horizon."""
        return self._recent(t, np.s_[:, :])

    def _recent(self, t: float, window) -> np.ndarray:
        """Cells with an echo within the horizon."""
        return self._times()[window] >= t - self.horizon_s

    def _times(self) -> np.ndarray:
        """When each cell last counted as an obstacle: its last echo, or with ``min_hits`` 2
        its last echo confirmed by another reading less than ``confirm_s`` earlier (a false
        echo is not an obstacle)."""
        return self.confirmed if self.min_hits == 2 else self.stamp


@numba.njit(cache=True, nogil=True)
def _stamp(
    stamp,
    confirmed,
    pose,
    ranges,
    sonar_xy,
    sonar_yaw,
    arc,
    x0,
    y0,
    cell,
    t,
    confirm_s,
    trim_half,
    trim_range,
    trim_margin,
):
    """``EchoMemory.add``: each finite reading's arc samples, in the pose's frame, stamp their
    cells with ``t``; a cell stamped by an earlier reading less than ``confirm_s`` ago is
    confirmed. A cell two samples of one reading share counts once (its second visit finds
    its own stamp). ``trim_half`` > 0: samples another sonar sees through are left out."""
    rows, cols = stamp.shape
    n = ranges.shape[0]
    c, s = math.cos(pose[2]), math.sin(pose[2])
    sxs = pose[0] + c * sonar_xy[:, 0] - s * sonar_xy[:, 1]
    sys_ = pose[1] + s * sonar_xy[:, 0] + c * sonar_xy[:, 1]
    m = arc.shape[0]
    qx, qy = np.empty(m), np.empty(m)  # one echo's arc samples
    keep = np.ones(m, dtype=np.bool_)
    ux, uy = np.cos(pose[2] + sonar_yaw), np.sin(pose[2] + sonar_yaw)  # beam axes
    cos_half = math.cos(trim_half)
    for k in range(n):
        r = ranges[k]
        if not math.isfinite(r):
            continue
        for a in range(m):
            ang = (pose[2] + sonar_yaw[k]) + arc[a]
            qx[a], qy[a] = sxs[k] + r * math.cos(ang), sys_[k] + r * math.sin(ang)
        if trim_half > 0.0:
            kept = 0
            for a in range(m):
                keep[a] = True
                for j in range(n):
                    if j == k:
                        continue
                    dx, dy = qx[a] - sxs[j], qy[a] - sys_[j]
                    along = dx * ux[j] + dy * uy[j]
                    if along <= 0.0:
                        continue
                    d = math.sqrt(dx * dx + dy * dy)
                    if along < d * cos_half or d >= trim_range:
                        continue  # outside sonar j's cone or beyond its reach
                    rj = ranges[j]
                    if not math.isfinite(rj) or rj > d + trim_margin:
                        keep[a] = False
                        break
                kept += keep[a]
            if kept == 0:
                keep[:] = True
        for a in range(m):
            if not keep[a]:
                continue
            col = math.floor((qx[a] - x0) / cell)
            row = math.floor((qy[a] - y0) / cell)
            if col < 0 or col >= cols or row < 0 or row >= rows:
                continue
            last = stamp[row, col]
            if last < t and t - last <= confirm_s:
                confirmed[row, col] = t
            stamp[row, col] = t


@numba.njit(cache=True, nogil=True)
def _near(times, since, x, y, radius, x0, y0, cell):
    """``EchoMemory.points_near`` over the cells of ``times`` stamped at ``since`` or later."""
    rows, cols = times.shape
    c0 = max(math.floor((x - radius - x0) / cell), 0)
    r0 = max(math.floor((y - radius - y0) / cell), 0)
    c1 = min(math.floor((x + radius - x0) / cell) + 1, cols)
    r1 = min(math.floor((y + radius - y0) / cell) + 1, rows)
    out = np.empty((max(r1 - r0, 0) * max(c1 - c0, 0), 2))
    n = 0
    for r in range(r0, r1):
        for c in range(c0, c1):
            if times[r, c] < since:
                continue
            px, py = x0 + (c + 0.5) * cell, y0 + (r + 0.5) * cell
            if (px - x) ** 2 + (py - y) ** 2 <= radius * radius:
                out[n, 0], out[n, 1] = px, py
                n += 1
    return out[:n]
