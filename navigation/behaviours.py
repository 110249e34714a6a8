"""Behaviours: small controllers that own the robot for a while and say when they are done.

Each behaviour gets the pose estimate, the 16 sonar ranges and the time, and returns a twist
(v, omega) of the axle centre plus its status. Indices below are 0-based (US1 is index 0).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from navigation.doorfix import DoorModel, pose_fix
from sim.geometry import wrap_angle

# Sonar indices of the P3-DX ring (0-based): side pairs at +/-90 deg, front, diagonals.
LEFT_FRONT, LEFT_REAR = 0, 15  # US1, US16 at +90 deg
RIGHT_FRONT, RIGHT_REAR = 7, 8  # US8, US9 at -90 deg
FRONT = (2, 3, 4, 5)  # US3..US6: +30, +10, -10, -30 deg
CENTRE = (3, 4)  # US4, US5: +10, -10 deg
REAR = (9, 10, 11, 12, 13, 14)  # US10..US15: -130 ... +130 deg
LEFT_DIAG, RIGHT_DIAG = 1, 6  # US2 (+50 deg), US7 (-50 deg)


@dataclass
class Output:
    v: float
    omega: float
    done: bool = False
    events: list[tuple[str, str]] = field(default_factory=list)  # (kind, text)
    # A position (2,) or pose (3,) measured from the sonars alone, with its covariance, in the
    # frame of the poses (DoorPass.fix between the posts, the approach fix before them).
    fix: tuple[np.ndarray, np.ndarray] | None = None


class ScanTurn:
    """Turn in place by ``angle_rad`` (a full turn by default) to gather sonar points."""

    def __init__(self, angle_rad: float = 2 * math.pi, omega: float = 0.8):
        self.remaining = abs(angle_rad)
        self.sign = 1.0 if angle_rad >= 0 else -1.0
        self.omega = abs(omega)
        self._last: float | None = None

    def update(self, pose: np.ndarray, ranges: np.ndarray, t: float) -> Output:
        if self._last is not None:
            self.remaining -= abs(wrap_angle(float(pose[2] - self._last)))
        self._last = float(pose[2])
        if self.remaining <= 0.0:
            return Output(0.0, 0.0, True, [("scan_done", "scan turn done")])
        # Slow down over the last 0.3 rad so that the turn ends where it should.
        w = self.omega * min(1.0, max(0.25, self.remaining / 0.3))
        return Output(0.0, self.sign * w)


class WallFollow:
    """Follow a wall on ``side`` ("left" or "right") at ``distance_m`` from the robot's side.

    The wall's distance and angle come from the two side sonars (front and rear, 0.217 m
    apart). A front echo closer than ``distance_m`` + half the body length means a concave
    corner: turn away in place. Losing both side echoes after having the wall means a convex
    corner: arc round it. Done after ``length_m`` of travel, or at the first corner if
    ``stop_at_corner``.
    """

    def __init__(
        self,
        side: str,
        distance_m: float,
        length_m: float,
        sonar_xy: np.ndarray,
        speed: float = 0.25,
        stop_at_corner: bool = False,
        confirm_steps: int = 1,
    ):
        if side not in ("left", "right"):
            raise ValueError(f"side must be 'left' or 'right', got {side!r}")
        self.s = 1.0 if side == "left" else -1.0
        self.side = side
        self.d_set = distance_m
        self.length = length_m
        self.speed = speed
        self.stop_at_corner = stop_at_corner
        front_i, rear_i = (LEFT_FRONT, LEFT_REAR) if side == "left" else (RIGHT_FRONT, RIGHT_REAR)
        self._fi, self._ri = front_i, rear_i
        self._base = float(sonar_xy[front_i, 0] - sonar_xy[rear_i, 0])
        self._y_off = float(abs(sonar_xy[front_i, 1]))
        self._travelled = 0.0
        self._last_xy: np.ndarray | None = None
        self._had_wall = False
        self._state = "follow"
        self.corners: list[str] = []
        self._concave = Confirm(confirm_steps)  # a front echo that close, confirmed
        self._lost = Confirm(confirm_steps)  # both side echoes gone, confirmed

    def wall_estimate(self, ranges: np.ndarray) -> tuple[float, float] | None:
        """(distance of the robot's side to the wall [m], wall angle vs heading [rad])."""
        f, r = ranges[self._fi], ranges[self._ri]
        if not (math.isfinite(f) and math.isfinite(r)):
            return None
        angle = math.atan2(f - r, self._base)  # > 0: the wall diverges ahead
        dist = 0.5 * (f + r) * math.cos(angle) + self._y_off - 0.2075
        return dist, angle

    def update(self, pose: np.ndarray, ranges: np.ndarray, t: float) -> Output:
        if self._last_xy is not None:
            self._travelled += float(np.hypot(*(pose[:2] - self._last_xy)))
        self._last_xy = pose[:2].copy()
        events: list[tuple[str, str]] = []
        if self._travelled >= self.length:
            return Output(
                0.0, 0.0, True, [("wall_follow_done", f"followed {self._travelled:.1f} m")]
            )
        front = float(np.min(ranges[list(FRONT)]))
        estimate = self.wall_estimate(ranges)
        lost = self._lost(estimate is None)
        if self._concave(front < self.d_set + 0.05):
            if self._state != "concave":
                self.corners.append("concave")
                events.append(("corner", f"concave corner on the {self.side}"))
                self._state = "concave"
                if self.stop_at_corner:
                    return Output(0.0, 0.0, True, events)
            return Output(0.0, -self.s * 0.6, False, events)
        if estimate is None and self._had_wall and self._state == "follow" and not lost:
            return self._last_follow  # the side echoes are gone, not yet for long: carry on
        if estimate is None:
            if self._had_wall and self._state == "follow":
                self.corners.append("convex")
                events.append(("corner", f"convex corner on the {self.side}"))
                self._state = "convex"
                if self.stop_at_corner:
                    return Output(0.0, 0.0, True, events)
            # Arc towards the wall side: round a convex corner, or find a wall at all.
            radius = self.d_set + 0.2
            return Output(0.6 * self.speed, self.s * 0.6 * self.speed / radius, False, events)
        self._had_wall = True
        self._state = "follow"
        dist, angle = estimate
        # Steer to cancel the distance error and the relative angle of the wall.
        omega = self.s * (2.0 * (dist - self.d_set) + 1.5 * angle)
        omega = float(np.clip(omega, -1.0, 1.0))
        self._last_follow = Output(self.speed * (1.0 - min(0.6, abs(angle))), omega, False)
        return Output(self._last_follow.v, omega, False, events)


class Confirm:
    """True once a condition has held ``n`` calls in a row (a sonar trigger that one false
    echo or one lost echo cannot fire)."""

    def __init__(self, n: int = 1):
        self.n, self.count = n, 0

    def __call__(self, condition: bool) -> bool:
        self.count = self.count + 1 if condition else 0
        return self.count >= self.n


def door_frame(opening: np.ndarray, side: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The centre of a doorway's ``opening`` (its two ends) and its unit normal pointing from
    the point ``side`` through the doorway."""
    p0, p1 = np.asarray(opening, dtype=float)
    center = 0.5 * (p0 + p1)
    along = (p1 - p0) / np.linalg.norm(p1 - p0)
    normal = np.array([-along[1], along[0]])
    if float(normal @ (side - center)) > 0:
        normal = -normal
    return center, normal


class DoorPass:
    """Cross a doorway: reach a staging pose in front of it, then drive through on its centre
    line, correcting the lateral error from the pose and, between the posts, from the side
    sonars (which see both posts when centred).

    A crossing that an estimate off by more than the clearance sends at a post or a door leaf
    is blocked before the doorway: something close ahead of the front sonars, or no progress
    along the centre line. The robot then backs off (phase ``retreat``) to the staging
    distance, or ``retreat_min_m`` behind where it was blocked if that was at or behind the
    staging distance (it would otherwise retry on the spot, the same way), and approaches again,
    with the estimate the failed attempt has usually corrected: it saw the post or the leaf up
    close, and an attempt blocked before its approach fix takes it from the retreat's
    readings.

    ``opening``: the two ends of the clear span (same frame as the poses); ``depth``: wall
    thickness. The robot crosses from the side it is on to the other side.
    """

    def __init__(
        self,
        opening: np.ndarray,
        depth: float,
        pose: np.ndarray,
        staging_m: float = 1.2,
        exit_m: float = 0.9,
        speed: float = 0.25,
        sonar_xy: np.ndarray | None = None,
        cone_half_angle_rad: float = math.radians(15.0),
        blocked_m: float = 0.2,
        stall_periods: int = 60,
        fix_window: int = 30,
        fix_at_m: float = 0.45,
        realign_m: float = 0.08,
        confirm_steps: int = 1,
        retreat_min_m: float = 0.3,
        dt: float = 0.05,
    ):
        self.center, normal = door_frame(opening, pose[:2])
        self.normal = normal
        self.heading = math.atan2(normal[1], normal[0])
        p0, p1 = np.asarray(opening, dtype=float)
        self.width = float(np.linalg.norm(p1 - p0))
        self.staging = np.array([*(self.center - staging_m * normal), self.heading])
        self.exit_s = exit_m + 0.5 * depth
        self.speed = speed
        self.depth = depth
        self.staging_m = staging_m
        # approach -> cross -> done, or cross -> retreat -> approach again (the approach is
        # driven by the navigator).
        self.phase = "approach"
        # Confirming an echo ahead costs a period's travel each period: the trigger is moved
        # out by as much, so that a confirmed block comes at ``blocked_m`` as an unconfirmed
        # one does (ten periods at 0.25 m/s are 12 cm, and the body's front corner is 10 cm
        # ahead of the front sonars when the robot is turned 18 deg), though not beyond where
        # the front sonars see the posts of a centred crossing, less 5 cm.
        travel = (confirm_steps - 1) * speed * dt
        self.blocked_m = max(blocked_m, min(blocked_m + travel, 0.5 * self.width - 0.05))
        self.retries = 0
        self.realigning = False  # the last block was the approach fix's lateral error
        self._progress: tuple[float, int] | None = None  # best along-distance, its period
        self._periods = 0
        self._retreat_left = 0
        self._retreat_min = retreat_min_m
        self._retreat_to = -staging_m + 0.1  # along the centre line, where the retreat ends
        self._retreat_fix = False  # the retreat gathers readings for the approach fix
        self._stall_periods = stall_periods
        self._confirm_steps = confirm_steps
        self._ahead = Confirm(confirm_steps)  # a false echo must not block the crossing
        # The approach fix (``navigation.doorfix``): the readings of the current attempt,
        # located once the robot is ``fix_at_m`` before the wall face.
        self.door_pose = np.array([*self.center, self.heading])
        # The doorway's model in the frame ``door_pose`` (set by the caller, which knows the
        # scene's leaves and the ring); None: no approach fix.
        self.model: DoorModel | None = None
        self._window = fix_window
        self._fix_at = fix_at_m
        self.realign_m = realign_m
        self._hist: deque[tuple[np.ndarray, np.ndarray]] = deque(maxlen=fix_window)
        self._located = False  # this attempt's approach fix is done
        self._wait = 0  # periods before an ambiguous window is tried again
        self._check_lateral = False
        # For the sonar fix: the front side sonars' offset ahead of the base point and to the
        # sides, and the cone's half-angle.
        self._front_x = None if sonar_xy is None else float(sonar_xy[LEFT_FRONT, 0])
        self._side_y = None if sonar_xy is None else float(abs(sonar_xy[LEFT_FRONT, 1]))
        self._tan_half = math.tan(cone_half_angle_rad)
        self._side_hist: list[tuple[float, float]] = []
        self.fixed = False

    def lateral_error(self, pose: np.ndarray) -> tuple[float, float]:
        """(signed distance of the base point left of the centre line, distance along it)."""
        rel = pose[:2] - self.center
        along = float(rel @ self.normal)
        left = float(rel @ np.array([-self.normal[1], self.normal[0]]))
        return left, along

    def cross(
        self,
        pose: np.ndarray,
        ranges: np.ndarray,
        odom: np.ndarray | None = None,
        estimate: np.ndarray | None = None,
    ) -> Output:
        """One period of the crossing. ``odom``: dead reckoning (it gives the approach fix
        the shape of its window, which an estimate's correction would break). ``estimate``:
        the localiser's pose when ``pose`` is another (the oracle): the approach fix is taken
        around it (default: ``pose``)."""
        lateral, along = self.lateral_error(pose)
        if along >= self.exit_s:
            self.phase = "done"
            return Output(0.0, 0.0, True, [("door_passed", "doorway crossed")])
        blocked = self._blocked(along, ranges)
        self.realigning = False
        if blocked is None and self._check_lateral:
            self._check_lateral = False
            if abs(lateral) > self.realign_m:
                blocked = f"{100 * abs(lateral):.0f} cm off the centre line"
                self.realigning = True  # by the fix, not by an echo or a stall
        if blocked:
            self.phase, self.retries = "retreat", self.retries + 1
            self._progress = None
            self._retreat_left = self._stall_periods
            # Blocked at or behind the staging distance, the retreat would end on the spot.
            self._retreat_to = -self.staging_m + 0.1
            if along <= self._retreat_to:
                self._retreat_to = along - self._retreat_min
            self._retreat_fix = not self._located  # this attempt was blocked before its fix
            self._hist.clear()
            self._located = False
            self._ahead = Confirm(self._confirm_steps)
            return Output(0.0, 0.0, events=[("door_blocked", blocked)])
        est = pose if estimate is None else estimate
        approach_fix = self._locate(est, ranges, self.lateral_error(est)[1], odom)
        # Between the posts both side sonars see the frame: their difference is twice the
        # lateral offset, measured, not estimated.
        left = min(ranges[LEFT_FRONT], ranges[LEFT_REAR])
        right = min(ranges[RIGHT_FRONT], ranges[RIGHT_REAR])
        if abs(along) < 0.4 and left < 0.5 and right < 0.5:
            lateral = 0.5 * (right - left)
        heading_err = wrap_angle(float(pose[2] - self.heading))
        omega = float(np.clip(-2.5 * lateral - 2.0 * heading_err, -0.8, 0.8))
        if approach_fix is not None:
            return Output(self.speed, omega, fix=approach_fix)
        return Output(self.speed, omega, fix=self.fix(ranges))

    def _locate(
        self, pose: np.ndarray, ranges: np.ndarray, along: float, odom: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """The approach fix, once per attempt: when the robot is ``fix_at_m`` before the wall
        face by the estimate, or the front sonars see something that close, the pose of the
        base point from the last ``fix_window`` readings (at least a third of them): 1-sigma
        5 cm along the door's normal, 2.5 cm across, 1.5 deg. An ambiguous window is tried
        again a third of the window later, until the robot is in the doorway."""
        if self.model is None or self._located or along > -0.5 * self.depth:
            return None
        self._hist.append(((pose if odom is None else odom).copy(), ranges.copy()))
        self._wait -= 1
        near = along >= -0.5 * self.depth - self._fix_at
        near = near or float(np.min(ranges[list(FRONT)])) < self._fix_at
        if not near or 3 * len(self._hist) < self._window or self._wait > 0:
            return None
        frames = np.array([h[0] for h in self._hist])
        fix = pose_fix(
            self.model, self.door_pose, frames, np.array([h[1] for h in self._hist]), pose
        )
        if fix is None:
            self._wait = self._window // 3
            return None
        self._located = self._check_lateral = True
        return fix

    def _blocked(self, along: float, ranges: np.ndarray) -> str | None:
        """Why the crossing cannot go on (None if it can): before the doorway an echo closer
        than ``blocked_m`` (moved out by the confirmation's travel) ahead for
        ``confirm_steps`` periods in a row (centred, the front sonars see the posts no closer
        than half the opening); between the posts and beyond by the estimate, such an echo
        straight ahead (the two central sonars, whose cones reach no post that close; a robot
        that is not where its estimate says drives into the wall face: slip-burst seed 13,
        2.6 m off, touched the partition); anywhere, ``stall_periods`` without 2 cm of
        progress along the centre line."""
        self._periods += 1
        # Between the posts the outer front sonars have them beside, not ahead.
        ahead = FRONT if along <= -0.5 * self.depth else CENTRE
        near = float(np.min(ranges[list(ahead)]))
        if self._ahead(near < self.blocked_m):
            where = "before the doorway" if ahead is FRONT else "straight on in the doorway"
            return f"echo {near:.2f} m ahead {where}"
        if self._progress is None or along > self._progress[0] + 0.02:
            self._progress = (along, self._periods)
        elif self._periods - self._progress[1] >= self._stall_periods:
            return f"no progress through the doorway for {self._stall_periods} periods"
        return None

    def retreat(
        self,
        pose: np.ndarray,
        ranges: np.ndarray,
        odom: np.ndarray | None = None,
        estimate: np.ndarray | None = None,
    ) -> Output:
        """Back straight off, heading on the centre line, to the staging distance, or
        ``retreat_min_m`` behind where the crossing was blocked if that was at or behind it
        (or until the rear is close to something, or ``stall_periods`` have passed); done:
        approach again. (Backing off 0.3 m from every block, a first version, took the
        20-tour mission of benchmarks/bench_pipeline.py from 179 to 113 of 180 goals: stuck
        everywhere after 45 minutes, not understood.) ``odom`` and
        ``estimate`` as in ``cross``: if the attempt was blocked before its approach fix, the
        readings are gathered for it, and the retreat returns the fix when it is found."""
        _, along = self.lateral_error(pose)
        self._retreat_left -= 1
        rear = float(np.min(ranges[list(REAR)]))
        if along <= self._retreat_to or rear < 0.3 or self._retreat_left <= 0:
            self.phase = "approach"
            return Output(0.0, 0.0, True)
        fix = None
        if self._retreat_fix:
            est = pose if estimate is None else estimate
            fix = self._locate(est, ranges, self.lateral_error(est)[1], odom)
        heading_err = wrap_angle(float(pose[2] - self.heading))
        return Output(-0.15, float(np.clip(-2.0 * heading_err, -0.8, 0.8)), fix=fix)

    def fix(self, ranges: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """Where the robot is, from the sonars alone, once per crossing: the first time both
        front side sonars have read steady ranges whose sum is the opening's width (they see
        the posts' inner faces; an open door leaf, a few centimetres inside the opening, makes
        the sum too short and waits for the posts). Half their difference is the offset from
        the centre line, to the range noise and the heading misalignment (1.5 cm); along the
        centre line the sensors are somewhere on the posts' depth, seen from up to ``d tan h``
        before it (``d`` the distance to a post, ``h`` the cone's half-angle): the middle of
        that span, with its uniform spread. No pose is used. Returns (base point xy,
        covariance) in the frame of ``opening``, or None.
        """
        if self._front_x is None or self.fixed:
            return None
        self._side_hist.append((float(ranges[LEFT_FRONT]), float(ranges[RIGHT_FRONT])))
        del self._side_hist[:-3]  # the last three readings
        if len(self._side_hist) < 3:
            return None
        h = np.array(self._side_hist)
        if not np.all(h < 0.5) or np.ptp(h, axis=0).max() > 0.01:
            return None
        left, right = h[-1]
        if abs(left + right + 2.0 * self._side_y - self.width) > 0.03:
            return None
        self.fixed = True
        lateral = 0.5 * (right - left)  # left of the centre line
        reach = 0.5 * (left + right) * self._tan_half
        along = -0.5 * reach - self._front_x
        sigma_along = (self.depth + reach) / math.sqrt(12.0)
        left_dir = np.array([-self.normal[1], self.normal[0]])
        xy = self.center + along * self.normal + lateral * left_dir
        R = np.column_stack([self.normal, left_dir])
        cov = R @ np.diag([sigma_along**2, 0.015**2]) @ R.T
        return xy, cov


class ApproachWall:
    """Drive straight ahead at ``speed`` until a front sonar reads less than ``distance_m``
    (``confirm_steps`` periods in a row)."""

    def __init__(self, distance_m: float, speed: float = 0.25, confirm_steps: int = 1):
        self.distance = distance_m
        self.speed = speed
        self._near = Confirm(confirm_steps)

    def update(self, pose: np.ndarray, ranges: np.ndarray, t: float) -> Output:
        front = float(np.min(ranges[list(FRONT)]))
        if self._near(front < self.distance):
            return Output(0.0, 0.0, True, [("wall_reached", f"wall ahead at {front:.2f} m")])
        # Slow down over the last 0.3 m.
        v = (
            self.speed * min(1.0, max(0.3, (front - self.distance) / 0.3))
            if front < 1.5
            else (self.speed)
        )
        return Output(v, 0.0)
