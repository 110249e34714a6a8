"""Sonar ring model: CoppeliaSim's "exact" cone proximity sensor, vectorised, plus noise.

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
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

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
    """Segments prepared for ``cone_ranges``: starts A, vectors D, unit normals N (K, 2) and
    the per-segment products it needs (K,). Built once per broad-phase cell."""

    a_t: np.ndarray  # (2, K) starts, transposed for the matrix products
    d_t: np.ndarray  # (2, K) segment vectors
    n_t: np.ndarray  # (2, K) unit normals (either side)
    ad: np.ndarray  # A . D
    inv_len2: np.ndarray  # 1 / |D|^2
    na: np.ndarray  # N . A

    @classmethod
    def from_arrays(cls, a: np.ndarray, d: np.ndarray, n: np.ndarray) -> SegmentBatch:
        return cls(
            a_t=np.ascontiguousarray(a.T),
            d_t=np.ascontiguousarray(d.T),
            n_t=np.ascontiguousarray(n.T),
            ad=np.einsum("ij,ij->i", a, d),
            inv_len2=1.0 / np.einsum("ij,ij->i", d, d),
            na=np.einsum("ij,ij->i", n, a),
        )

    def __len__(self) -> int:
        return self.ad.shape[0]


def cone_ranges(
    sensor_xy: np.ndarray,
    sensor_yaw: np.ndarray,
    seg: SegmentBatch,
    half_angle: float,
    cos_incidence: float,
    range_max: float,
) -> np.ndarray:
    """Noise-free cone readings before the minimum-range rule.

    Args:
        sensor_xy: sensor positions (S, 2) [m], world frame.
        sensor_yaw: beam directions (S,) [rad], world frame.
        seg: the candidate surface segments (both faces are detected).
        half_angle: cone half-angle [rad] (< pi/2); cos_incidence: cos of the incidence limit.
        range_max: cone length [m].

    Returns:
        Distance of the closest qualifying surface point per sensor (S,) [m], ``inf`` if none.
    """
    n_s = len(sensor_xy)
    if len(seg) == 0:
        return np.full(n_s, np.inf)
    # The cone is {q : e . q <= 0} for the outward normals e of its two edges (rows: S left
    # edges, then S right edges); together they also exclude the half-plane behind the sensor.
    left, right = sensor_yaw + half_angle, sensor_yaw - half_angle
    e = np.empty((2 * n_s, 2))
    e[:n_s, 0], e[:n_s, 1] = -np.sin(left), np.cos(left)
    e[n_s:, 0], e[n_s:, 1] = np.sin(right), -np.cos(right)
    s2 = np.concatenate([sensor_xy, sensor_xy])
    # Constraint e . (A - s) + t e . D <= 0 for the segment point A + t D.
    neg_c0 = (e[:, 0] * s2[:, 0] + e[:, 1] * s2[:, 1])[:, None] - e @ seg.a_t
    cd = e @ seg.d_t
    cd[cd == 0.0] = 1e-300  # parallel to a cone edge: the sign of c0 decides, as it should
    t = neg_c0 / cd
    lo = np.where(cd < 0.0, t, 0.0)
    hi = np.where(cd > 0.0, t, 1.0)
    t_lo = np.maximum(np.maximum(lo[:n_s], lo[n_s:]), 0.0)
    t_hi = np.minimum(np.minimum(hi[:n_s], hi[n_s:]), 1.0)
    # Closest point of the line to the sensor, clamped into the cone interval.
    sd = sensor_xy @ seg.d_t
    t_star = np.minimum(np.maximum((sd - seg.ad) * seg.inv_len2, t_lo), t_hi)
    px = seg.a_t[0] + t_star * seg.d_t[0] - sensor_xy[:, 0, None]
    py = seg.a_t[1] + t_star * seg.d_t[1] - sensor_xy[:, 1, None]
    dist2 = px * px + py * py
    h = seg.na - sensor_xy @ seg.n_t  # signed perpendicular distance of the sensor to each line
    ok = (t_lo <= t_hi) & (dist2 <= range_max * range_max)
    ok &= dist2 * (cos_incidence * cos_incidence) <= h * h * (1.0 + 1e-12)
    return np.sqrt(np.min(dist2, axis=1, initial=np.inf, where=ok))


class SonarModel:
    """The ring of a robot in a scene: geometry precomputed once, noise from a Generator."""

    def __init__(self, cfg: SonarConfig, segments, grid=None):
        """``segments``: a ``sim.compiled.Segments``; ``grid``: an optional
        ``sim.compiled.SegmentGrid`` built with at least the ring's reach as radius."""
        self.cfg = cfg
        self._half = math.radians(cfg.cone_half_angle_deg)
        self._cos_inc = math.cos(math.radians(cfg.incidence_max_deg))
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

    def exact(self, sensor_xy: np.ndarray, sensor_yaw: np.ndarray, base_xy=None) -> np.ndarray:
        """Noise-free readings (S,) [m] for sensors at world poses; ``inf`` = no echo.

        ``base_xy`` is the robot position used for the broad phase (default: the first sensor).
        """
        bx, by = (sensor_xy[0] if base_xy is None else base_xy)[:2]
        batch = self._candidates(float(bx), float(by))
        r = cone_ranges(
            sensor_xy, sensor_yaw, batch, self._half, self._cos_inc, self.cfg.range_max_m
        )
        r[r < self.cfg.range_min_m] = np.inf
        return r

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
