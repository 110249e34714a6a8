"""A mission: an ordered list of goal postures driven one after the other.

The sequencer takes a pose estimate each control period and returns the twist to apply, plus
the events of that period (goal reached, goal timed out, mission complete). It knows nothing of
where the pose comes from (true pose, odometry or a filter).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from navigation.posture import PostureConfig, PostureController


@dataclass(frozen=True)
class GoalSpec:
    """A goal posture ``[x, y, theta]`` (in the frame of the poses given to the sequencer)."""

    name: str
    pose: np.ndarray
    timeout_s: float


@dataclass
class GoalOutcome:
    name: str
    status: str = "pending"  # pending | active | reached | timeout
    t_start: float = math.nan
    t_end: float = math.nan
    final_distance_m: float = math.nan
    final_heading_error_deg: float = math.nan


@dataclass(frozen=True)
class Event:
    t: float
    kind: str  # goal_reached | goal_timeout | mission_complete
    text: str
    level: str = "INFO"


@dataclass
class Command:
    v: float
    omega: float
    goal_distance: float
    events: list[Event] = field(default_factory=list)


class GoalSequencer:
    """Drives through ``goals`` with a posture controller; ``done`` once all are settled."""

    def __init__(self, goals: list[GoalSpec], cfg: PostureConfig, control_offset_m: float):
        self.goals = goals
        self.outcomes = [GoalOutcome(g.name) for g in goals]
        self.controller = PostureController(cfg, control_offset_m)
        self.index = -1

    @property
    def done(self) -> bool:
        return self.index >= len(self.goals)

    @property
    def current(self) -> GoalSpec | None:
        return self.goals[self.index] if 0 <= self.index < len(self.goals) else None

    def _advance(self, t: float, events: list[Event]) -> None:
        self.index += 1
        if self.done:
            n_ok = sum(o.status == "reached" for o in self.outcomes)
            events.append(
                Event(t, "mission_complete", f"mission complete: {n_ok}/{len(self.goals)} reached")
            )
            return
        goal = self.goals[self.index]
        self.controller.set_goal(goal.pose)
        self.outcomes[self.index].status = "active"
        self.outcomes[self.index].t_start = t

    def update(self, pose: np.ndarray, t: float) -> Command:
        events: list[Event] = []
        if self.index < 0:
            self._advance(t, events)
        while not self.done:
            goal, outcome = self.goals[self.index], self.outcomes[self.index]
            out = self.controller(pose)
            outcome.final_distance_m = out.rho
            outcome.final_heading_error_deg = math.degrees(out.heading_error)
            if out.reached:
                outcome.status, outcome.t_end = "reached", t
                events.append(
                    Event(
                        t,
                        "goal_reached",
                        f"goal '{goal.name}' reached after "
                        f"{t - outcome.t_start:.1f} s (error {100 * out.rho:.1f} cm, "
                        f"{abs(outcome.final_heading_error_deg):.1f} deg)",
                    )
                )
            elif t - outcome.t_start > goal.timeout_s:
                outcome.status, outcome.t_end = "timeout", t
                events.append(
                    Event(
                        t,
                        "goal_timeout",
                        f"goal '{goal.name}' timed out after "
                        f"{goal.timeout_s:.0f} s, {out.rho:.2f} m away",
                        "WARN",
                    )
                )
            else:
                return Command(out.v, out.omega, out.rho, events)
            self._advance(t, events)
        return Command(0.0, 0.0, math.nan, events)
