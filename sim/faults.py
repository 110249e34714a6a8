"""Faults the built-in simulator can inject, all off by default.

Sensor faults (per reading, after the range noise; lost echoes are the sonar's own
``sim.sonar.dropout_prob``, e.g. 0.3 for 30 % dropouts):

* ``spurious_prob``: the reading is replaced by a short false echo, uniform between the
  sonar's minimum range and ``spurious_max_m`` (a reflection off the floor, a passer-by);
* ``crosstalk_prob``: the sonar hears its neighbour's ping and reports the neighbour's range
  (US k takes US k-1 or US k+1 of the same ring half, with equal chance).

Drive faults (on the true motion, so the encoders do not see them):

* ``slip_bursts``: from ``t_s`` for ``duration_s`` each wheel rolls ``1 + left`` /
  ``1 + right`` times the distance its encoder measures (±10 % for 2 s: a slippery patch);
* ``encoder_glitches``: at ``t_s`` one encoder's count jumps by ``jump_rad`` and keeps the
  offset (a missed or doubled pulse train);
* ``kidnaps``: at ``t_s`` the robot is carried ``distance_m`` along ``direction_deg`` (relative
  to its heading) and turned by ``turn_deg``, the wheels standing still; if that pose touches an
  obstacle, the direction is tried in 45 deg steps around the circle, then the pose is kept.

Random draws come from the simulator's generator, and only for faults that are switched on,
so a run without faults draws exactly what it drew before faults existed.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field

from sim.strict import StrictModel


class SlipBurst(StrictModel):
    t_s: float = Field(ge=0)
    duration_s: float = Field(2.0, gt=0)
    left: float = Field(0.1, gt=-1, lt=1, description="true / measured distance - 1, left wheel")
    right: float = Field(-0.1, gt=-1, lt=1)


class EncoderGlitch(StrictModel):
    t_s: float = Field(ge=0)
    wheel: str = Field("left", pattern="^(left|right)$")
    jump_rad: float = Field(1.0, description="the count jumps by this angle [rad]")


class Kidnap(StrictModel):
    t_s: float = Field(ge=0)
    distance_m: float = Field(0.5, ge=0)
    direction_deg: float = Field(0.0, description="relative to the heading, first choice")
    turn_deg: float = Field(20.0)


class FaultConfig(StrictModel):
    spurious_prob: float = Field(0.0, ge=0, le=1)
    spurious_max_m: float = Field(0.5, gt=0, description="false echoes lie below this [m]")
    crosstalk_prob: float = Field(0.0, ge=0, le=1)
    slip_bursts: list[SlipBurst] = Field(default_factory=list)
    encoder_glitches: list[EncoderGlitch] = Field(default_factory=list)
    kidnaps: list[Kidnap] = Field(default_factory=list)

    @property
    def sensor(self) -> bool:
        return bool(self.spurious_prob or self.crosstalk_prob)


# Neighbours of each sonar within its half of the ring (US1-8 front, US9-16 rear; 0-based).
_NEIGHBOURS = [
    [k + d for d in (-1, 1) if (k + d) // 8 == k // 8 and 0 <= k + d < 16] for k in range(16)
]


def corrupt_ranges(
    ranges: np.ndarray, cfg: FaultConfig, range_min: float, rng: np.random.Generator
) -> np.ndarray:
    """Apply the sensor faults to one reading of the ring (S,)."""
    r = ranges.copy()
    n = len(r)
    if cfg.crosstalk_prob > 0.0:
        hit = rng.random(n) < cfg.crosstalk_prob
        pick = rng.random(n)
        for k in np.nonzero(hit)[0]:
            nb = _NEIGHBOURS[k] if n == 16 else [j for j in (k - 1, k + 1) if 0 <= j < n]
            r[k] = ranges[nb[min(int(pick[k] * len(nb)), len(nb) - 1)]]
    if cfg.spurious_prob > 0.0:
        fake = rng.random(n) < cfg.spurious_prob
        values = rng.uniform(range_min, max(cfg.spurious_max_m, range_min), n)
        r[fake] = values[fake]
    return r


def slip_factors(cfg: FaultConfig, t: float) -> tuple[float, float]:
    """(left, right) true / measured distance at time ``t`` [s]."""
    left = right = 1.0
    for b in cfg.slip_bursts:
        if b.t_s <= t < b.t_s + b.duration_s:
            left, right = left * (1.0 + b.left), right * (1.0 + b.right)
    return left, right


def encoder_offsets(cfg: FaultConfig, t: float) -> np.ndarray:
    """Offsets [rad] of the (left, right) encoder counts at time ``t``."""
    off = np.zeros(2)
    for g in cfg.encoder_glitches:
        if t >= g.t_s:
            off[0 if g.wheel == "left" else 1] += g.jump_rad
    return off


def kidnapped_pose(pose: np.ndarray, k: Kidnap, is_free) -> np.ndarray:
    """Where kidnap ``k`` puts the robot from ``pose``: the first free pose of the directions
    tried (``is_free(pose) -> bool``), else ``pose`` turned in place."""
    for step in range(8):
        a = pose[2] + math.radians(k.direction_deg + 45.0 * step)
        cand = np.array(
            [
                pose[0] + k.distance_m * math.cos(a),
                pose[1] + k.distance_m * math.sin(a),
                math.remainder(pose[2] + math.radians(k.turn_deg), 2 * math.pi),
            ]
        )
        if is_free(cand):
            return cand
    return np.array(
        [pose[0], pose[1], math.remainder(pose[2] + math.radians(k.turn_deg), 2 * math.pi)]
    )
