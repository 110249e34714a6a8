"""A wall's direction and distance from two parallel sonars, without odometry.

Two sonars that point the same way from different places on the body (the P3-DX's US1 and
US16 on the left, US8 and US9 on the right, 0.217 m apart) both read a flat wall's
perpendicular distance while the wall's normal lies inside their cones: the cone sensor
returns its nearest point, the foot of the perpendicular. A sensor at P reads d = r - n . P
for the wall n . x = r (n its unit normal, pointing from the robot to the wall), so the two
readings give n . (P_i - P_j) = d_j - d_i: the wall's direction in the base frame from a
single reading, with no registration over motion.

One reading pair is noisy (about sqrt(2) sigma_r / baseline: 1.9 deg at 5 mm), but readings
taken standing still average without the odometry drift that bends a buffer registered over
travel (``Localizer`` does this to fix F0's axes).
"""

from __future__ import annotations

import math

import numpy as np

from sim import geometry as geo
from slam.lines import Line


def parallel_pairs(
    sonar_xy: np.ndarray,
    sonar_yaw: np.ndarray,
    min_baseline_m: float = 0.1,
    yaw_tol_deg: float = 0.5,
) -> list[tuple[int, int]]:
    """Pairs (i, j) of sonars whose beams point the same way (within ``yaw_tol_deg``) from
    places at least ``min_baseline_m`` apart, the baseline within 30 deg of square to the
    beam (so that the readings' difference is sensitive to the wall's direction)."""
    xy, yaw = np.asarray(sonar_xy, float), np.asarray(sonar_yaw, float)
    out = []
    for i in range(len(yaw)):
        for j in range(i + 1, len(yaw)):
            if abs(geo.wrap_angle(float(yaw[i] - yaw[j]))) > math.radians(yaw_tol_deg):
                continue
            b = xy[i] - xy[j]
            length = float(np.hypot(*b))
            beam = np.array([math.cos(yaw[i]), math.sin(yaw[i])])
            if length >= min_baseline_m and abs(b @ beam) <= length * math.sin(math.radians(30)):
                out.append((i, j))
    return out


def pair_wall(
    d_i: float,
    d_j: float,
    xy_i: np.ndarray,
    xy_j: np.ndarray,
    yaw: float,
    max_tilt_rad: float,
) -> tuple[float, float] | None:
    """The wall (alpha, r) in the base frame that one reading d_i, d_j of the parallel pair
    at ``xy_i``, ``xy_j`` pointing along ``yaw`` implies; None without both echoes or when
    the wall's normal would lie more than ``max_tilt_rad`` off the beam (only within the cone
    are both readings perpendicular distances; beyond it the result means nothing)."""
    bx, by = float(xy_i[0] - xy_j[0]), float(xy_i[1] - xy_j[1])
    length = math.hypot(bx, by)
    c = (d_j - d_i) / length if math.isfinite(d_i) and math.isfinite(d_j) else math.nan
    if not abs(c) < 1.0:  # also NaN
        return None
    beta, off = math.atan2(by, bx), math.acos(c)  # c = cos(alpha - beta)
    # Of the two normals with that projection on the baseline, the one near the beam.
    alpha = min(
        (geo.wrap_angle(beta + off), geo.wrap_angle(beta - off)),
        key=lambda a: abs(geo.wrap_angle(a - yaw)),
    )
    if abs(geo.wrap_angle(alpha - yaw)) > max_tilt_rad:
        return None
    n = (math.cos(alpha), math.sin(alpha))
    r = 0.5 * (d_i + d_j + n[0] * (xy_i[0] + xy_j[0]) + n[1] * (xy_i[1] + xy_j[1]))
    return alpha, float(r)


def pairs_seeing(
    line: Line,
    pairs: list[tuple[int, int]],
    sonar_xy: np.ndarray,
    sonar_yaw: np.ndarray,
    max_tilt_rad: float,
    range_max_m: float,
) -> list[tuple[int, int]]:
    """The pairs that would read ``line`` (base frame) with both sensors: its normal within
    ``max_tilt_rad`` of their beam and both perpendicular distances in range."""
    n = np.array([math.cos(line.alpha), math.sin(line.alpha)])
    out = []
    for i, j in pairs:
        if abs(geo.wrap_angle(line.alpha - float(sonar_yaw[i]))) > max_tilt_rad:
            continue
        d = line.r - np.asarray(sonar_xy)[[i, j]] @ n
        if np.all((d > 0.0) & (d < range_max_m)):
            out.append((i, j))
    return out


class PairAverage:
    """Averages the wall that parallel pairs read, reading by reading, for one line.

    ``add`` takes a reading of all sonars (the robot standing still); each pair that sees the
    line contributes its (alpha, r) if it agrees with the line within ``gate_rad`` and
    ``gate_m`` (an echo off something else does not). ``line`` returns the average as a
    ``Line`` with the covariance of the mean (the readings' own scatter), or None with fewer
    than ``min_readings``.
    """

    def __init__(
        self,
        line: Line,
        pairs: list[tuple[int, int]],
        sonar_xy: np.ndarray,
        sonar_yaw: np.ndarray,
        max_tilt_rad: float,
        gate_rad: float = math.radians(10.0),
        gate_m: float = 0.05,
    ):
        self.prior = line
        self.pairs = pairs
        self.xy, self.yaw = np.asarray(sonar_xy, float), np.asarray(sonar_yaw, float)
        self.max_tilt = max_tilt_rad
        self.gate_rad, self.gate_m = gate_rad, gate_m
        self.alpha: list[float] = []
        self.r: list[float] = []

    def __len__(self) -> int:
        return len(self.alpha)

    def clear(self) -> None:
        self.alpha.clear()
        self.r.clear()

    def add(self, ranges: np.ndarray) -> None:
        for i, j in self.pairs:
            wall = pair_wall(
                float(ranges[i]),
                float(ranges[j]),
                self.xy[i],
                self.xy[j],
                float(self.yaw[i]),
                self.max_tilt,
            )
            if wall is None:
                continue
            a, rr = wall
            if (
                abs(geo.wrap_angle(a - self.prior.alpha)) <= self.gate_rad
                and abs(rr - self.prior.r) <= self.gate_m
            ):
                self.alpha.append(a)
                self.r.append(rr)

    def line(self, min_readings: int, floor_rad: float, floor_m: float) -> Line | None:
        n = len(self.alpha)
        if n < max(min_readings, 2):
            return None
        da = geo.wrap_angle(np.asarray(self.alpha) - self.prior.alpha)
        alpha = geo.wrap_angle(self.prior.alpha + float(da.mean()))
        r = float(np.mean(self.r))
        cov = np.diag(
            [
                max(float(da.var(ddof=1)) / n, floor_rad**2),
                max(float(np.var(self.r, ddof=1)) / n, floor_m**2),
            ]
        )
        # The same stretch of wall as the prior line, measured along the new direction.
        along = np.array([-math.sin(alpha), math.cos(alpha)])
        t = np.sort(self.prior.endpoints() @ along)
        return Line(alpha, r, cov, self.prior.n_points, float(t[0]), float(t[-1]))
