"""Sonar points and the scan buffer registered by odometry.

A reading r of sonar i becomes a point on its beam axis, p = s_i + r (cos, sin)(yaw_i), in the
base frame. Its covariance has the range noise along the beam and the cone's angular
uncertainty across it: a reflector anywhere in the +/-15 deg cone is equally likely, so the
bearing's standard deviation is 30 deg / sqrt(12) (a uniform distribution of that width).

The buffer keeps the points of the last ``length_m`` of travel and ``turn_rad`` of turning
(``track_length_m`` and ``track_turn_rad`` once the localiser tracks the pose in F0:
``ScanBuffer.track``), each stored in the odometry frame with the odometry pose it was taken
at. Expressed in the current base frame, an old point also carries the odometry drift
accumulated since it was taken (the growth of the dead-reckoning covariance over that
interval, mapped to the point).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numba
import numpy as np
from pydantic import Field

from sim import geometry as geo
from sim.geometry import TWO_PI
from sim.strict import StrictModel


class ScanConfig(StrictModel):
    """How many sonar points the buffer keeps and how uncertain each is."""

    length_m: float = Field(
        3.0, gt=0, description="travel covered by the buffer while F0 is sought"
    )
    turn_rad: float = Field(
        2 * math.pi + 0.5,
        gt=0,
        description="turning covered by the buffer while F0 is sought (its corner's two walls "
        "are seen a quarter turn apart or more)",
    )
    # The default since the twenty-seventh session, with the walls refitted by the drift their
    # returns share (docs/localisation.md, "The default since the twenty-seventh session");
    # before: None, the search's 3 m and turn all along (configs/long_buffer.yaml).
    track_length_m: float | None = Field(
        1.5,
        gt=0,
        description="travel covered once the pose is tracked in F0: the odometry's heading "
        "walk bends the walls of a longer stretch (None: length_m)",
    )
    track_turn_rad: float | None = Field(
        math.pi / 2, gt=0, description="... and turning (None: turn_rad)"
    )
    sigma_range_m: float = Field(0.01, gt=0, description="range noise assumed per point")
    cone_full_angle_deg: float = Field(30.0, gt=0, lt=180)
    max_points: int = Field(4000, ge=16)


def sonar_points(
    ranges: np.ndarray,
    sonar_xy: np.ndarray,
    sonar_yaw: np.ndarray,
    sigma_range_m: float,
    cone_full_angle_deg: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points (M, 2) in the base frame for the finite readings, their covariances (M, 2, 2),
    and the indices of the sonars they come from (M,)."""
    return _sonar_points(
        np.asarray(ranges, dtype=float),
        np.asarray(sonar_xy, dtype=float),
        np.asarray(sonar_yaw, dtype=float),
        sigma_range_m**2,
        math.radians(cone_full_angle_deg),
    )


@numba.njit(cache=True, nogil=True)
def _sonar_points(ranges, sonar_xy, sonar_yaw, var_range, cone_rad):
    """``sonar_points``: the range variance along the beam, the variance of a bearing uniform
    over the cone across it, (r cone / sqrt(12))^2."""
    idx = np.flatnonzero(np.isfinite(ranges))
    m = idx.shape[0]
    pts, cov = np.empty((m, 2)), np.empty((m, 2, 2))
    for k in range(m):
        i = idx[k]
        r, c, s = ranges[i], math.cos(sonar_yaw[i]), math.sin(sonar_yaw[i])
        pts[k, 0], pts[k, 1] = sonar_xy[i, 0] + r * c, sonar_xy[i, 1] + r * s
        var_across = (r * cone_rad / math.sqrt(12.0)) ** 2
        cov[k, 0, 0] = var_range * c * c + var_across * -s * -s
        cov[k, 0, 1] = cov[k, 1, 0] = var_range * c * s + var_across * -s * c
        cov[k, 1, 1] = var_range * s * s + var_across * c * c
    return pts, cov, idx


@dataclass(frozen=True)
class BufferPoints:
    """Buffered points in the current base frame: positions (N, 2) [m], covariances
    (N, 2, 2) [m^2], capture order (N,) (0 = oldest reading kept), sonar index (N,) and age
    (N,): readings added since the point's own (0 = the newest reading)."""

    pts: np.ndarray
    cov: np.ndarray
    order: np.ndarray
    sonar: np.ndarray
    sensor_xy: np.ndarray  # (N, 2) where the sonar was when it fired, current base frame
    sensor_yaw: np.ndarray  # (N,) its beam direction then, current base frame
    ranges: np.ndarray  # (N,) the readings [m]
    drift_pos: np.ndarray  # (N, 2, 2) odometry position drift since capture, base frame [m^2]
    drift_th: np.ndarray  # (N,) odometry heading drift since capture [rad^2]
    age: np.ndarray  # (N,) readings added since this point's

    @property
    def drift_var(self) -> np.ndarray:
        """(N,) position variance the drift adds at each point [m^2]: half the trace of the
        position part plus the heading part times the squared distance from the robot."""
        trace = 0.5 * np.trace(self.drift_pos, axis1=1, axis2=2)
        return np.maximum(trace, 0.0) + self.drift_th * np.sum(self.pts**2, axis=1)


@dataclass
class _Entry:
    pose: np.ndarray  # odometry pose at capture
    cov: np.ndarray  # odometry covariance at capture
    travelled: float  # odometry distance at capture
    turned: float
    pts_odom: np.ndarray  # (M, 2) in the odometry frame
    cov_base: np.ndarray  # (M, 2, 2) sensor covariance in the base frame at capture
    sonar: np.ndarray  # (M,) sonar index
    ranges: np.ndarray  # (M,)
    reading: int  # how many readings the buffer had been given before this one


class ScanBuffer:
    """Odometry-registered sonar points of the recent past."""

    def __init__(self, cfg: ScanConfig, sonar_xy: np.ndarray, sonar_yaw: np.ndarray):
        self.cfg = cfg
        self._xy, self._yaw = np.asarray(sonar_xy, float), np.asarray(sonar_yaw, float)
        self._entries: deque[_Entry] = deque()
        self._n_points = 0
        self._travelled = 0.0
        self._turned = 0.0
        self._last_pose: np.ndarray | None = None
        self._readings = 0
        self._stacked: _Stacked | None = None  # the entries' arrays as of the last points()
        self.length_m, self.turn_rad = cfg.length_m, cfg.turn_rad

    def track(self) -> None:
        """The limits of tracking (``track_length_m``, ``track_turn_rad``) from now on; the
        points beyond them go at once."""
        c = self.cfg
        if c.track_length_m is not None:
            self.length_m = c.track_length_m
        if c.track_turn_rad is not None:
            self.turn_rad = c.track_turn_rad
        self._trim()

    def __len__(self) -> int:
        return self._n_points

    def clear(self, keep_readings: int = 0) -> None:
        """Drop the points, all but those of the last ``keep_readings`` readings."""
        while self._entries and self._entries[0].reading < self._readings - keep_readings:
            self._n_points -= len(self._entries.popleft().pts_odom)

    def add(self, odom_pose: np.ndarray, odom_cov: np.ndarray, ranges: np.ndarray) -> None:
        """Store one reading taken at the odometry pose ``odom_pose``."""
        if self._last_pose is not None:
            self._travelled += float(np.hypot(*(odom_pose[:2] - self._last_pose[:2])))
            self._turned += abs(geo.wrap_angle(float(odom_pose[2] - self._last_pose[2])))
        self._last_pose = np.asarray(odom_pose, dtype=float).copy()
        pts, cov, idx = sonar_points(
            ranges, self._xy, self._yaw, self.cfg.sigma_range_m, self.cfg.cone_full_angle_deg
        )
        if len(pts):
            self._entries.append(
                _Entry(
                    self._last_pose,
                    np.asarray(odom_cov, float).copy(),
                    self._travelled,
                    self._turned,
                    geo.transform_points(self._last_pose, pts),
                    cov,
                    idx,
                    ranges[idx],
                    self._readings,
                )
            )
            self._n_points += len(pts)
        self._trim()
        self._readings += 1

    def _trim(self) -> None:
        while self._entries and (
            self._travelled - self._entries[0].travelled > self.length_m
            or self._turned - self._entries[0].turned > self.turn_rad
            or len(self) > self.cfg.max_points
        ):
            self._n_points -= len(self._entries.popleft().pts_odom)

    def points(self, odom_pose: np.ndarray, odom_cov: np.ndarray) -> BufferPoints:
        """All buffered points in the current base frame, with covariances that include the
        odometry drift since each was taken, and where each sonar was when it fired."""
        if not self._entries:
            empty = np.zeros(0, dtype=int)
            return BufferPoints(
                np.zeros((0, 2)),
                np.zeros((0, 2, 2)),
                empty,
                empty,
                np.zeros((0, 2)),
                np.zeros(0),
                np.zeros(0),
                np.zeros((0, 2, 2)),
                np.zeros(0),
                empty,
            )
        odom_pose = np.asarray(odom_pose, dtype=float)
        st = self._stacked = _Stacked.update(self._stacked, self._entries)
        pts, cov, order, sensor_xy, sensor_yaw, d_pos, var_th = _in_base(
            geo.inverse(odom_pose),
            geo.rot2(-odom_pose[2]),
            np.asarray(odom_cov, dtype=float),
            st.counts,
            st.pose,
            st.cov,
            st.pts_odom,
            st.cov_base,
            st.sonar,
            self._xy,
            self._yaw,
        )
        return BufferPoints(
            pts,
            cov,
            order,
            st.sonar,
            sensor_xy,
            sensor_yaw,
            st.ranges,
            d_pos,
            var_th,
            self._readings - 1 - st.reading[order],
        )


@numba.njit(cache=True, nogil=True)
def _in_base(inv, R_now, odom_cov, counts, pose, cov, pts_odom, cov_base, sonar, xy, yaw):
    """``ScanBuffer.points``' arithmetic, entry by entry (E readings of ``counts`` points):
    the points in the current base frame (``inv``: the odometry frame in it), their sensor
    covariance turned from the capture frame, plus the odometry drift since capture — its
    position part turned into the current base frame (``R_now``), its heading part turning
    the point about the robot's position (an error in the relative heading rotates old
    points about it) —, and where each sonar was and pointed when it fired."""
    n = pts_odom.shape[0]
    pts, out_cov, d_pos = np.empty((n, 2)), np.empty((n, 2, 2)), np.empty((n, 2, 2))
    order, sensor_xy = np.empty(n, dtype=np.int64), np.empty((n, 2))
    sensor_yaw, var_th = np.empty(n), np.empty(n)
    ci, si = math.cos(inv[2]), math.sin(inv[2])
    D, R, T = np.empty((2, 2)), np.empty((2, 2)), np.empty((2, 2))
    k = 0
    for e in range(counts.shape[0]):
        # The capture base frame in the current one.
        cx = inv[0] + ci * pose[e, 0] - si * pose[e, 1]
        cy = inv[1] + si * pose[e, 0] + ci * pose[e, 1]
        w = (pose[e, 2] + inv[2] + math.pi) % TWO_PI
        th = (w + TWO_PI if w <= 0.0 else w) - math.pi
        c, s = math.cos(th), math.sin(th)
        R[0, 0], R[0, 1], R[1, 0], R[1, 1] = c, -s, s, c
        for i in range(2):  # the position drift since capture, in the current base frame
            for j in range(2):
                T[i, j] = R_now[i, 0] * (odom_cov[0, j] - cov[e, 0, j]) + R_now[i, 1] * (
                    odom_cov[1, j] - cov[e, 1, j]
                )
        for i in range(2):
            for j in range(2):
                D[i, j] = T[i, 0] * R_now[j, 0] + T[i, 1] * R_now[j, 1]
        vth = max(odom_cov[2, 2] - cov[e, 2, 2], 0.0)
        for _ in range(counts[e]):
            px = inv[0] + ci * pts_odom[k, 0] - si * pts_odom[k, 1]
            py = inv[1] + si * pts_odom[k, 0] + ci * pts_odom[k, 1]
            pts[k, 0], pts[k, 1] = px, py
            perp0, perp1 = -py, px
            for i in range(2):
                for j in range(2):
                    T[i, j] = R[i, 0] * cov_base[k, 0, j] + R[i, 1] * cov_base[k, 1, j]
            for i in range(2):
                pi = perp0 if i == 0 else perp1
                for j in range(2):
                    pj = perp0 if j == 0 else perp1
                    rot = T[i, 0] * R[j, 0] + T[i, 1] * R[j, 1]
                    out_cov[k, i, j] = rot + D[i, j] + vth * pi * pj
                    d_pos[k, i, j] = D[i, j]
            m = sonar[k]
            sensor_xy[k, 0] = cx + c * xy[m, 0] - s * xy[m, 1]
            sensor_xy[k, 1] = cy + s * xy[m, 0] + c * xy[m, 1]
            sensor_yaw[k] = th + yaw[m]
            order[k], var_th[k] = e, vth
            k += 1
    return pts, out_cov, order, sensor_xy, sensor_yaw, d_pos, var_th


@dataclass(frozen=True)
class _Stacked:
    """The buffer's entries stacked into arrays: per entry (E) its reading number, point
    count, capture pose and covariance; per point (N) its odometry-frame position, sensor
    covariance, sonar and range. Updated from the previous stack by dropping the entries that
    left the front and appending the new ones, instead of restacking every entry."""

    reading: np.ndarray
    counts: np.ndarray
    pose: np.ndarray
    cov: np.ndarray
    pts_odom: np.ndarray
    cov_base: np.ndarray
    sonar: np.ndarray
    ranges: np.ndarray

    @classmethod
    def of(cls, entries) -> _Stacked:
        return cls(
            np.array([e.reading for e in entries], dtype=np.int64).reshape(-1),
            np.array([len(e.pts_odom) for e in entries], dtype=np.int64).reshape(-1),
            np.array([e.pose for e in entries]).reshape(-1, 3),
            np.array([e.cov for e in entries]).reshape(-1, 3, 3),
            np.concatenate([e.pts_odom for e in entries]).reshape(-1, 2),
            np.concatenate([e.cov_base for e in entries]).reshape(-1, 2, 2),
            np.concatenate([e.sonar for e in entries]),
            np.concatenate([e.ranges for e in entries]),
        )

    @classmethod
    def update(cls, old: _Stacked | None, entries: deque[_Entry]) -> _Stacked:
        """The stack of ``entries`` (not empty), reusing ``old`` where it still holds: the
        deque only loses entries at its front and gains them at its back."""
        if old is None or len(old.reading) == 0:
            return cls.of(entries)
        drop = int(np.searchsorted(old.reading, entries[0].reading))  # gone from the front
        last = int(old.reading[-1])
        new = []
        for e in reversed(entries):  # the entries added since (reading numbers only grow)
            if e.reading <= last:
                break
            new.append(e)
        new.reverse()
        if len(old.reading) - drop + len(new) != len(entries) or (
            drop < len(old.reading) and old.reading[drop] != entries[0].reading
        ):
            return cls.of(entries)
        p0 = int(old.counts[:drop].sum())  # points of the dropped entries
        parts = [(old.reading[drop:], old.counts[drop:], old.pose[drop:], old.cov[drop:])]
        points = [(old.pts_odom[p0:], old.cov_base[p0:], old.sonar[p0:], old.ranges[p0:])]
        if new:
            tail = cls.of(new)
            parts.append((tail.reading, tail.counts, tail.pose, tail.cov))
            points.append((tail.pts_odom, tail.cov_base, tail.sonar, tail.ranges))
        return cls(
            *(np.concatenate(col) for col in zip(*parts, strict=True)),
            *(np.concatenate(col) for col in zip(*points, strict=True)),
        )
