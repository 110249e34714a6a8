"""The Siegwart posture (pose-stabilising) controller of the practical.

Siegwart & Nourbakhsh, *Introduction to Autonomous Mobile Robots*, section 3.6.2. In the goal
frame, with the robot at (x, y, theta):

    rho   = sqrt(dx^2 + dy^2)                    distance to the goal
    alpha = wrap(atan2(dy, dx) - theta)          bearing of the goal from the robot heading
    beta  = wrap(-theta - alpha)                 what is left to turn on arrival
    v = k_rho * rho,    omega = k_alpha * alpha + k_beta * beta

Local exponential stability needs k_rho > 0, k_beta < 0, k_alpha - k_rho > 0; the strong
condition k_alpha + (5/3) k_beta - (2/pi) k_rho > 0 keeps alpha in I1 = (-pi/2, pi/2] for all
time, so the robot never changes its driving direction. If the goal starts behind the robot
(alpha in I2), the robot drives backwards: it uses the heading theta + pi, alpha' = wrap(alpha +
pi), beta' = wrap(-theta - alpha') and v = -k_rho * rho (eq. 3.54-3.55).

The controller steers the wheel-axle centre (an exact unicycle) to the axle's goal pose; the
reported reference point of the P3-DX lies ``control_offset_m`` (0.0445 m) behind it, so
steering the reference point directly would add a lateral velocity the law does not model.
Near the goal, when only heading is left, the robot turns in place about the axle, which
leaves the axle where it is and brings the reference point exactly to its goal.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np
from pydantic import Field, model_validator

from navigation.kinematics import saturate_twist
from sim.geometry import wrap_angle
from sim.strict import StrictModel


@dataclass(frozen=True)
class StabilityReport:
    """Which of the book's conditions the gains satisfy."""

    k_rho_positive: bool
    k_beta_negative: bool
    k_alpha_above_k_rho: bool
    strong_margin: float  # k_alpha + 5/3 k_beta - 2/pi k_rho

    @property
    def locally_stable(self) -> bool:
        return self.k_rho_positive and self.k_beta_negative and self.k_alpha_above_k_rho

    @property
    def strongly_stable(self) -> bool:
        return self.k_rho_positive and self.k_beta_negative and self.strong_margin > 0.0

    def describe(self) -> str:
        def mark(ok: bool) -> str:
            return "ok" if ok else "VIOLATED"

        return (
            f"k_rho > 0: {mark(self.k_rho_positive)}; k_beta < 0: {mark(self.k_beta_negative)}; "
            f"k_alpha - k_rho > 0: {mark(self.k_alpha_above_k_rho)}; "
            f"k_alpha + 5/3 k_beta - 2/pi k_rho = {self.strong_margin:.3f} > 0: "
            f"{mark(self.strong_margin > 0)}"
        )


class PostureGains(StrictModel):
    """Gains of the law; unstable ones are refused unless ``allow_unstable`` is true."""

    k_rho: float = 3.0
    k_alpha: float = 8.0
    k_beta: float = -1.5
    allow_unstable: bool = False

    def stability(self) -> StabilityReport:
        return StabilityReport(
            k_rho_positive=self.k_rho > 0,
            k_beta_negative=self.k_beta < 0,
            k_alpha_above_k_rho=self.k_alpha - self.k_rho > 0,
            strong_margin=self.k_alpha + 5.0 / 3.0 * self.k_beta - 2.0 / math.pi * self.k_rho,
        )

    @model_validator(mode="after")
    def _stable_unless_allowed(self) -> PostureGains:
        report = self.stability()
        if not report.locally_stable and not self.allow_unstable:
            raise ValueError(
                f"gains (k_rho={self.k_rho}, k_alpha={self.k_alpha}, k_beta={self.k_beta}) are "
                f"not stable ({report.describe()}); set allow_unstable: true to run them anyway"
            )
        return self


class PostureConfig(StrictModel):
    """Posture controller settings (limits keep the curvature omega / v)."""

    gains: PostureGains = PostureGains()
    v_max_m_s: float | None = Field(None, gt=0, description="None: only the wheel limit")
    omega_max_rad_s: float | None = Field(None, gt=0)
    tol_rho_m: float = Field(0.01, gt=0, description="goal reached when closer than this ...")
    tol_theta_deg: float = Field(1.0, gt=0, description="... and the heading error is below this")
    allow_reverse: bool = Field(True, description="drive backwards to goals behind the robot")
    reverse_max_m: float | None = Field(
        None,
        gt=0,
        description="drive backwards only to goals closer than this (None: any); "
        "a farther goal behind the robot is faced first by turning in place",
    )
    k_turn: float = Field(3.0, gt=0, description="gain of the final turn in place [1/s]")
    turn_in_place: bool = Field(
        True,
        description="turn in place to face a far goal behind and for the last of the heading; "
        "false: the law alone, as in the book (the gains study)",
    )


@dataclass(frozen=True)
class PostureOutput:
    """One control decision: the axle twist and the polar state it came from."""

    v: float  # m/s, axle centre
    omega: float  # rad/s
    rho: float  # m, distance of the reference point to its goal
    alpha: float  # rad
    beta: float  # rad
    heading_error: float  # rad, goal heading minus heading
    direction: int  # +1 forwards, -1 backwards
    reached: bool


class PostureController:
    """Drives a pose to a goal posture; call ``set_goal`` then once per control period."""

    def __init__(self, cfg: PostureConfig, control_offset_m: float = 0.0):
        """``control_offset_m``: how far ahead of the pose point the axle centre lies (the
        robot's ``axle_offset_m``); 0 steers the pose point itself."""
        self.cfg = cfg
        self._offset = control_offset_m
        self._goal: np.ndarray | None = None
        self._direction = 1
        self._facing = False
        self._reached = False
        self._tol_rho = cfg.tol_rho_m
        self._tol_theta = math.radians(cfg.tol_theta_deg)

    @property
    def goal(self) -> np.ndarray | None:
        return self._goal

    def set_goal(
        self,
        goal_pose: np.ndarray,
        tol_rho_m: float | None = None,
        tol_theta_deg: float | None = None,
    ) -> None:
        """New goal posture ``[x, y, theta]`` (same frame as the poses given to ``__call__``),
        with tolerances that default to the configuration's."""
        self._goal = np.asarray(goal_pose, dtype=float).copy()
        self._direction = 0  # chosen from the first pose, then kept
        self._facing = False
        self._reached = False
        self._tol_rho = self.cfg.tol_rho_m if tol_rho_m is None else tol_rho_m
        self._tol_theta = math.radians(
            self.cfg.tol_theta_deg if tol_theta_deg is None else tol_theta_deg
        )

    def restart(self) -> None:
        """Choose the driving direction again from the next pose, as for a new goal (goal and
        tolerances kept), and judge again from it whether the goal is reached. For when the
        pose jumps (a fix): the strong condition keeps alpha in I1 only while the robot
        moves; a goal that a jump has put behind the robot would otherwise be reached
        forwards, in a loop at the turn-rate limit."""
        self._direction = 0
        self._facing = False
        self._reached = False

    def _axle(self, pose: np.ndarray) -> tuple[float, float]:
        d = self._offset
        return pose[0] + d * math.cos(pose[2]), pose[1] + d * math.sin(pose[2])

    def __call__(self, pose: np.ndarray) -> PostureOutput:
        if self._goal is None:
            raise RuntimeError("PostureController: set_goal() first")
        g = self._goal
        heading_err = wrap_angle(float(g[2] - pose[2]))
        rho_ref = math.hypot(g[0] - pose[0], g[1] - pose[1])
        ax, ay = self._axle(pose)
        gx, gy = self._axle(g)
        dx, dy = gx - ax, gy - ay
        rho = math.hypot(dx, dy)
        alpha = wrap_angle(math.atan2(dy, dx) - pose[2])
        if self._direction == 0:
            behind = abs(alpha) > math.pi / 2
            near = self.cfg.reverse_max_m is None or rho <= self.cfg.reverse_max_m
            self._direction = -1 if (behind and self.cfg.allow_reverse and near) else 1
            self._facing = self._direction > 0 and behind and self.cfg.turn_in_place
        if self._direction < 0:
            alpha = wrap_angle(alpha + math.pi)
        # theta in the goal frame is -heading_err, so beta = wrap(-theta - alpha).
        beta = wrap_angle(heading_err - alpha)

        if self._reached or (rho_ref < self._tol_rho and abs(heading_err) < self._tol_theta):
            self._reached = True
            return PostureOutput(0.0, 0.0, rho_ref, alpha, beta, heading_err, self._direction, True)

        k = self.cfg.gains
        if self._facing and abs(alpha) < math.pi / 3:
            self._facing = False
        if self._facing:
            # A far goal behind the robot: face it in place first (the law needs alpha in I1).
            v, omega = 0.0, self.cfg.k_turn * alpha
        elif rho < 0.5 * self._tol_rho and self.cfg.turn_in_place:
            # Only heading is left: turn in place about the axle.
            v, omega = 0.0, self.cfg.k_turn * heading_err
        else:
            v = self._direction * k.k_rho * rho
            omega = k.k_alpha * alpha + k.k_beta * beta
        v, omega = saturate_twist(v, omega, self.cfg.v_max_m_s, self.cfg.omega_max_rad_s)
        return PostureOutput(v, omega, rho_ref, alpha, beta, heading_err, self._direction, False)

    def predict(self, pose: np.ndarray, horizon_s: float, dt: float = 0.1) -> np.ndarray:
        """Poses (K, 3) the closed loop would follow from ``pose`` over ``horizon_s`` (unicycle
        at the axle, this controller's limits), without changing this controller's state."""
        sim = copy.copy(self)
        d = self._offset
        p = np.asarray(pose, dtype=float).copy()
        out = []
        for _ in range(max(1, round(horizon_s / dt))):
            o = sim(p)
            if o.reached:
                break
            ax, ay = p[0] + d * math.cos(p[2]), p[1] + d * math.sin(p[2])
            th = p[2] + o.omega * dt
            mid = p[2] + 0.5 * o.omega * dt
            ax, ay = ax + o.v * dt * math.cos(mid), ay + o.v * dt * math.sin(mid)
            p = np.array([ax - d * math.cos(th), ay - d * math.sin(th), th])
            out.append(p)
        return np.array(out).reshape(-1, 3)
