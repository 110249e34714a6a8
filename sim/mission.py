"""Missions as data: the steps a scene's missions are made of (part of the scene format).

A mission is an optional list of bootstrap behaviours, run from the start before the room
frame F0 is known, and a list of steps run in F0: goal names (shorthand), goals with their
tolerances, doorways to cross, scan turns, turns, wall approaches and wall following.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


PositiveFloat = Annotated[float, Field(gt=0)]


class GoalStep(_Strict):
    """Drive to a named goal; tolerances and timeout default to the run configuration's."""

    goal: str
    tolerance_m: PositiveFloat | None = None
    tolerance_deg: PositiveFloat | None = None
    timeout_s: PositiveFloat | None = None


class DoorStep(_Strict):
    """Cross a named doorway from the side the robot is on."""

    door: str
    timeout_s: PositiveFloat | None = None


class ScanStep(_Strict):
    """Turn in place (a full turn by default) to gather sonar points."""

    scan_deg: float = 360.0


class WallFollowStep(_Strict):
    """Follow the wall on one side at a set distance for a length of travel (or to the first
    corner with ``until_corner``)."""

    wall_follow: Literal["left", "right"]
    distance_m: PositiveFloat = 0.4
    length_m: PositiveFloat = 3.0
    until_corner: bool = False
    timeout_s: PositiveFloat | None = None


class TurnStep(_Strict):
    """Turn in place by an angle (positive = counter-clockwise)."""

    turn_deg: float


class ApproachWallStep(_Strict):
    """Drive straight ahead until the front sonars see something this close."""

    approach_wall_m: PositiveFloat
    timeout_s: PositiveFloat | None = None


MissionStep = str | GoalStep | DoorStep | ScanStep | WallFollowStep | TurnStep | ApproachWallStep
BootstrapStep = ScanStep | WallFollowStep | TurnStep | ApproachWallStep


class Mission(_Strict):
    """A named sequence of steps: goal names (shorthand), goals, doors, scans, wall following."""

    name: str
    description: str = ""
    bootstrap: list[BootstrapStep] = Field(
        default_factory=list,
        description="behaviours run from the start, before F0 is known, until the corner of "
        "F0 is found; without them the start pose is taken as known in F0",
    )
    steps: list[MissionStep] = Field(min_length=1)

    def normalised_steps(self) -> list:
        return [GoalStep(goal=s) if isinstance(s, str) else s for s in self.steps]
