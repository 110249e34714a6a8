"""Sonar points and the scan buffer registered by odometry.

A reading r of sonar i becomes a point on its beam axis, p = s_i + r (cos, sin)(yaw_i), in the
base frame. Its covariance has the range noise along the beam and the cone's angular
uncertainty across it: a reflector anywhere in the +/-15 deg cone is equally likely, so the
bearing's standard deviation is 30 deg / sqrt(12) (a uniform distribution of that width).

The buffer keeps the points of the last ``length_m`` of travel and ``turn_rad`` of turning,
each stored in the odometry frame with the odometry pose it was taken at. Expressed in the
current base frame, an old point also carries the odometry drift accumulated since it was
taken (the growth of the dead-reckoning covariance over that interval, mapped to the point).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from pydantic import Field

from sim import geometry as geo
from sim.strict import StrictModel


class ScanConfig(StrictModel):
    """How many sonar points the buffer keeps and how uncertain each is."""

    length_m: float = Field(3.0, gt=0, description="travel covered by the buffer")
    turn_rad: float = Field(2 * math.pi + 0.5, gt=0, description="turning covered by the buffer")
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
    idx = np.nonzero(np.isfinite(ranges))[0]
    r = ranges[idx]
    c, s = np.cos(sonar_yaw[idx]), np.sin(sonar_yaw[idx])
    pts = sonar_xy[idx] + r[:, None] * np.column_stack([c, s])
    sigma_across = r * math.radians(cone_full_angle_deg) / math.sqrt(12.0)
    along = np.stack([c, s], axis=1)
    across = np.stack([-s, c], axis=1)
    cov = (
        sigma_range_m**2 * along[:, :, None] * along[:, None, :]
        + (sigma_across**2)[:, None, None] * across[:, :, None] * across[:, None, :]
    )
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
        while self._entries and (
            self._travelled - self._entries[0].travelled > self.cfg.length_m
            or self._turned - self._entries[0].turned > self.cfg.turn_rad
            or len(self) > self.cfg.max_points
        ):
            self._n_points -= len(self._entries.popleft().pts_odom)
        self._readings += 1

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
        inv = geo.inverse(odom_pose)
        R_now = geo.rot2(-odom_pose[2])
        st = self._stacked = _Stacked.update(self._stacked, self._entries)
        order = np.repeat(np.arange(len(st.counts)), st.counts)
        # Per point: the capture pose and covariance of its reading.
        cap_pose = st.pose[order]
        cap_cov = st.cov[order]
        sonar = st.sonar
        pts = geo.transform_points(inv, st.pts_odom)
        capture = geo.transform_poses(inv, cap_pose)  # capture base frames, current base frame
        c, s = np.cos(capture[:, 2]), np.sin(capture[:, 2])
        R = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)
        cov = R @ st.cov_base @ R.transpose(0, 2, 1)
        # Drift since capture: its position part rotated into the current base frame, and
        # its heading part, which turns the old points about the robot's current position
        # (an error in the relative heading rotates them about it).
        d_cov = np.asarray(odom_cov)[None] - cap_cov
        d_pos = R_now[None] @ d_cov[:, :2, :2] @ R_now.T[None]
        var_th = np.maximum(d_cov[:, 2, 2], 0.0)
        perp = np.column_stack([-pts[:, 1], pts[:, 0]])
        cov = cov + d_pos + var_th[:, None, None] * perp[:, :, None] * perp[:, None, :]
        sensor_xy = np.column_stack(
            [
                capture[:, 0] + c * self._xy[sonar, 0] - s * self._xy[sonar, 1],
                capture[:, 1] + s * self._xy[sonar, 0] + c * self._xy[sonar, 1],
            ]
        )
        return BufferPoints(
            pts,
            cov,
            order,
            sonar,
            sensor_xy,
            capture[:, 2] + self._yaw[sonar],
            st.ranges,
            d_pos,
            var_th,
            self._readings - 1 - st.reading[order],
        )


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
