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


def pair_walls(
    d_i: np.ndarray,
    d_j: np.ndarray,
    xy_i: np.ndarray,
    xy_j: np.ndarray,
    yaw: float,
    max_tilt_rad: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The wall (alpha, r) in the base frame that readings d_i, d_j (arrays) of the parallel
    pair at ``xy_i``, ``xy_j`` pointing along ``yaw`` imply, and a mask of the readings whose
    wall normal lies within ``max_tilt_rad`` of the beam (only then are both readings
    perpendicular distances; beyond the cone they are not, and the result means nothing)."""
    d_i, d_j = np.asarray(d_i, float), np.asarray(d_j, float)
    b = np.asarray(xy_i, float) - np.asarray(xy_j, float)
    length = float(np.hypot(*b))
    beta = math.atan2(b[1], b[0])
    c = (d_j - d_i) / length  # = cos(alpha - beta)
    ok = np.isfinite(c) & (np.abs(c) < 1.0)
    off = np.arccos(np.clip(c, -1.0, 1.0))
    # Of the two normals with that projection on the baseline, the one near the beam.
    a_plus, a_minus = beta + off, beta - off
    near_plus = np.abs(geo.wrap_angle(a_plus - yaw)) <= np.abs(geo.wrap_angle(a_minus - yaw))
    alpha = geo.wrap_angle(np.where(near_plus, a_plus, a_minus))
    ok &= np.abs(geo.wrap_angle(alpha - yaw)) <= max_tilt_rad
    n = np.stack([np.cos(alpha), np.sin(alpha)], axis=-1)
    r = 0.5 * (d_i + n @ np.asarray(xy_i, float) + d_j + n @ np.asarray(xy_j, float))
    return alpha, r, ok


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
            if not (math.isfinite(ranges[i]) and math.isfinite(ranges[j])):
                continue  # no echo on one of them
            alpha, r, ok = pair_walls(
                ranges[i : i + 1],
                ranges[j : j + 1],
                self.xy[i],
                self.xy[j],
                float(self.yaw[i]),
                self.max_tilt,
            )
            if not ok[0]:
                continue
            a, rr = float(alpha[0]), float(r[0])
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
