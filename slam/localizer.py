"""Localisation in F0: odometry, the sonar buffer, wall lines, the F0 corner and the EKF.

Two phases:

1. **Bootstrap** (F0 unknown): dead reckoning in the odometry frame (the start pose is the
   origin), the scan buffer fills, and every ``extract_every_steps`` the walls are extracted
   (sonar Hough vote) and searched for an orthogonal corner with both walls long enough. The
   first such corner defines F0 (``slam.frame0``); the EKF starts from the robot's pose in it.
2. **Tracking**: the EKF predicts with every encoder reading and, at each extraction, updates
   with the lines matched to the line map in F0. The map starts with the two F0 walls
   (y0 = 0 and x0 = 0) and grows with well-supported lines that match nothing, optionally
   snapped to the F0 axes (indoor walls are orthogonal).

Each buffered return takes part in several extractions; the line covariance is inflated by
how many (``reuse``), so that the filter does not count the same echo as new evidence twice.
Estimators take measurements only: they never step the world.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pydantic import Field

from sim import geometry as geo
from sim.robot import RobotSpec
from sim.strict import StrictModel
from slam.ekf import LineEKF, MapLine
from slam.frame0 import Corner, find_corner
from slam.hough import HoughConfig, hough_lines
from slam.lines import Line, line_in_frame
from slam.odometry import Odometry, OdometryConfig
from slam.scan import ScanBuffer, ScanConfig
from slam.segment import SegmentConfig


class LocalizerConfig(StrictModel):
    pose_source: str = Field(
        "truth",
        pattern="^(ekf|truth|odometry)$",
        description="what the navigator drives with: the EKF, the true pose (oracle) or "
        "dead reckoning",
    )
    odometry: OdometryConfig = OdometryConfig(k_r_m=1e-4, k_l_m=1e-4)
    scan: ScanConfig = ScanConfig()
    hough: HoughConfig = HoughConfig(sigma_range_m=0.01)
    segment: SegmentConfig = SegmentConfig(min_points=15, min_length_m=0.3)
    extract_every_steps: int = Field(10, ge=1)
    gate: float = Field(9.21, gt=0, description="chi-square gate, 2 dof (9.21 = 99 %)")
    line_sigma_alpha_floor_deg: float = Field(0.5, ge=0)
    line_sigma_r_floor_m: float = Field(0.01, ge=0)
    f0_min_wall_m: float = Field(1.5, gt=0, description="each F0 wall at least this long")
    f0_min_points: int = Field(20, ge=2)
    f0_angle_tol_deg: float = Field(5.0, gt=0)
    f0_meet_m: float = Field(0.8, gt=0, description="walls end this close to their corner")
    start_sigma_m: float = Field(0.02, ge=0, description="prior std when F0 is given")
    start_sigma_deg: float = Field(1.0, ge=0)
    update_min_points: int = Field(30, ge=2, description="lines used by the EKF need this many")
    update_min_length_m: float = Field(
        0.8,
        ge=0,
        description="... and this length (short lines are furniture, easily mistaken for walls)",
    )
    reuse_exponent: float = Field(0.5, ge=0, le=1, description="R is inflated by reuse^this")
    map_add_min_points: int = Field(60, ge=2)
    map_add_min_length_m: float = Field(1.5, gt=0)
    map_snap_deg: float = Field(4.0, ge=0, description="snap new walls to the F0 axes within")
    map_axis_aligned_only: bool = Field(
        True, description="add only walls that snap to the F0 axes (an orthogonal building)"
    )


@dataclass
class LocalizerOutput:
    """What the localiser knows after one encoder/sonar reading."""

    odom_pose: np.ndarray  # odometry frame
    f0_known: bool
    pose_f0: np.ndarray | None  # EKF estimate
    cov_f0: np.ndarray | None
    lines_base: list[Line] = field(default_factory=list)  # extracted this step, base frame
    scan_base: np.ndarray | None = None  # the buffer's points when lines were extracted
    nis: list[float] = field(default_factory=list)
    events: list[tuple[str, str]] = field(default_factory=list)
    corner: Corner | None = None


class Localizer:
    """Runs the two phases above; feed it every frame with ``step``."""

    def __init__(self, robot: RobotSpec, cfg: LocalizerConfig, start_f0: np.ndarray | None = None):
        """``start_f0``: the robot's start pose in F0 when it is known (no bootstrap); None to
        find F0 from a corner."""
        self.robot = robot
        self.cfg = cfg
        self.odometry = Odometry(robot, cfg.odometry, np.zeros(3))
        self.buffer = ScanBuffer(cfg.scan, robot.sonar_xy, robot.sonar_yaw)
        self.ekf: LineEKF | None = None
        self.f0_from_odom: np.ndarray | None = None  # pose of the odometry frame in F0
        self._k = 0
        self._new_since_extract = 0
        if start_f0 is not None:
            cov = np.diag(
                [cfg.start_sigma_m**2, cfg.start_sigma_m**2, math.radians(cfg.start_sigma_deg) ** 2]
            )
            self._start_tracking(np.asarray(start_f0, dtype=float), cov)

    @property
    def f0_known(self) -> bool:
        return self.ekf is not None

    def _start_tracking(
        self, pose_f0: np.ndarray, cov: np.ndarray, corner: Corner | None = None
    ) -> None:
        self.ekf = LineEKF(pose_f0, cov, self.robot, self.cfg.odometry, self.cfg.gate)
        self.ekf.map = [
            MapLine(-math.pi / 2, 0.0, "F0 x-axis wall"),
            MapLine(math.pi, 0.0, "F0 y-axis wall"),
        ]
        if corner is not None:
            # The stretches of the two walls seen while finding F0 (their extents in F0).
            for m, wall in zip(self.ekf.map, (corner.x_wall, corner.y_wall), strict=True):
                t = m.along(geo.transform_points(pose_f0, wall.endpoints()))
                m.t0, m.t1 = float(t.min()), float(t.max())
        self.f0_from_odom = geo.compose(pose_f0, geo.inverse(self.odometry.pose))

    def odom_to_f0(self, odom_poses: np.ndarray) -> np.ndarray:
        """Odometry-frame poses (N, 3) in F0 (once F0 is known)."""
        return geo.transform_poses(self.f0_from_odom, odom_poses)

    # ---------------------------------------------------------------------------------------
    def step(self, wheel_angles: np.ndarray, ranges: np.ndarray) -> LocalizerOutput:
        self._k += 1
        ds_r, ds_l = self.odometry.update(wheel_angles)
        if self.ekf is not None:
            self.ekf.predict(ds_r, ds_l)
        self.buffer.add(self.odometry.pose, self.odometry.cov, ranges)
        self._new_since_extract += int(np.isfinite(ranges).sum())
        out = LocalizerOutput(self.odometry.pose.copy(), self.f0_known, None, None)
        if self._k % self.cfg.extract_every_steps == 0:
            self._extract(out)
        if self.ekf is not None:
            out.f0_known, out.pose_f0, out.cov_f0 = True, self.ekf.pose, self.ekf.cov
        return out

    def _extract(self, out: LocalizerOutput) -> None:
        bp = self.buffer.points(self.odometry.pose, self.odometry.cov)
        segs = hough_lines(bp, self.cfg.hough, self.cfg.segment)
        out.scan_base = bp.pts
        reuse = max(1.0, len(bp.ranges) / max(self._new_since_extract, 1))
        self._new_since_extract = 0
        lines = [self._inflate(s.line, reuse**self.cfg.reuse_exponent) for s in segs]
        out.lines_base = lines
        if self.ekf is None:
            recency = [float(np.mean(bp.order[s.indices])) for s in segs]
            self._look_for_f0(lines, recency, out)
            return
        lines = [
            ln
            for ln in lines
            if ln.n_points >= self.cfg.update_min_points
            and ln.length >= self.cfg.update_min_length_m
        ]
        fused = self.ekf.update(lines)
        out.nis = [nis for _, nis in fused]
        matched = {m.observation for m, _ in fused}
        self._grow_map([line for i, line in enumerate(lines) if i not in matched], out)

    def _inflate(self, line: Line, reuse: float) -> Line:
        c = line.cov * reuse
        fa = math.radians(self.cfg.line_sigma_alpha_floor_deg) ** 2
        fr = self.cfg.line_sigma_r_floor_m**2
        c = c + np.diag([fa, fr])
        return Line(line.alpha, line.r, c, line.n_points, line.t0, line.t1)

    def _look_for_f0(self, lines: list[Line], recency: list[float], out: LocalizerOutput) -> None:
        cfg = self.cfg
        keep = [
            i
            for i, ln in enumerate(lines)
            if ln.length >= cfg.f0_min_wall_m and ln.n_points >= cfg.f0_min_points
        ]
        corner = find_corner(
            [lines[i] for i in keep],
            cfg.f0_angle_tol_deg,
            cfg.f0_meet_m,
            [recency[i] for i in keep],
        )
        if corner is None:
            return
        out.corner = corner
        self._start_tracking(corner.robot_in_f0, corner.cov, corner)
        p = corner.robot_in_f0
        out.events.append(
            (
                "f0_found",
                f"F0 found: robot at ({p[0]:.3f}, {p[1]:.3f}, {math.degrees(p[2]):.1f} deg) in F0",
            )
        )

    def _grow_map(self, lines: list[Line], out: LocalizerOutput) -> None:
        cfg = self.cfg
        pose = self.ekf.pose
        for ln in lines:
            if ln.n_points < cfg.map_add_min_points or ln.length < cfg.map_add_min_length_m:
                continue
            alpha, r = line_in_frame(ln, pose)
            if any(
                abs(geo.wrap_angle(alpha - m.alpha)) < math.radians(10) and abs(r - m.r) < 0.3
                for m in self.ekf.map
            ):
                continue  # a known wall that missed the gate: not a new one
            snapped = round(alpha / (math.pi / 2)) * (math.pi / 2)
            snaps = abs(geo.wrap_angle(alpha - snapped)) < math.radians(cfg.map_snap_deg)
            if cfg.map_axis_aligned_only and not snaps:
                continue
            if snaps:
                # Keep the wall through the same point when snapping its direction.
                foot = r * np.array([math.cos(alpha), math.sin(alpha)])
                alpha = geo.wrap_angle(snapped)
                r = float(foot @ np.array([math.cos(alpha), math.sin(alpha)]))
                if r < 0:
                    alpha, r = geo.wrap_angle(alpha + math.pi), -r
            m = MapLine(alpha, r, f"wall {len(self.ekf.map) + 1}")
            t = m.along(geo.transform_points(pose, ln.endpoints()))
            m.t0, m.t1 = float(t.min()), float(t.max())
            self.ekf.map.append(m)
            out.events.append(
                (
                    "map_line",
                    f"new wall in the map: alpha {math.degrees(alpha):.1f} deg, r {r:.3f} m",
                )
            )
