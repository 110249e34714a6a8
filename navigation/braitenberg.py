"""Braitenberg obstacle avoidance, as in the practical (eq. 2.3).

    (phi_dot_L, phi_dot_R)^T = W (1 - s / s_max)

added to the wheel speeds of the goal controller. W is 2 x 16 (one column per sonar, US1..US16).
The activation of sonar i is clipped to [0, 1]; a missing echo (``inf``) counts as ``s_max``
(activation 0). ``s_max`` must be a real influence distance: the sonar's range (1 m) or less;
with the 5 m placeholder of the Matlab client every echo of a 1 m cone would give an
activation above 0.8. An optional saturation distance ``s_sat`` makes everything closer count
as fully active, as the stock CoppeliaSim script does: activation = 1 - (max(s, s_sat) - s_sat)
/ (s_max - s_sat).
"""

from __future__ import annotations

import numpy as np
from pydantic import Field, field_validator, model_validator

from sim.strict import StrictModel

# CoppeliaSim's stock Pioneer script (facts, section 5): only the eight front sonars act.
STOCK_LEFT = (-0.2, -0.4, -0.6, -0.8, -1.0, -1.2, -1.4, -1.6) + (0.0,) * 8
STOCK_RIGHT = (-1.6, -1.4, -1.2, -1.0, -0.8, -0.6, -0.4, -0.2) + (0.0,) * 8

# Our default for the whole ring, in rad/s per unit activation. A front-half sonar (US1-US8)
# turns the robot away from its echo: on the left (US1-US3) it speeds up the left wheel and
# slows the right one; the two front sonars (US4, US5) also brake both wheels. A rear-half
# sonar (US9-US16) pushes forwards and turns towards its own side, which swings the rear away
# from the echo; this matters when the goal controller drives backwards.
ALL16_LEFT = (1.0, 1.5, 2.0, -3.0, -5.0, -4.0, -3.0, -2.0, 1.0, 1.0, 2.0, 3.0, 2.0, 1.0, 0.5, 0.5)
ALL16_RIGHT = (-2.0, -3.0, -4.0, -5.0, -3.0, 2.0, 1.5, 1.0, 0.5, 0.5, 1.0, 2.0, 3.0, 2.0, 1.0, 1.0)

PRESETS = {
    "coppeliasim": {"left": STOCK_LEFT, "right": STOCK_RIGHT, "s_max_m": 0.5, "s_sat_m": 0.2},
    "all16": {"left": ALL16_LEFT, "right": ALL16_RIGHT, "s_max_m": 0.6, "s_sat_m": 0.1},
}


class BraitenbergConfig(StrictModel):
    """W as two rows of 16 weights [rad/s], and the distances of the activation [m]."""

    preset: str = "all16"
    left: tuple[float, ...] = Field(description="row of W for the left wheel")
    right: tuple[float, ...] = Field(description="row of W for the right wheel")
    s_max_m: float = Field(gt=0, le=5.0, description="influence distance (activation 0 beyond)")
    s_sat_m: float = Field(0.0, ge=0, description="full activation below this distance")

    @model_validator(mode="before")
    @classmethod
    def _fill_from_preset(cls, data):
        if isinstance(data, dict):
            preset = data.get("preset", "all16")
            if preset in PRESETS:
                data = {**PRESETS[preset], **data}
        return data

    @field_validator("preset")
    @classmethod
    def _known(cls, v: str) -> str:
        if v not in PRESETS:
            raise ValueError(f"unknown preset '{v}' (known: {', '.join(PRESETS)})")
        return v

    @model_validator(mode="after")
    def _shape(self) -> BraitenbergConfig:
        if len(self.left) != len(self.right):
            raise ValueError("left and right rows of W must have the same length")
        if self.s_sat_m >= self.s_max_m:
            raise ValueError("s_sat_m must be smaller than s_max_m")
        return self

    @property
    def W(self) -> np.ndarray:
        return np.array([self.left, self.right], dtype=float)


def activation(ranges: np.ndarray, s_max: float, s_sat: float = 0.0) -> np.ndarray:
    """1 - (s - s_sat) / (s_max - s_sat), clipped to [0, 1]; ``inf`` (no echo) gives 0."""
    s = np.minimum(np.asarray(ranges, dtype=float), s_max)
    return np.clip(1.0 - (np.maximum(s, s_sat) - s_sat) / (s_max - s_sat), 0.0, 1.0)


class Braitenberg:
    """Wheel-speed corrections ``W @ activation(s)`` [rad/s] for 16 sonar readings."""

    def __init__(self, cfg: BraitenbergConfig, n_sonars: int = 16):
        if len(cfg.left) != n_sonars:
            raise ValueError(f"W has {len(cfg.left)} columns for {n_sonars} sonars")
        self.cfg = cfg
        self._W = cfg.W

    def __call__(self, ranges: np.ndarray) -> np.ndarray:
        return self._W @ activation(ranges, self.cfg.s_max_m, self.cfg.s_sat_m)
