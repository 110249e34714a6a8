"""Missions as data: the steps a scene's missions are made of (part of the scene format).

A mission is an optional list of bootstrap behaviours, run from the start before the room
frame F0 is known, and a list of steps run in F0: goal names (shorthand), goals with their
tolerances, waypoints to pass through, doorways to cross, scan turns, turns, wall approaches
and wall following.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field

from sim.strict import StrictModel

PositiveFloat = Annotated[float, Field(gt=0)]


class GoalStep(StrictModel):
    """Drive to a named goal; tolerances and timeout default to the run configuration's."""

    goal: str
    tolerance_m: PositiveFloat | None = None
    tolerance_deg: PositiveFloat | None = None
    timeout_s: PositiveFloat | None = None


class ViaStep(StrictModel):
    """Pass through a named waypoint (the scene's ``waypoints_f0``): done once within
    ``tolerance_m`` of it, whatever the heading. A route choice, not a goal: the robot does not
    stop there, and the goal figures do not count it."""

    via: str
    tolerance_m: PositiveFloat = 0.25
    timeout_s: PositiveFloat | None = None


class DoorStep(StrictModel):
    """Cross a named doorway from the side the robot is on (the navigator skips the step when
    the next goal lies on that side already, as after a step given up)."""

    door: str
    timeout_s: PositiveFloat | None = None


class ScanStep(StrictModel):
    """Turn in place (a full turn by default) to gather sonar points."""

    scan_deg: float = 360.0


class WallFollowStep(StrictModel):
    """Follow the wall on one side at a set distance for a length of travel (or to the first
    corner with ``until_corner``)."""

    wall_follow: Literal["left", "right"]
    distance_m: PositiveFloat = 0.4
    length_m: PositiveFloat = 3.0
    until_corner: bool = False
    timeout_s: PositiveFloat | None = None


class TurnStep(StrictModel):
    """Turn in place by an angle (positive = counter-clockwise)."""

    turn_deg: float


class ApproachWallStep(StrictModel):
    """Drive straight ahead until the front sonars see something this close."""

    approach_wall_m: PositiveFloat
    timeout_s: PositiveFloat | None = None


MissionStep = (
    str | GoalStep | ViaStep | DoorStep | ScanStep | WallFollowStep | TurnStep | ApproachWallStep
)
BootstrapStep = ScanStep | WallFollowStep | TurnStep | ApproachWallStep


class Mission(StrictModel):
    """A named sequence of steps: goal names (shorthand), goals, waypoints, doors, scans, turns,
    wall approaches and wall following."""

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
