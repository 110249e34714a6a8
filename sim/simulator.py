"""The built-in simulator: a differential-drive P3-DX with its sonar ring in a compiled scene.

One ``step`` is one control period (dt = 0.05 s by default, the advRob scene's time step):

1. the wheel request is clipped to the wheel limit, delayed by ``latency_steps`` periods (the
   CoppeliaSim scene applies a request in the next actuation phase) and rate limited;
2. the wheels turn by speed x dt; the encoders accumulate these angles (CoppeliaSim's radians,
   optionally quantised to ticks);
3. each wheel's ground displacement is its true radius x angle plus slip noise whose standard
   deviation grows with the square root of the distance that wheel rolls;
4. the axle centre moves exactly along the resulting arc (true track), the reference point
   follows ``axle_offset_m`` behind it;
5. if the footprint then touches a blocking body, the move is cancelled: the robot stops, the
   wheels stall and the contact is recorded and counted;
6. the sonars are read at the new pose.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from pydantic import Field

from sim import geometry as geo
from sim.backend import SensorFrame
from sim.compiled import CompiledScene
from sim.faults import FaultConfig, corrupt_ranges, encoder_offsets, kidnapped_pose, slip_factors
from sim.robot import RobotSpec
from sim.sonar import SonarConfig, SonarModel
from sim.strict import StrictModel


class DriveConfig(StrictModel):
    """Actuation and odometry errors of the simulated drive (all off = ideal robot)."""

    latency_steps: int = Field(1, ge=0, le=10, description="periods between request and effect")
    max_wheel_accel_rad_s2: float | None = Field(None, gt=0, description="None = no limit")
    slip_sigma_m_per_sqrt_m: float = Field(
        0.0, ge=0, description="per-wheel ground-distance noise std = k * sqrt(|distance|)"
    )
    wheel_radius_error_left: float = Field(
        0.0, gt=-0.5, lt=0.5, description="true / nominal left wheel radius - 1"
    )
    wheel_radius_error_right: float = Field(0.0, gt=-0.5, lt=0.5)
    track_error: float = Field(0.0, gt=-0.5, lt=0.5, description="true / nominal track - 1")
    encoder_ticks_per_rev: int | None = Field(
        None, gt=0, description="quantise encoders; the real P3-DX has 500 x 38.3 = 19150"
    )


class SimConfig(StrictModel):
    """Everything the simulator needs besides the scene and the robot."""

    dt_s: float = Field(0.05, gt=0, le=1.0)
    drive: DriveConfig = DriveConfig()
    sonar: SonarConfig = SonarConfig()
    faults: FaultConfig = FaultConfig()


class Simulator:
    """Implements ``sim.backend.Backend`` on a compiled scene."""

    def __init__(
        self,
        scene: CompiledScene,
        robot: RobotSpec,
        cfg: SimConfig,
        rng: np.random.Generator,
        start_pose: np.ndarray | None = None,
    ):
        self.scene = scene
        self.robot = robot
        self.cfg = cfg
        self.dt = cfg.dt_s
        self.rng = rng
        self.start_pose = scene.start_pose.copy() if start_pose is None else np.asarray(start_pose)
        reach = cfg.sonar.range_max_m + robot.sensing_radius_m
        self.sonar = SonarModel(cfg.sonar, scene.sonar, scene.segment_grid("sonar", reach))
        self._blocking_grid = scene.segment_grid("blocking", robot.footprint_radius_m + 0.05)
        self._mounts = np.ascontiguousarray(np.column_stack([robot.sonar_xy, robot.sonar_yaw]))
        self._blocking_cache: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._footprint_r2 = robot.footprint_radius_m**2
        d = cfg.drive
        self._r_nominal = robot.wheel_radius_m
        self._r_true = (
            robot.wheel_radius_m * (1.0 + d.wheel_radius_error_left),
            robot.wheel_radius_m * (1.0 + d.wheel_radius_error_right),
        )
        self._track_true = robot.track_m * (1.0 + d.track_error)
        self.reset()

    # ---------------------------------------------------------------------------------------
    def reset(self) -> SensorFrame:
        self.k = 0
        self.pose = self.start_pose.astype(float).copy()
        self.wheel_angles = np.zeros(2)  # true cumulative wheel angles [rad]
        self.wheel_speed = np.zeros(2)  # applied wheel speeds [rad/s]
        self._queue = deque([np.zeros(2)] * self.cfg.drive.latency_steps)
        self.collisions = 0  # number of contact events (entries into contact)
        self._in_contact = False
        self.fault_events: list[tuple[float, str]] = []  # (t, text), for the run's log
        self._kidnaps_done = 0
        return self._frame(False, ())

    @property
    def t(self) -> float:
        return self.k * self.dt

    def step(self, wheel_cmd: np.ndarray) -> SensorFrame:
        cmd = np.asarray(wheel_cmd, dtype=float)
        if cmd.shape != (2,) or not (math.isfinite(cmd[0]) and math.isfinite(cmd[1])):
            raise ValueError(f"wheel command must be 2 finite numbers, got {wheel_cmd!r}")
        limit = self.robot.max_wheel_speed_rad_s
        self._queue.append(np.minimum(np.maximum(cmd, -limit), limit))
        target = self._queue.popleft()
        amax = self.cfg.drive.max_wheel_accel_rad_s2
        if amax is not None:
            dv = amax * self.dt
            target = self.wheel_speed + np.clip(target - self.wheel_speed, -dv, dv)
        dphi = target * self.dt
        new_pose = self._move(dphi)
        contacts = self._contacts(new_pose)
        self.k += 1
        if contacts:
            # Blocked: the robot stays where it was and the wheels stall.
            self.wheel_speed = np.zeros(2)
            if not self._in_contact:
                self.collisions += 1
            self._in_contact = True
            return self._frame(True, tuple(contacts))
        self._in_contact = False
        self.wheel_speed = target
        self.wheel_angles = self.wheel_angles + dphi
        self.pose = new_pose
        self._kidnap()
        return self._frame(False, ())

    def close(self) -> None:
        """Nothing to release (``sim.backend.Backend``)."""

    def _kidnap(self) -> None:
        """Carry the robot away if a kidnapping is due (the wheels do not turn)."""
        kidnaps = self.cfg.faults.kidnaps
        while self._kidnaps_done < len(kidnaps) and kidnaps[self._kidnaps_done].t_s <= self.t:
            k = kidnaps[self._kidnaps_done]
            self._kidnaps_done += 1
            before = self.pose
            self.pose = kidnapped_pose(
                before,
                k,
                lambda p: not self.scene.footprint_contacts(p, self.robot, inside_check=True),
            )
            moved = float(np.hypot(*(self.pose[:2] - before[:2])))
            self.fault_events.append(
                (self.t, f"fault: robot kidnapped {moved:.2f} m and {k.turn_deg:g} deg")
            )

    # ---------------------------------------------------------------------------------------
    def _move(self, dphi: np.ndarray) -> np.ndarray:
        """Pose after the wheels turn by ``dphi`` [rad], with slip and systematic errors."""
        ds_l = self._r_true[0] * dphi[0]
        ds_r = self._r_true[1] * dphi[1]
        if self.cfg.faults.slip_bursts:
            f_l, f_r = slip_factors(self.cfg.faults, self.t)
            ds_l, ds_r = ds_l * f_l, ds_r * f_r
        k = self.cfg.drive.slip_sigma_m_per_sqrt_m
        if k > 0.0:
            z = self.rng.standard_normal(2)
            ds_l += k * math.sqrt(abs(ds_l)) * z[0]
            ds_r += k * math.sqrt(abs(ds_r)) * z[1]
        return integrate_arc(
            self.pose,
            0.5 * (ds_l + ds_r),
            (ds_r - ds_l) / self._track_true,
            self.robot.axle_offset_m,
        )

    def _contacts(self, pose: np.ndarray) -> list[str]:
        cell = self._blocking_grid.cell_index(pose[0], pose[1])
        candidates = None if cell is None else self._blocking_grid.cells[cell]
        if candidates is not None:
            if len(candidates) == 0:
                return []
            # Narrow phase: no candidate comes within the footprint's circumradius.
            a, d, inv_len2 = self._near_blocking(cell, candidates)
            t = np.clip(((pose[:2] - a) * d).sum(axis=1) * inv_len2, 0.0, 1.0)
            q = a + t[:, None] * d - pose[:2]
            if float((q * q).sum(axis=1).min()) > self._footprint_r2:
                return []
        return self.scene.footprint_contacts(pose, self.robot, candidates, inside_check=False)

    def _near_blocking(self, cell: int, candidates: np.ndarray):
        """Start points, directions and inverse squared lengths of a cell's blocking
        segments, prepared on the cell's first visit."""
        arrays = self._blocking_cache.get(cell)
        if arrays is None:
            seg = self.scene.blocking
            a, d = seg.a[candidates], seg.b[candidates] - seg.a[candidates]
            arrays = (a, d, 1.0 / np.maximum((d * d).sum(axis=1), 1e-18))
            self._blocking_cache[cell] = arrays
        return arrays

    def _frame(self, collided: bool, contacts: tuple[str, ...]) -> SensorFrame:
        exact = self.sonar.exact_mounted(self._mounts, self.pose)
        ranges = self.sonar.add_noise(exact, self.rng)
        faults = self.cfg.faults
        if faults.sensor:
            ranges = corrupt_ranges(ranges, faults, self.cfg.sonar.range_min_m, self.rng)
        angles = self.wheel_angles
        if faults.encoder_glitches:
            angles = angles + encoder_offsets(faults, self.t)
        return SensorFrame(
            t=self.t,
            wheel_angles=self._encoder(angles),
            sonar_ranges=ranges,
            true_pose=self.pose.copy(),
            collided=collided,
            contacts=contacts,
        )

    def _encoder(self, angles: np.ndarray) -> np.ndarray:
        ticks = self.cfg.drive.encoder_ticks_per_rev
        if ticks is None:
            return angles.copy()
        q = geo.TWO_PI / ticks
        return np.floor(angles / q) * q


def integrate_arc(pose: np.ndarray, ds: float, dtheta: float, axle_offset: float) -> np.ndarray:
    """Move the axle centre by arc length ``ds`` [m] and heading change ``dtheta`` [rad].

    ``pose`` is the reference point, which lies ``axle_offset`` [m] behind the axle centre.
    The axle follows a circular arc exactly (a straight line when ``dtheta`` is 0).
    """
    x, y, th = float(pose[0]), float(pose[1]), float(pose[2])
    c, s = math.cos(th), math.sin(th)
    ax, ay = x + axle_offset * c, y + axle_offset * s
    th2 = th + dtheta
    c2, s2 = math.cos(th2), math.sin(th2)
    if abs(dtheta) < 1e-9:
        # Second-order expansion of the arc avoids 0/0 for straight motion.
        mid = th + 0.5 * dtheta
        ax += ds * math.cos(mid)
        ay += ds * math.sin(mid)
    else:
        radius = ds / dtheta
        ax += radius * (s2 - s)
        ay -= radius * (c2 - c)
    return np.array([ax - axle_offset * c2, ay - axle_offset * s2, geo.wrap_angle(th2)])
