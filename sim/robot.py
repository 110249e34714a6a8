"""Robot description: the Pioneer P3-DX of the advRob scene as data.

Frames: ``base`` is the robot's reported reference point (CoppeliaSim's ``Pioneer_p3dx``
origin), x forward, y left. The wheel axle centre lies ``axle_offset_m`` *ahead* of it.
All numbers of the preset come from ``shared/reference/advrob_facts.md`` (section 1 and 2).
"""

from __future__ import annotations

import math
from functools import cached_property

import numpy as np
from pydantic import Field, field_validator

from sim.strict import StrictModel

# The 16 sonar poses of the advRob model, in the base frame: x [m], y [m], beam yaw [deg].
# US1 is the front-left sensor; numbering runs clockwise seen from above (facts, section 2).
P3DX_SONAR_POSES = (
    (0.1064, 0.1382, 90.0),
    (0.1554, 0.1251, 50.0),
    (0.1906, 0.0831, 30.0),
    (0.2092, 0.0273, 10.0),
    (0.2092, -0.0273, -10.0),
    (0.1906, -0.0785, -30.0),
    (0.1555, -0.1202, -50.0),
    (0.1064, -0.1381, -90.0),
    (-0.1103, -0.1382, -90.0),
    (-0.1595, -0.1202, -130.0),
    (-0.1946, -0.0785, -150.0),
    (-0.2132, -0.0273, -170.0),
    (-0.2132, 0.0273, 170.0),
    (-0.1946, 0.0785, 150.0),
    (-0.1595, 0.1203, 130.0),
    (-0.1103, 0.1382, 90.0),
)

# Encoder of the real robot (handout, section 2.1.1): 500 ticks per motor turn, 38.3:1 gear.
P3DX_ENCODER_TICKS_PER_WHEEL_REV = round(500 * 38.3)  # 19150 counts per wheel turn


class SonarPose(StrictModel):
    """One transducer: position in the base frame [m] and beam yaw [deg] from base +x."""

    x: float
    y: float
    yaw_deg: float


class RobotSpec(StrictModel):
    """Geometry and actuation limits of a differential-drive robot with a sonar ring."""

    name: str = "pioneer_p3dx"
    wheel_radius_m: float = Field(0.0975, gt=0)
    track_m: float = Field(0.331, gt=0, description="full distance between the wheel contacts")
    max_wheel_speed_rad_s: float = Field(12.0, gt=0)
    axle_offset_m: float = Field(
        0.0445, description="how far the axle centre lies ahead of the reference point"
    )
    footprint_m: tuple[float, float] = Field(
        (0.519, 0.415), description="collision box (length x, width y) centred on the base"
    )
    sonars: tuple[SonarPose, ...] = tuple(
        SonarPose(x=x, y=y, yaw_deg=a) for x, y, a in P3DX_SONAR_POSES
    )

    @field_validator("footprint_m")
    @classmethod
    def _positive_footprint(cls, v: tuple[float, float]) -> tuple[float, float]:
        if v[0] <= 0 or v[1] <= 0:
            raise ValueError("footprint sizes must be > 0")
        return v

    @cached_property
    def sonar_xy(self) -> np.ndarray:
        """Sensor positions in the base frame, (S, 2) [m]."""
        return np.array([[s.x, s.y] for s in self.sonars], dtype=float)

    @cached_property
    def sonar_yaw(self) -> np.ndarray:
        """Beam yaws in the base frame, (S,) [rad]."""
        return np.radians([s.yaw_deg for s in self.sonars])

    @property
    def n_sonars(self) -> int:
        return len(self.sonars)

    @property
    def footprint_radius_m(self) -> float:
        """Radius of the circle around the base that contains the footprint."""
        return 0.5 * math.hypot(*self.footprint_m)

    @property
    def sensing_radius_m(self) -> float:
        """Largest distance of a sonar from the base origin [m]."""
        return float(np.max(np.hypot(self.sonar_xy[:, 0], self.sonar_xy[:, 1])))

    def footprint_polygon(self) -> np.ndarray:
        """Footprint corners in the base frame, counter-clockwise (4, 2)."""
        hx, hy = 0.5 * self.footprint_m[0], 0.5 * self.footprint_m[1]
        return np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])

    @property
    def max_speed_m_s(self) -> float:
        """Top linear speed with both wheels at the limit [m/s]."""
        return self.max_wheel_speed_rad_s * self.wheel_radius_m


def p3dx() -> RobotSpec:
    """The advRob Pioneer P3-DX (wheel radius 0.0975 m, track 0.331 m, 16 sonars)."""
    return RobotSpec()
