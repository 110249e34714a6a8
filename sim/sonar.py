"""Sonar ring model: CoppeliaSim's "exact" cone proximity sensor, compiled, plus noise.

Each sensor reports the distance to the closest surface point that lies inside its cone
(half-angle ``cone_half_angle_deg`` about the beam axis) and whose surface normal is within
``incidence_max_deg`` of the ray from the sensor to it; readings beyond ``range_max_m`` or
closer than ``range_min_m`` are ``inf`` (no echo).

For a straight segment the incidence test is a distance bound: every point p of the segment's
line has the same perpendicular distance h to the sensor, and the angle between the ray and the
normal satisfies cos = h / |p - s|, so the test reads ``|p - s| <= h / cos(incidence_max)``.
The cone is the intersection of two half-planes, i.e. an interval of the segment parameter, and
the closest point of that interval is the clamped foot of the perpendicular. The minimum
distance point is also the one that passes the distance bound most easily, so testing it alone
is exact. Closed form for an infinite wall at angle phi between beam and wall normal:
phi <= 15 deg -> d_perp; 15 < phi <= 60 deg -> d_perp / cos(phi - 15 deg); phi > 60 deg -> inf.

The kernel is compiled with numba: a loop over sensors and the broad phase's segments with
early exits takes about 2 us for the ring, where the same test written as numpy array
operations took 40 us, most of it the overhead of 25 small operations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numba
import numpy as np
from pydantic import Field, model_validator

from sim.strict import StrictModel

# Sensor profiles. Keys not given in a config take the profile's value.
SONAR_PROFILES: dict[str, dict[str, float]] = {
    # The advRob scene's sensors (facts, section 2): geometry is exact, no noise of its own.
    "coppeliasim": {
        "range_min_m": 0.05,
        "range_max_m": 1.0,
        "cone_half_angle_deg": 15.0,
        "incidence_max_deg": 45.0,
        "sigma_range_m": 0.0,
        "sigma_range_frac": 0.0,
        "dropout_prob": 0.0,
    },
    # The real robot's Polaroid-type sonars: 5 m, sigma = 1 cm + 1 % of range, 2 % dropouts.
    "p3dx": {
        "range_min_m": 0.1,
        "range_max_m": 5.0,
        "cone_half_angle_deg": 15.0,
        "incidence_max_deg": 45.0,
        "sigma_range_m": 0.01,
        "sigma_range_frac": 0.01,
        "dropout_prob": 0.02,
    },
}


class SonarConfig(StrictModel):
    """Cone sensor parameters; ``profile`` supplies every value not given explicitly."""

    profile: Literal["coppeliasim", "p3dx"] = "coppeliasim"
    range_min_m: float = Field(ge=0)
    range_max_m: float = Field(gt=0)
    cone_half_angle_deg: float = Field(gt=0, lt=90)
    incidence_max_deg: float = Field(ge=0, le=90)
    sigma_range_m: float = Field(ge=0, description="standard deviation of the range noise [m]")
    sigma_range_frac: float = Field(ge=0, description="extra range noise std per metre of range")
    dropout_prob: float = Field(ge=0, le=1, description="probability that a reading is lost")

    @model_validator(mode="before")
    @classmethod
    def _fill_from_profile(cls, data):
        if isinstance(data, dict):
            profile = data.get("profile", "coppeliasim")
            if profile in SONAR_PROFILES:
                data = {**SONAR_PROFILES[profile], **data}
        return data

    @model_validator(mode="after")
    def _ordered_range(self) -> SonarConfig:
        if self.range_min_m >= self.range_max_m:
            raise ValueError("range_min_m must be smaller than range_max_m")
        return self


@dataclass(frozen=True)
class SegmentBatch:
    """Segments prepared for the cone kernel, one row (9,) each: start A, vector D, a unit
    normal N (either side), then A . D, 1 / |D|^2 and N . A. Built once per broad-phase
    cell."""

    rows: np.ndarray  # (K, 9)

    @classmethod
    def from_arrays(cls, a: np.ndarray, d: np.ndarray, n: np.ndarray) -> SegmentBatch:
        a, d, n = (np.asarray(x, dtype=float).reshape(-1, 2) for x in (a, d, n))
        rows = np.column_stack(
            [
                a,
                d,
                n,
                np.einsum("ij,ij->i", a, d),
                1.0 / np.einsum("ij,ij->i", d, d),
                np.einsum("ij,ij->i", n, a),
            ]
        )
        return cls(np.ascontiguousarray(rows))

    def __len__(self) -> int:
        return self.rows.shape[0]


@numba.njit(inline="always")
def _edge_clip(e0, e1, es, a0, a1, d0, d1, t_lo, t_hi):
    """The part [t_lo, t_hi] of the segment A + t D on the inner side of a cone edge with
    outward normal e (es = e . s for the sensor s): e . (A - s) + t e . D <= 0. An edge
    parallel to the segment (e . D = 0) keeps all of it or none, by the side A is on."""
    cd = e0 * d0 + e1 * d1
    c0 = es - (e0 * a0 + e1 * a1)
    if cd < 0.0:
        return max(t_lo, c0 / cd), t_hi
    if cd > 0.0:
        return t_lo, min(t_hi, c0 / cd)
    return (t_lo, t_hi) if c0 >= 0.0 else (1.0, 0.0)


@numba.njit(inline="always")
def _cone_one(sx, sy, yaw, seg, half, cos2, r_min, r_max2):
    """The reading of one sensor at (sx, sy) facing ``yaw`` against the rows of a
    ``SegmentBatch``: its cone is the intersection of the half-planes {q : e . q <= 0} of its
    two edges (outward normals e); a segment point A + t D lies inside when
    e . (A - s) + t e . D <= 0 for both edges, an interval [t_lo, t_hi] of t. Its point
    closest to the sensor is the foot of the perpendicular clamped into that interval."""
    l0, l1 = -math.sin(yaw + half), math.cos(yaw + half)  # left edge's outward normal
    r0, r1 = math.sin(yaw - half), -math.cos(yaw - half)  # right edge's
    ls, rs = l0 * sx + l1 * sy, r0 * sx + r1 * sy
    best = np.inf
    for k in range(seg.shape[0]):
        a0, a1, d0, d1 = seg[k, 0], seg[k, 1], seg[k, 2], seg[k, 3]
        # Both ends beyond one edge (by more than rounding): none of it is in the cone,
        # as the clipping below would find, dearer.
        la, ra = l0 * a0 + l1 * a1 - ls, r0 * a0 + r1 * a1 - rs
        if (la > 1e-9 and la + l0 * d0 + l1 * d1 > 1e-9) or (
            ra > 1e-9 and ra + r0 * d0 + r1 * d1 > 1e-9
        ):
            continue
        t_lo, t_hi = _edge_clip(l0, l1, ls, a0, a1, d0, d1, 0.0, 1.0)
        t_lo, t_hi = _edge_clip(r0, r1, rs, a0, a1, d0, d1, t_lo, t_hi)
        if t_lo > t_hi:
            continue
        t = min(max(((sx * d0 + sy * d1) - seg[k, 6]) * seg[k, 7], t_lo), t_hi)
        px = a0 + t * d0 - sx
        py = a1 + t * d1 - sy
        dist2 = px * px + py * py
        if dist2 > r_max2 or dist2 >= best:
            continue
        h = seg[k, 8] - (sx * seg[k, 4] + sy * seg[k, 5])  # signed distance to the line
        if dist2 * cos2 <= h * h * (1.0 + 1e-12):
            best = dist2
    r = math.sqrt(best)
    return np.inf if r < r_min else r


@numba.njit(inline="always")
def _sensor_pose(pose, mount, c, s):
    """(x, y, yaw) of a sensor mounted at ``mount`` on a body at ``pose`` (c, s: its yaw's
    cosine and sine)."""
    return (
        pose[0] + c * mount[0] - s * mount[1],
        pose[1] + s * mount[0] + c * mount[1],
        pose[2] + mount[2],
    )


@numba.njit(cache=True, nogil=True)
def _cone_kernel(pose, mounts, seg, half, cos_inc, r_min, r_max, out):
    """Cone readings (``_cone_one``) of sensors mounted at ``mounts`` (S, 3: x, y, yaw) on a
    body at ``pose``, against the rows of a ``SegmentBatch``; readings closer than ``r_min``
    are ``inf``."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    for i in range(mounts.shape[0]):
        sx, sy, yaw = _sensor_pose(pose, mounts[i], c, s)
        out[i] = _cone_one(sx, sy, yaw, seg, half, cos_inc * cos_inc, r_min, r_max * r_max)


@numba.njit(cache=True, nogil=True)
def _many_kernel(poses, mounts, seg, half, cos_inc, r_min, r_max, out):
    """``_cone_kernel`` for each body pose of ``poses`` (P, 3); ``out`` (P, S)."""
    for p in range(poses.shape[0]):
        _cone_kernel(poses[p], mounts, seg, half, cos_inc, r_min, r_max, out[p])


@numba.njit(cache=True, nogil=True)
def _near_rows(seg, x, y, reach2, out) -> int:
    """Copies into ``out`` the rows of ``seg`` whose segment passes within sqrt(``reach2``) of
    the point (x, y); returns how many."""
    n = 0
    for k in range(seg.shape[0]):
        # The segment's point nearest (x, y): A + t D with t = ((p - A) . D) / |D|^2 in [0, 1].
        t = min(max(((x * seg[k, 2] + y * seg[k, 3]) - seg[k, 6]) * seg[k, 7], 0.0), 1.0)
        px = seg[k, 0] + t * seg[k, 2] - x
        py = seg[k, 1] + t * seg[k, 3] - y
        if px * px + py * py <= reach2:
            out[n, :] = seg[k, :]
            n += 1
    return n


@numba.njit(cache=True, nogil=True)
def _match_kernel(
    cands, order, rel, ranges, mounts, seg, half, cos_inc, r_min, r_max, sigma, cap, bound, out
):
    """For each candidate body pose (C, 3) of the last reading, taken in the order ``order``
    (a permutation of range(C)): the sum over the readings ``ranges`` (K, S), taken at ``rel``
    (K, 3) in the last one's frame, of the capped squared error
    min(((predicted - read) / sigma)^2, cap), a reading with an echo where the model has none
    or the reverse costing ``cap``; ``out`` (C,).

    With ``bound`` > 0 a candidate's sum stops, as ``inf``, as soon as it exceeds ``bound``
    times the lowest complete sum so far (which is never below the final minimum): every sum
    at or below ``bound`` times the final minimum is then exact, and summed in the same order
    whatever ``order`` is. The sooner a low sum comes, the sooner the others stop.

    Each reading is taken against the segments within the ring's reach of its body pose
    only (range limit plus the farthest mount, picked from those within reach of the
    candidate's whole window): a reading is the nearest echo among the segments in its cones,
    whatever their order, so leaving out those no cone reaches changes nothing.
    """
    ring = 0.0
    for i in range(mounts.shape[0]):
        ring = max(ring, math.hypot(mounts[i, 0], mounts[i, 1]))
    window = 0.0
    for k in range(rel.shape[0]):
        window = max(window, math.hypot(rel[k, 0], rel[k, 1]))
    # A margin far above rounding, far below a sonar's resolution.
    reach = r_max + ring + 1e-6
    reach_window2 = (reach + window) ** 2
    reach2 = reach * reach
    cos2, r_max2 = cos_inc * cos_inc, r_max * r_max
    around = np.empty_like(seg)  # within reach of the candidate's window
    near = np.empty_like(seg)  # within reach of one reading's body pose
    p = np.empty(3)
    n_around = 0
    best = np.inf
    last_x, last_y = np.nan, np.nan
    for j in range(order.shape[0]):
        c = order[j]
        cx, cy = cands[c, 0], cands[c, 1]
        if cx != last_x or cy != last_y:
            n_around = _near_rows(seg, cx, cy, reach_window2, around)
            last_x, last_y = cx, cy
        cc, sc = math.cos(cands[c, 2]), math.sin(cands[c, 2])
        limit = bound * best if bound > 0.0 else np.inf
        total = 0.0
        for k in range(rel.shape[0]):
            p[0] = cx + cc * rel[k, 0] - sc * rel[k, 1]
            p[1] = cy + sc * rel[k, 0] + cc * rel[k, 1]
            p[2] = cands[c, 2] + rel[k, 2]
            n = _near_rows(around[:n_around], p[0], p[1], reach2, near)
            pc, ps = math.cos(p[2]), math.sin(p[2])
            for i in range(mounts.shape[0]):
                sx, sy, yaw = _sensor_pose(p, mounts[i], pc, ps)
                a = _cone_one(sx, sy, yaw, near[:n], half, cos2, r_min, r_max2)
                b = ranges[k, i]
                if math.isinf(a) and math.isinf(b):
                    continue
                if math.isinf(a) or math.isinf(b):
                    total += cap
                else:
                    e = (a - b) / sigma
                    total += min(e * e, cap)
                if total > limit:
                    break
            if total > limit:
                total = np.inf  # a cut sum exceeds bound * best >= best: never taken
                break
        out[c] = total
        best = min(best, total)


_ORIGIN = np.zeros(3)  # the world frame as a body pose
# A bounded match scores every this-many-th candidate first (on the 63 match calls of a tour,
# 7 was the fastest of 3-23).
_FIRST_EVERY = 7


def _cone_ranges(pose, mounts, seg, half, cos_inc, r_min, r_max) -> np.ndarray:
    out = np.empty(mounts.shape[0])
    _cone_kernel(pose, mounts, seg.rows, half, cos_inc, r_min, r_max, out)
    return out


class SonarModel:
    """The ring of a robot in a scene: geometry precomputed once, noise from a Generator."""

    def __init__(self, cfg: SonarConfig, segments, grid=None):
        """``segments``: a ``sim.compiled.Segments``; ``grid``: an optional
        ``sim.compiled.SegmentGrid`` built with at least the ring's reach as radius."""
        self.cfg = cfg
        # The kernels' cone arguments: half-angle, cosine of the incidence limit, range limits.
        self._cone = (
            math.radians(cfg.cone_half_angle_deg),
            math.cos(math.radians(cfg.incidence_max_deg)),
            cfg.range_min_m,
            cfg.range_max_m,
        )
        self._a = segments.a
        self._d = segments.b - segments.a
        self._n = segments.n
        self._all = SegmentBatch.from_arrays(self._a, self._d, self._n)
        self._grid = grid
        self._cache: dict[int, SegmentBatch] = {}

    def _candidates(self, x: float, y: float) -> SegmentBatch:
        cell = None if self._grid is None else self._grid.cell_index(x, y)
        if cell is None:
            return self._all
        batch = self._cache.get(cell)
        if batch is None:  # prepare each cell's candidates once, on first visit
            idx = self._grid.cells[cell]
            batch = SegmentBatch.from_arrays(self._a[idx], self._d[idx], self._n[idx])
            self._cache[cell] = batch
        return batch

    def exact(
        self, sensor_xy: np.ndarray, sensor_yaw: np.ndarray, body_pose: np.ndarray | None = None
    ) -> np.ndarray:
        """Noise-free readings (S,) [m]; ``inf`` = no echo.

        The sensor poses are in the world frame, or mounted on a body (the robot) at
        ``body_pose``, whose position then also picks the broad-phase cell (default: the first
        sensor's).
        """
        return self.exact_mounted(
            np.column_stack([sensor_xy, sensor_yaw]).astype(float),
            _ORIGIN if body_pose is None else np.asarray(body_pose, dtype=float),
            sensor_xy[0] if body_pose is None else None,
        )

    def exact_mounted(self, mounts: np.ndarray, pose: np.ndarray, at=None) -> np.ndarray:
        """``exact`` for sensors mounted at ``mounts`` (S, 3: x, y, yaw; float, contiguous) on
        a body at ``pose`` (3,), the broad-phase cell that of ``at`` (default: the body's)."""
        bx, by = pose[:2] if at is None else at[:2]
        return _cone_ranges(
            pose,
            mounts,
            self._candidates(float(bx), float(by)),
            *self._cone,
        )

    def exact_many(self, mounts: np.ndarray, poses: np.ndarray) -> np.ndarray:
        """Noise-free readings (P, S) of the ring ``mounts`` on each body pose (P, 3), against
        every segment (no broad phase: for small local models, or poses spread wide)."""
        poses = np.ascontiguousarray(poses, dtype=float).reshape(-1, 3)
        out = np.empty((len(poses), len(mounts)))
        _many_kernel(
            poses,
            np.ascontiguousarray(mounts, dtype=float),
            self._all.rows,
            *self._cone,
            out,
        )
        return out

    def match_costs(
        self,
        mounts: np.ndarray,
        cands: np.ndarray,
        rel: np.ndarray,
        ranges: np.ndarray,
        sigma_m: float,
        cap: float,
        bound: float = 0.0,
        likely: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> np.ndarray:
        """How badly (C,) each candidate pose (C, 3) of the last of a window of readings
        explains them: ``ranges`` (K, S) of the sensors ``mounts`` (S, 3), taken at ``rel``
        (K, 3) in the last one's frame, against this model's noise-free readings; each
        reading adds min(((predicted - read) / sigma_m)^2, cap), or ``cap`` when only one of
        the two has an echo (every segment, no broad phase). With ``bound`` > 0 only the
        costs within ``bound`` times the lowest are computed, exactly; the others are ``inf``,
        found sooner (for a search that needs the minimum and its near rivals). The sooner a
        candidate near the minimum is scored, the sooner the rest stop: with ``likely``, a
        pose (3,) and a scale (3,), in order of the distance from that pose in units of the
        scale (a search's guess and step); without it, every ``_FIRST_EVERY``-th candidate
        first. The costs are the same in any order."""
        if 0.0 < bound < 1.0:
            raise ValueError(f"bound {bound}: below 1 it could cut the minimum itself short")
        cands = np.ascontiguousarray(cands, dtype=float).reshape(-1, 3)
        out = np.empty(len(cands))
        order = np.arange(len(cands))
        if bound > 0.0 and likely is not None:
            pose, scale = (np.asarray(a, dtype=float) for a in likely)
            order = np.argsort((((cands - pose) / scale) ** 2).sum(axis=1), kind="stable")
        elif bound > 0.0:
            first = order[::_FIRST_EVERY]
            order = np.concatenate([first, np.delete(order, first)])
        _match_kernel(
            cands,
            order,
            np.ascontiguousarray(rel, dtype=float),
            np.ascontiguousarray(ranges, dtype=float),
            np.ascontiguousarray(mounts, dtype=float),
            self._all.rows,
            *self._cone,
            sigma_m,
            cap,
            bound,
            out,
        )
        if bound > 0.0 and len(out):
            out[out > bound * out.min()] = np.inf  # those complete before the minimum came
        return out

    def add_noise(self, exact: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Apply range noise and dropouts to exact readings; out-of-range results become inf."""
        cfg = self.cfg
        r = exact.copy()
        if cfg.sigma_range_m > 0.0 or cfg.sigma_range_frac > 0.0:
            finite = np.isfinite(r)
            sigma = cfg.sigma_range_m + cfg.sigma_range_frac * np.where(finite, r, 0.0)
            r = r + sigma * rng.standard_normal(r.shape)
            r[(r > cfg.range_max_m) | (r < cfg.range_min_m)] = np.inf
        if cfg.dropout_prob > 0.0:
            r[rng.random(r.shape) < cfg.dropout_prob] = np.inf
        return r
