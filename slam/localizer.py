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

Door passages add position fixes and door approaches pose fixes (``position_fix``: measured
by the navigator's door behaviour from the sonars, between the posts and before them, fused
through a gate, and re-localising the filter when they fail it). A divergence test watches
the innovations: when ``divergence_extractions`` extractions in a row bring long lines that
fit neither a wall (2-dof gate) nor an axis (1-dof gate), the localiser counts a divergence,
stops growing the map and drops its buffer, until a line fits again or a door fix
re-localises (see ``_diverged``). Optionally the test looks at
the lines of the newest returns only, and a lost filter whose lines are all turned alike off
the axes re-localises its heading and position against the grid (``_relocalise_heading``).

Each buffered return takes part in several extractions; the line covariance is inflated by
how many (``reuse``), so that the filter does not count the same echo as new evidence twice.
Estimators take measurements only: they never step the world.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from pydantic import Field, model_validator

from sim import geometry as geo
from sim.compiled import CompiledScene
from sim.robot import RobotSpec
from sim.sonar import SonarConfig
from sim.strict import StrictModel
from slam.ekf import EchoModel, LineEKF, MapLine
from slam.frame0 import Corner, corner_of, find_corner
from slam.grid import OccupancyGrid
from slam.hough import HoughConfig, drift_refit, hough_lines
from slam.lines import Line, line_in_frame
from slam.odometry import Odometry, OdometryConfig
from slam.scan import BufferPoints, ScanBuffer, ScanConfig
from slam.segment import Segment, SegmentConfig
from slam.wallpair import PairAverage, pairs_seeing, parallel_pairs

POSE_SOURCES = ("ekf", "truth", "odometry")  # what the navigator may drive with


class LocalizerConfig(StrictModel):
    pose_source: str = Field(
        "ekf",
        pattern=f"^({'|'.join(POSE_SOURCES)})$",
        description="what the navigator drives with: the EKF (default), the true pose (an "
        "oracle, to measure the estimator alone) or dead reckoning",
    )
    # The default drive's slip is 0.5 cm/sqrt(m) per wheel, 2.5e-5 m^2/m: with the calibration
    # below, that is all dead reckoning's error (3 s drives: mean NEES 2.8 with 2.5e-5, 1.4
    # with 5e-5; tests/slam/test_odometry.py), and the filter takes just that. Until the
    # thirteenth session it took twice that, a margin the kidnapped runs needed (2.5e-5 alone:
    # 165 of 180 goals against 179); with the lost fixes taken meanwhile and searched around
    # rings (lost_fix_adopt, navigation.lost_fix_rings) they need it no more, and the tour's
    # mean NEES is inside the band (docs/localisation.md; configs/cautious.yaml has 5e-5).
    # The radius and track factors are the built-in simulator's default drive calibrated by
    # ``python -m slam.calibrate`` (seed 0, 30 runs of each kind; the drive's true factors are
    # 1.001, 0.999 and 1.005). A run on CoppeliaSim takes the nominal 1.0 unless its
    # configuration gives its own (``slam.config.load_config``).
    odometry: OdometryConfig = OdometryConfig(
        k_r_m=2.5e-5,
        k_l_m=2.5e-5,
        radius_scale_left=1.000501,
        radius_scale_right=0.998391,
        track_scale=1.004826,
    )
    scan: ScanConfig = ScanConfig()
    hough: HoughConfig = HoughConfig(sigma_range_m=0.01)
    segment: SegmentConfig = SegmentConfig(min_points=15, min_length_m=0.3)
    extract_every_steps: int = Field(10, ge=1)
    gate: float = Field(9.21, gt=0, description="chi-square gate, 2 dof (9.21 = 99 %)")
    line_sigma_alpha_floor_deg: float = Field(0.5, ge=0)
    line_sigma_r_floor_m: float = Field(0.01, ge=0)
    line_drift: Literal["mean", "walk"] = Field(
        "walk",
        description="how a wall's covariance carries the odometry drift its returns share: "
        "'mean' adds their mean drift to the weighted fit's; 'walk' refits the wall by a "
        "Kalman pass over its returns, oldest first, the wall drifting between them as the "
        "relative pose does (slam.hough.drift_refit): the wall as it is now",
    )
    f0_min_wall_m: float = Field(1.5, gt=0, description="each F0 wall at least this long")
    f0_min_points: int = Field(20, ge=2)
    f0_angle_tol_deg: float = Field(5.0, gt=0)
    f0_meet_m: float = Field(0.8, gt=0, description="walls end this close to their corner")
    f0_settle_readings: int = Field(
        60,
        ge=0,
        description="once a corner is found, the robot stands still for this many readings and "
        "the parallel side sonars (US1/US16, US8/US9) measure the walls they see: the corner "
        "then takes those directions and distances instead of the buffer's, which the "
        "odometry's heading drift bends (docs/localisation.md); 0: take the corner as found",
    )
    f0_settle_min_pairs: int = Field(
        20, ge=2, description="... a wall measured so needs this many pair readings"
    )
    f0_settle_tilt_deg: float = Field(
        12.0,
        gt=0,
        lt=90,
        description="... taken only while the wall's normal is this close to the pair's beams "
        "(within the cone both readings are perpendicular distances)",
    )
    start_sigma_m: float = Field(0.02, ge=0, description="prior std when F0 is given")
    start_sigma_deg: float = Field(1.0, ge=0)
    update_min_points: int = Field(30, ge=2, description="lines used by the EKF need this many")
    update_min_length_m: float = Field(
        0.8,
        ge=0,
        description="... and this length (short lines are furniture, easily mistaken for walls)",
    )
    update_min_new_points: int = Field(
        1,
        ge=0,
        description="... and this many returns taken since the last extraction (0: none): a "
        "line of old returns only was fused before, and fused again it counts their error "
        "twice (with the drive's own odometry noise, tour seed 34, beside a grown wall, fused "
        "one line of the same 104 returns three times and ended 5.7 deg off with a sigma of "
        "0.5 deg)",
    )
    update_reach_margin_m: float | None = Field(
        0.6,
        ge=0,
        description="... and must pass within the sonars' reach plus this of the base point "
        "(None: any distance; the ring is 0.21 m from it, the rest is for the fit's error): a "
        "wall out of reach is only the buffer's memory of it, fused before, and its old "
        "returns, bent by the odometry since, turned the heading by degrees",
    )
    reuse_exponent: float = Field(0.5, ge=0, le=1, description="R is inflated by reuse^this")
    update_min_move_m: float = Field(
        0.0,
        ge=0,
        description="the EKF takes an extraction's lines only once the robot has moved this "
        "since the last it took, or turned update_min_turn_deg (0 and 0: always). Standing "
        "still, the buffer's walls come back with the same odometry drift each time, which "
        "re-fused shrank the heading sigma from 0.9 to 0.5 deg with the estimate 4 deg off "
        "(tour seed 36); 0.01 m / 0.5 deg brings the truth-driven tours' mean NEES of seeds "
        "20-39 from 5.35 to 4.50, but with the EKF driving costs the spurious-echo and "
        "kidnapping runs goals (171 -> 159 and 171 -> 167 of 180; docs/localisation.md), "
        "so it is off",
    )
    update_min_turn_deg: float = Field(0.0, ge=0, description="... or turned this")
    echo_updates: bool = Field(
        True,
        description="fuse single echoes, each reading, with the map walls that explain them "
        "(the cone's closed form, slam.ekf.predict_echoes): the range to a known wall without "
        "the scan buffer, whose returns the odometry registered",
    )
    echo_sigma_m: float = Field(0.01, gt=0, description="... range std assumed per echo")
    echo_gate: float = Field(6.63, gt=0, description="... chi-square gate, 1 dof (99 %)")
    echo_ambiguity_m: float = Field(
        0.05,
        ge=0,
        description="... an echo two walls predict within this of each other is left out",
    )
    echo_inset_m: float = Field(
        0.1, ge=0, description="... the reflecting point at least this inside a wall's seen stretch"
    )
    echo_floor_m: float = Field(
        0.005,
        ge=0,
        description="... only while the filter's std of the predicted range is at least this "
        "(thousands of echoes of one wall would take the estimate below its error: the "
        "practical's F0 lies 3 mm outside the walls' faces)",
    )
    echo_max_sigma_m: float | None = Field(
        0.1,
        gt=0,
        description="... and only while that std is at most this (None: no limit): with the "
        "estimate 44 cm off and a std of 22 cm, the echoes off a plant 0.6 m before the "
        "partition passed the gate as the partition's (the 20-tour mission, lap 15); lines and "
        "place fixes bring the std down first",
    )
    echo_exact_walls_only: bool = Field(
        True,
        description="... only with walls known exactly (the F0 walls, a known map), not the "
        "grown ones, whose error the filter does not keep",
    )
    echo_lines: bool = Field(
        True,
        description="... and lines matched to those walls are still fused (false: the lines "
        "only test and grow the map, their returns were fused as echoes)",
    )
    map_add_min_points: int = Field(60, ge=2)
    map_add_min_length_m: float = Field(1.5, gt=0)
    map_snap_deg: float = Field(4.0, ge=0, description="snap new walls to the F0 axes within")
    wall_states: bool = Field(
        False,
        description="EKF SLAM: a new wall along an F0 axis has its distance in the filter's "
        "state, correlated with the pose, refined by each later look; its echoes are fused "
        "like the F0 walls' (else its covariance is added to R and its echoes are not used). "
        "Off by default: 20 tours in a row fail with it (docs/localisation.md)",
    )
    map_axis_aligned_only: bool = Field(
        True, description="add only walls that snap to the F0 axes (an orthogonal building)"
    )
    line_map: str = Field(
        "grown",
        pattern="^(grown|scene)$",
        description="the EKF's map: the two F0 walls, grown during the run ('grown'), or "
        "every wall face of the scene file ('scene': localisation with a known map)",
    )
    scene_map_min_length_m: float = Field(1.0, gt=0, description="scene faces at least this long")
    axis_heading: bool = Field(
        True,
        description="lines that match no map wall still fix the heading up to quarter turns "
        "(an orthogonal building)",
    )
    axis_heading_gate: float = Field(6.63, gt=0, description="chi-square gate, 1 dof (99 %)")
    axis_heading_max_deg: float = Field(
        3.0,
        gt=0,
        description="... and, while the filter is not lost, at most this far from the nearest "
        "axis (180: no limit). A furniture face or a poorly fitted edge a few degrees off the "
        "axes can pass the chi-square gate when the heading is uncertain (tour seed 26: right "
        "after a lost fix, heading std 3.8 deg, a line 8 deg off its axis turned the estimate "
        "8 deg the wrong way); while lost the gate alone decides, since the heading may be "
        "far off (docs/localisation.md)",
    )
    door_fix: bool = Field(
        True,
        description="fuse the position the door passage measures with the side sonars (the "
        "mission's doorways are known in F0)",
    )
    door_fix_gate: float = Field(13.82, gt=0, description="chi-square gate, 2 dof (99.9 %)")
    pose_fix_gate: float = Field(
        16.27, gt=0, description="chi-square gate of a door approach's pose fix, 3 dof (99.9 %)"
    )
    fix_confirm_readings: int = Field(
        100,
        ge=1,
        description="a place fix (navigation.place_fix_m) that fails the gate re-localises only "
        "if the one before it, at most this many readings older, failed it too and agrees",
    )
    fix_confirm_m: float = Field(
        0.1, gt=0, description="... within this (carried over by the odometry since)"
    )
    fix_confirm_deg: float = Field(5.0, gt=0, description="... and this in heading")
    lost_confirm_m: float = Field(
        0.05,
        gt=0,
        description="while lost, a place fix re-localises when the one before agrees within "
        "this (right ones agree within 2 cm; two wrong ones of a wide search, turned about "
        "one object, agreed within 10 cm on encoder-glitch seed 15)",
    )
    lost_confirm_deg: float = Field(2.5, gt=0, description="... and this in heading")
    lost_confirm_readings: int = Field(
        400,
        ge=1,
        description="... and is at most this many readings older (a lost robot's fixes come "
        "sparse: on a long EKF-driven mission two right ones 20 s apart never met within "
        "fix_confirm_readings, and the robot drove on lost)",
    )
    lost_confirm_move_m: float = Field(
        0.05,
        ge=0,
        description="... and only when the robot moved at least this by dead reckoning "
        "between the two, or turned lost_confirm_move_deg (two fixes from one standpoint agree "
        "whatever their error: on EKF-driven seed 20 two identical ones 11 deg off "
        "re-localised it); else the earlier one is kept",
    )
    lost_confirm_move_deg: float = Field(5.0, ge=0, description="... or turned this")
    lost_fix_adopt: bool = Field(
        True,
        description="while lost by the scene check (the echoes are not where the estimate "
        "puts them; a divergence of the lines alone often comes with a right estimate), a "
        "place fix kept to be confirmed also becomes the estimate "
        "(the loss goes on, and only the confirmation, not the scene check, ends it): the "
        "next fix is then searched around it, not around the lost estimate, which drives on "
        "with its error (kidnapped consistent-profile seed 18: a first fix 2 cm off, the next "
        "windows in the open room without echoes, and the estimate 20 deg off walked out of "
        "the search and 2.7 m away)",
    )
    lost_fix_adopt_min_echoes: int = Field(
        80,
        ge=0,
        description="... only a fix from a window of at least this many echoes (on the "
        "nominal tour two taken from 53 and 69 were 18-19 deg off and never confirmed; right "
        "ones came from 57-162)",
    )
    divergence_extractions: int = Field(
        3,
        ge=1,
        description="divergence (NIS test): this many extractions in a row whose long lines all "
        "fail both the wall gate and the heading gate",
    )
    relocalise_sigma_deg: float = Field(
        25.0, gt=0, description="heading std after a door fix that failed the gate"
    )
    divergence_fresh_readings: int | None = Field(
        None,
        ge=1,
        description="the divergence test looks only at lines with points from the last this "
        "many readings, and a divergence keeps those (None: every line counts, the whole "
        "buffer is dropped). The rest of the buffer was registered by the odometry, which does "
        "not see a kidnapping: such a stale line keeps agreeing with the wrong pose "
        "(docs/reliability.md)",
    )
    divergence_fresh_points: int = Field(10, ge=1, description="... at least this many of them")
    relocalise_heading: bool = Field(
        False,
        description="while lost, turn the heading when every long line of a few extractions "
        "in a row is off the F0 axes by the same angle and the map agrees (needs "
        "divergence_fresh_readings)",
    )
    relocalise_heading_extractions: int = Field(3, ge=1)
    relocalise_heading_tol_deg: float = Field(
        2.0, gt=0, description="the lines' offsets agree within this"
    )
    relocalise_match_sigma_m: float = Field(
        0.05, ge=0, description="position std added to the map match's (the map's own error)"
    )
    relocalise_map_age_readings: int = Field(
        200,
        ge=1,
        description="... against a copy of the map between one and two times this many "
        "readings old (the newest returns, mapped with the doubtful pose, would confirm it)",
    )
    relocalise_search_m: float = Field(
        0.6, ge=0, description="... each heading at its best position within this distance"
    )
    relocalise_heading_support: float = Field(
        0.2,
        gt=0,
        le=1,
        description="... and only if, turned so, this much more of the newest returns land "
        "next to occupied cells of the map (fractions of all of them)",
    )

    def takes(self, line: Line, n_new: int, sonar_range_m: float) -> bool:
        """Whether the EKF takes ``line``, ``n_new`` of whose returns came since the last
        extraction, from sonars that reach ``sonar_range_m``: enough returns, long enough,
        within reach, and not only returns fused before."""
        margin = self.update_reach_margin_m
        return (
            line.n_points >= self.update_min_points
            and line.length >= self.update_min_length_m
            and (margin is None or line.r <= sonar_range_m + margin)
            and n_new >= self.update_min_new_points
        )

    @model_validator(mode="after")
    def _relocalise_needs_fresh(self) -> LocalizerConfig:
        if self.relocalise_heading and self.divergence_fresh_readings is None:
            raise ValueError("relocalise_heading needs divergence_fresh_readings")
        return self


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
    increments: tuple[float, float] = (0.0, 0.0)  # (Delta s_r, Delta s_l) of this reading [m]
    fused: list[tuple[Line, int]] = field(default_factory=list)  # (line, map index) fused
    headings: list[tuple[Line, float]] = field(default_factory=list)  # (line, F0 axis) fused
    added: list[tuple[Line, int]] = field(default_factory=list)  # lines that made new walls
    candidates: list[Line] = field(default_factory=list)  # every line long enough for updates
    echo_nis: list[float] = field(default_factory=list)  # of the single echoes fused
    settling: bool = False  # F0's corner is being measured: the robot must stand still


class Localizer:
    """Runs the two phases above; feed it every frame with ``step``."""

    def __init__(
        self,
        robot: RobotSpec,
        cfg: LocalizerConfig,
        start_f0: np.ndarray | None = None,
        known_map: list[MapLine] | None = None,
        sonar_range_m: float | None = None,
        dt: float | None = None,
        sonar: SonarConfig | None = None,
    ):
        """``start_f0``: the robot's start pose in F0 when it is known (no bootstrap); None to
        find F0 from a corner. ``known_map``: a fixed line map in F0 (it does not grow); None
        to start from the two F0 walls and grow. ``sonar_range_m``: the sonars' reach (a wall
        beyond it is not waited for while F0's corner is measured; None: ``sonar``'s, or no
        limit without it). ``dt``: the reading period [s], for the odometry's glitch test.
        ``sonar``: the ring's cone, for ``echo_updates`` (None: the CoppeliaSim profile's)."""
        self.known_map = known_map
        self.robot = robot
        self.cfg = cfg
        self.odometry = Odometry(robot, cfg.odometry, np.zeros(3), dt=dt)
        self.buffer = ScanBuffer(cfg.scan, robot.sonar_xy, robot.sonar_yaw)
        if sonar_range_m is None:
            sonar_range_m = math.inf if sonar is None else sonar.range_max_m
        self.sonar_range_m = sonar_range_m
        self.echo_model: EchoModel | None = None
        if cfg.echo_updates:
            sonar = SonarConfig() if sonar is None else sonar
            self.echo_model = EchoModel.of_ring(robot, sonar, cfg.echo_sigma_m)
        self.echo_fused = 0  # echoes fused (echo_updates)
        self._pairs = parallel_pairs(robot.sonar_xy, robot.sonar_yaw)
        self._settle: _Settle | None = None  # F0's corner, being measured standing still
        self.ekf: LineEKF | None = None
        self.f0_from_odom: np.ndarray | None = None  # pose of the odometry frame in F0
        self._k = 0
        self._new_since_extract = 0  # returns
        self._readings_since_extract = 0
        self._update_pose: np.ndarray | None = None  # odometry pose when the EKF last took lines
        self._misses = 0  # extractions in a row whose lines fit nothing (divergence test)
        self.divergences = 0
        self.lost = False  # a divergence was detected and nothing has fitted since
        self._lost_by_scene = False  # declared lost (declare_lost): lines that fit do not end it
        self.lost_alarms = 0
        self.found_by_scene = 0
        self._offsets: list[float] = []  # while lost: the lines' common offset from the axes
        self.heading_relocalisations = 0
        # An unconfirmed fix that failed the gate: (pose in F0, covariance, odometry pose,
        # reading count).
        self._pending_fix: tuple[np.ndarray, np.ndarray, np.ndarray, int] | None = None
        self._adopted_k: int | None = None  # when the estimate took a lost fix (lost_fix_adopt)
        # The map the heading re-localisation is checked against (the pipeline's online grid),
        # and its cells next to occupied ones as they were 10-20 s ago: the newest returns were
        # mapped with the doubtful pose.
        self.grid: OccupancyGrid | None = None
        self._old_near: deque[np.ndarray] = deque(maxlen=2)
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
        self.ekf = LineEKF(
            pose_f0,
            cov,
            self.robot,
            self.cfg.odometry,
            self.cfg.gate,
            heading_gate=self.cfg.axis_heading_gate,
            heading_max_rad=math.radians(self.cfg.axis_heading_max_deg),
        )
        self.ekf.map = [
            MapLine(-math.pi / 2, 0.0, "F0 x-axis wall"),
            MapLine(math.pi, 0.0, "F0 y-axis wall"),
        ]
        if self.known_map is not None:
            self.ekf.map = list(self.known_map)
        elif corner is not None:
            # The stretches of the two walls seen while finding F0 (their extents in F0).
            for m, wall in zip(self.ekf.map, (corner.x_wall, corner.y_wall), strict=True):
                t = m.along(geo.transform_points(pose_f0, wall.endpoints()))
                m.t0, m.t1 = float(t.min()), float(t.max())
        self.f0_from_odom = geo.compose(pose_f0, geo.inverse(self.odometry.pose))
        self.buffer.track()

    @property
    def walls_added(self) -> int:
        """Walls the line map gained during the run (``_grow_map``): those with a covariance
        (the F0 walls and a known map's have none)."""
        return 0 if self.ekf is None else sum(m.cov is not None for m in self.ekf.map)

    @property
    def walls_in_state(self) -> int:
        """Map walls whose distance is in the filter's state (``wall_states``)."""
        return 0 if self.ekf is None else sum(m.state is not None for m in self.ekf.map)

    def odom_to_f0(self, odom_poses: np.ndarray) -> np.ndarray:
        """Odometry-frame poses (N, 3) in F0 (once F0 is known)."""
        return geo.transform_poses(self.f0_from_odom, odom_poses)

    # ---------------------------------------------------------------------------------------
    def step(self, wheel_angles: np.ndarray, ranges: np.ndarray) -> LocalizerOutput:
        self._k += 1
        if (
            self.cfg.relocalise_heading
            and self.grid is not None
            and self._k % self.cfg.relocalise_map_age_readings == 0
        ):
            self._old_near.append(self.grid.near_occupied())
        n_glitches = len(self.odometry.glitches)
        ds_r, ds_l = self.odometry.update(wheel_angles)
        echo_nis: list[float] = []
        if self.ekf is not None:
            self.ekf.predict(ds_r, ds_l)
            if self.echo_model is not None and self._settle is None and not self.lost:
                cfg = self.cfg
                fused, nis = self.ekf.update_echoes(
                    ranges,
                    self.echo_model,
                    cfg.echo_gate,
                    cfg.echo_ambiguity_m,
                    cfg.echo_inset_m,
                    cfg.echo_exact_walls_only,
                    cfg.echo_floor_m,
                    math.inf if cfg.echo_max_sigma_m is None else cfg.echo_max_sigma_m,
                )
                self.echo_fused += len(fused)
                echo_nis = nis.tolist()
        out = LocalizerOutput(self.odometry.pose.copy(), self.f0_known, None, None)
        out.echo_nis = echo_nis
        for wheel, jump in self.odometry.glitches[n_glitches:]:
            side = ("left", "right")[wheel]
            text = f"{side} encoder jumped {jump:+.2f} rad in one reading: previous increment used"
            out.events.append(("encoder_glitch", text))
        out.increments = (ds_r, ds_l)
        if self._settle is not None:
            # Readings taken standing still would pile up on a few spots of the buffer.
            self._settle_step(ds_r, ds_l, ranges, out)
        else:
            self._buffer_and_extract(ranges, out)
        if self.ekf is not None:
            out.f0_known, out.pose_f0, out.cov_f0 = True, self.ekf.pose, self.ekf.cov
        return out

    def _buffer_and_extract(self, ranges: np.ndarray, out: LocalizerOutput) -> None:
        self.buffer.add(self.odometry.pose, self.odometry.cov, ranges)
        self._new_since_extract += int(np.isfinite(ranges).sum())
        self._readings_since_extract += 1
        if self._k % self.cfg.extract_every_steps == 0:
            self._extract(out)

    def _extract(self, out: LocalizerOutput) -> None:
        bp = self.buffer.points(self.odometry.pose, self.odometry.cov)
        segs = hough_lines(bp, self.cfg.hough, self.cfg.segment)
        out.scan_base = bp.pts
        reuse = max(1.0, len(bp.ranges) / max(self._new_since_extract, 1))
        self._new_since_extract = 0
        new = bp.age < self._readings_since_extract
        self._readings_since_extract = 0
        lines = [self._wall(s, bp, reuse**self.cfg.reuse_exponent) for s in segs]
        out.lines_base = lines
        if self.ekf is None:
            recency = [float(np.mean(bp.order[s.indices])) for s in segs]
            self._look_for_f0(lines, recency, out)
            return
        keep = [
            i
            for i, ln in enumerate(lines)
            if self.cfg.takes(ln, int(new[segs[i].indices].sum()), self.sonar_range_m)
        ]
        lines = [lines[i] for i in keep]
        if not self._moved_since_update():
            return
        self._update_pose = self.odometry.pose.copy()
        fresh = set(range(len(lines)))  # the lines the divergence test looks at
        n_fresh = self.cfg.divergence_fresh_readings
        if n_fresh is not None:
            recent = bp.age < n_fresh
            need = self.cfg.divergence_fresh_points
            fresh = {i for i, k in enumerate(keep) if recent[segs[k].indices].sum() >= need}
        out.candidates = lines
        skip = set()
        if self.echo_model is not None and not self.cfg.echo_lines:
            # Their returns were fused as echoes already.
            exact_only = self.cfg.echo_exact_walls_only
            skip = {j for j, w in enumerate(self.ekf.map) if w.in_filter or not exact_only}
        fused = self.ekf.update(lines, skip)
        out.nis = [nis for _, nis in fused]
        out.fused = [(lines[m.observation], m.map_index) for m, _ in fused]
        matched = {m.observation for m, _ in fused}
        rest_idx = [i for i in range(len(lines)) if i not in matched]
        rest = [lines[i] for i in rest_idx]
        fitted = set(matched)
        if self.cfg.axis_heading:
            # A lost filter's heading may be far off: no limit then, only the gate.
            done = self.ekf.update_heading(rest, math.inf if self.lost else None)
            out.headings = [(rest[i], axis) for i, _, axis in done]
            fitted |= {rest_idx[i] for i, _, _ in done}
        consistent = bool(out.fused or out.headings)
        if fresh:
            # The test: do the lines of the newest returns fit?
            fresh_fit = bool(fresh & fitted)
            self._misses = 0 if fresh_fit else self._misses + 1
            if fresh_fit and self.lost and not self._lost_by_scene and not self._adopted():
                self.lost, self._offsets = False, []
                out.events.append(("recovered", "lines fit the map again: tracking"))
            if self._misses >= self.cfg.divergence_extractions and not self.lost:
                self._diverged(out)
            elif self.lost and not fresh_fit and self.cfg.relocalise_heading:
                newest = bp.pts[bp.age < n_fresh]
                self._relocalise_heading([lines[i] for i in sorted(fresh)], newest, out)
        if self.known_map is None and not self.lost and (consistent or not self.cfg.axis_heading):
            # A line that agrees with neither a wall nor the axes is no evidence of a new wall
            # while the filter may be off.
            self._grow_map(rest, out)

    def _moved_since_update(self) -> bool:
        """Whether the odometry moved ``update_min_move_m`` or turned ``update_min_turn_deg``
        since the EKF last took lines."""
        last, cfg = self._update_pose, self.cfg
        return last is None or self._odometry_moved(
            last, cfg.update_min_move_m, cfg.update_min_turn_deg
        )

    def _odometry_moved(self, then: np.ndarray, min_m: float, min_deg: float) -> bool:
        """Whether dead reckoning moved ``min_m`` or turned ``min_deg`` since it was at the
        odometry pose ``then``."""
        rel = geo.compose(geo.inverse(then), self.odometry.pose)
        return bool(np.hypot(*rel[:2]) >= min_m or abs(rel[2]) >= math.radians(min_deg))

    def _diverged(self, out: LocalizerOutput) -> None:
        """The innovations say the estimate may be lost. Lines alone cannot say where the
        robot is (a room has many parallel walls), so the filter is not widened here, which
        would let it latch onto the wrong wall: the map stops growing, the buffered points are
        dropped (their registration may span whatever went wrong; all but the newest with
        ``divergence_fresh_readings``), and the next door fix, an unambiguous position,
        re-localises if it fails the gate — or, with ``relocalise_heading``, a heading error
        the lines and the map agree on (``_relocalise_heading``)."""
        self.divergences += 1
        self._lose()
        out.events.append(
            (
                "divergence",
                f"divergence (NIS): {self.cfg.divergence_extractions} extractions whose lines "
                "fit no wall and no axis; the map stops growing until lines fit again or a "
                "door fix re-localises",
            )
        )

    def _lose(self) -> None:
        self.lost, self._adopted_k = True, None
        self.buffer.clear(keep_readings=self.cfg.divergence_fresh_readings or 0)

    def declare_lost(self) -> None:
        """The estimate is lost by other evidence (the navigator's scene check: the echoes
        are not where the scene puts them): as after a divergence, but only a re-localising
        fix, or the check itself (``declare_found``), ends the loss: lines that fit some wall
        at a wrong pose would end it too soon (after a kidnapping, the lines of a pose 0.5 m
        and 20 deg off went on fitting a wall or an axis for up to 120 s)."""
        if self.ekf is None:
            return
        self.lost_alarms += 1
        self._lose()
        self._lost_by_scene = True

    def declare_found(self) -> bool:
        """The estimate is found by other evidence (the scene check: the echoes are where the
        scene puts them): the loss ends, whoever declared it, and True; but not while the
        estimate is a lost fix waiting to be confirmed (``lost_fix_adopt``): False. (A wrong
        fix may explain every echo of a few windows: on slip-burst seed 9 one 3 m and 91 deg
        off explained 60 of 60 on three checks.)"""
        if self._adopted():
            return False
        if self.lost:
            self.found_by_scene += 1
        self.lost, self._lost_by_scene, self._misses, self._offsets = False, False, 0, []
        return True

    def _adopted(self) -> bool:
        """Whether the estimate is a lost fix (``lost_fix_adopt``) taken at most
        ``lost_confirm_readings`` ago and not confirmed: only its confirmation ends the loss."""
        k = self._adopted_k
        return self.lost and k is not None and self._k - k <= self.cfg.lost_confirm_readings

    def _relocalise_heading(
        self, lines: list[Line], newest: np.ndarray, out: LocalizerOutput
    ) -> None:
        """While lost: if the long lines of the newest returns are all off the F0 axes by one
        angle, and were so at the last extractions too, the heading may be off by that angle
        (walls are orthogonal; a heading error turns every wall alike). Echo ghosts in a
        corner line up too, so the turn is checked against the map: the newest returns
        (``newest``, base frame), placed at the best position near the estimate for each
        heading, must land next to occupied cells of a 10-20 s old copy of the grid more often
        with the turned heading than with the present one (by ``relocalise_heading_support``).
        The filter then takes that heading and that position, with the spread of the equally
        good positions (a single wall leaves the position along it open) plus
        ``relocalise_match_sigma_m``."""
        th = self.ekf.pose[2]
        quarter = math.pi / 2
        offs = np.array([geo.wrap_angle(ln.alpha + th) for ln in lines])
        offs = offs - np.round(offs / quarter) * quarter
        w = np.array([ln.length for ln in lines])
        mean = float(np.sum(w * offs) / np.sum(w))
        tol = math.radians(self.cfg.relocalise_heading_tol_deg)
        if np.max(np.abs(offs - mean)) > tol:
            self._offsets = []
            return
        if self._offsets and abs(mean - self._offsets[-1]) > tol:
            self._offsets = []
        self._offsets.append(mean)
        if len(self._offsets) < self.cfg.relocalise_heading_extractions:
            return
        self._offsets = []
        if self.grid is None or len(self._old_near) < 2 or len(newest) < 2:
            return
        turned = np.array([*self.ekf.pose[:2], th - mean])
        r, old = self.cfg.relocalise_search_m, self._old_near[0]
        now, _, _ = self.grid.support(self.ekf.pose, newest, old, r)
        new, xy, cov = self.grid.support(turned, newest, old, r)
        turn = f"heading turn by {-math.degrees(mean):+.1f} deg"
        if new - now < self.cfg.relocalise_heading_support:
            out.events.append(
                ("relocalise_refused", f"{turn} refused: map support {now:.2f} -> {new:.2f}")
            )
            return
        self._misses = 0
        self.heading_relocalisations += 1
        cov = cov + self.cfg.relocalise_match_sigma_m**2 * np.eye(2)
        self.ekf.relocalise_position(xy, cov)
        self.ekf.relocalise_heading(th - mean, float(np.max([ln.cov[0, 0] for ln in lines])))
        moved = float(np.hypot(*(xy - turned[:2])))
        out.events.append(
            (
                "relocalised",
                f"{turn}: {len(lines)} lines of the newest returns off the axes for "
                f"{self.cfg.relocalise_heading_extractions} extractions, map support "
                f"{now:.2f} -> {new:.2f}; moved {100 * moved:.0f} cm to the best match",
            )
        )

    def position_fix(
        self, z: np.ndarray, cov: np.ndarray, confirm: bool = False, echoes: int | None = None
    ) -> tuple[str, str]:
        """Fuse a measured position of the base point in F0 (a door passage), or a measured
        pose (a door approach); returns what happened (``fused``, ``relocalised`` or
        ``refused``) and a line for the event log. The measurement is unambiguous (the robot
        is at that doorway), so one that fails the gate means the filter has drifted beyond
        its covariance: it then re-localises, taking the pose, or the position with the
        heading kept but its variance widened to ``relocalise_sigma_deg`` so that the next
        walls can correct it. With ``confirm`` (a pose fix from less telling surroundings) a
        fix that fails the gate re-localises only when the one before it also failed and,
        carried over by the odometry since, agrees with it (taken at most
        ``fix_confirm_readings`` before); else it is refused and kept for the next. While the
        filter is ``lost`` its covariance says nothing of its error, so such a fix is not
        gated at all: it re-localises when the one before it, taken at most
        ``lost_confirm_readings`` before, agrees within ``lost_confirm_m`` and
        ``lost_confirm_deg`` (and ends the loss), else it is kept for the next; one taken
        before the robot moved ``lost_confirm_move_m`` or turned ``lost_confirm_move_deg``
        since the one kept is refused, which stays kept. With ``lost_fix_adopt`` the one kept
        also becomes the estimate meanwhile, unless ``echoes`` (its window's, if given) are
        fewer than ``lost_fix_adopt_min_echoes``, and the one that confirms it is fused with
        it."""
        z = np.array(z, dtype=float)  # a copy: a pending fix keeps it
        pose = len(z) == 3
        where = f"({z[0]:.3f}, {z[1]:.3f}" + (f", {math.degrees(z[2]):.1f} deg)" if pose else ")")
        what = ("place fix" if confirm else "door approach fix") if pose else "door fix"
        if confirm and pose and self.lost:
            prev = self._pending_fix
            if prev is not None and not self._moved_since(prev):
                return "refused", f"{what} at {where} while lost: where the last one was"
            self._pending_fix = (z, cov, self.odometry.pose.copy(), self._k)
            tol = (self.cfg.lost_confirm_m, self.cfg.lost_confirm_deg)
            if prev is None or not self._fixes_agree(prev, z, *tol, self.cfg.lost_confirm_readings):
                few = echoes is not None and echoes < self.cfg.lost_fix_adopt_min_echoes
                if not self.cfg.lost_fix_adopt or few or not self._lost_by_scene:
                    return "refused", f"{what} at {where} while lost: kept to be confirmed"
                self.ekf.relocalise_position(z, cov)
                self._adopted_k = self._k
                return "refused", f"{what} at {where} while lost: taken, to be confirmed"
            how = "re-localised"
            if self._adopted():
                # The estimate is the kept fix carried by the odometry since: the two, from
                # windows of their own, are fused rather than the second one taken alone.
                self.ekf.update_position(z, cov, math.inf)
                how = "fused with the one taken"
            else:
                self.ekf.relocalise_position(z, cov)
            self._pending_fix = self._adopted_k = None
            self.lost, self._misses, self._offsets = False, 0, []
            self._lost_by_scene = False
            return "relocalised", f"{what} at {where} confirmed while lost: {how}"
        gate = self.cfg.pose_fix_gate if pose else self.cfg.door_fix_gate
        nis = self.ekf.update_position(z, cov, gate)
        if nis is not None:
            self._pending_fix = None
            return "fused", f"{what} at {where} fused (NIS {nis:.1f})"
        off = float(np.hypot(*(z[:2] - self.ekf.pose[:2])))
        if confirm and pose:
            prev = self._pending_fix
            self._pending_fix = (z, cov, self.odometry.pose.copy(), self._k)
            tol = (self.cfg.fix_confirm_m, self.cfg.fix_confirm_deg)
            if prev is None or not self._fixes_agree(prev, z, *tol, self.cfg.fix_confirm_readings):
                return "refused", f"{what} at {where} failed the gate ({100 * off:.0f} cm off)"
            self._pending_fix = None
        self.ekf.relocalise_position(z, cov)
        self.lost, self._misses, self._lost_by_scene = False, 0, False
        if pose:
            return (
                "relocalised",
                f"{what} at {where} failed the gate ({100 * off:.0f} cm off): re-localised",
            )
        # A position that far off may come with a heading error too: let the walls fix it.
        self.ekf.kf.P[2, 2] = max(
            self.ekf.kf.P[2, 2], math.radians(self.cfg.relocalise_sigma_deg) ** 2
        )
        return (
            "relocalised",
            f"{what} at {where} failed the gate ({100 * off:.0f} cm off): re-localised, "
            "heading variance widened",
        )

    def _moved_since(self, prev: tuple) -> bool:
        """Whether the robot moved ``lost_confirm_move_m`` or turned ``lost_confirm_move_deg``
        by dead reckoning since the lost filter's pose fix ``prev`` was taken (or it is more
        than ``lost_confirm_readings`` old, too old to confirm anything: then it gives way to
        the next)."""
        if self._k - prev[3] > self.cfg.lost_confirm_readings:
            return True
        cfg = self.cfg
        return self._odometry_moved(prev[2], cfg.lost_confirm_move_m, cfg.lost_confirm_move_deg)

    def _fixes_agree(
        self, prev: tuple, z: np.ndarray, tol_m: float, tol_deg: float, within: int
    ) -> bool:
        """Whether the pose fix ``prev`` (F0 pose, covariance, odometry pose and reading count
        then), no more than ``within`` readings older and moved by the odometry since, lies
        within ``tol_m`` and ``tol_deg`` of ``z``. (Not by the covariances: a place fix's is
        its RMS error, which its few wrong ones, 10-24 cm off, make wide.)"""
        z0, _, odom0, k0 = prev
        if self._k - k0 > within:
            return False
        moved = geo.compose(z0, geo.compose(geo.inverse(odom0), self.odometry.pose))
        return bool(
            np.hypot(*(z[:2] - moved[:2])) <= tol_m
            and abs(geo.wrap_angle(float(z[2] - moved[2]))) <= math.radians(tol_deg)
        )

    def _wall(self, seg: Segment, bp: BufferPoints, reuse: float) -> Line:
        """The wall with its covariance for the filter, as ``line_drift`` says."""
        if self.cfg.line_drift == "walk":
            walk = drift_refit(seg.line, bp, seg.indices, self.cfg.hough.sigma_range_m)
            # The refit's covariance has the drift its returns share and their noise once;
            # the noise part (the fit's covariance) takes the reuse.
            return self._floored(walk, walk.cov + (reuse - 1.0) * seg.line.cov)
        return self._inflate(seg.line, reuse, _common_drift(bp, seg.indices))

    def _inflate(self, line: Line, reuse: float, drift: tuple[np.ndarray, float]) -> Line:
        """The fit's covariance times ``reuse``, plus the odometry drift its points share (an
        error of the relative pose moves them all together, which the fit, treating them as
        independent, averages away), plus the floors."""
        c = line.cov * reuse
        d_pos, var_th = drift
        n = np.array([math.cos(line.alpha), math.sin(line.alpha)])
        c = c + np.diag([var_th, max(float(n @ d_pos @ n), 0.0)])
        return self._floored(line, c)

    def _floored(self, line: Line, cov: np.ndarray) -> Line:
        """``line`` with the covariance ``cov`` plus the floors."""
        fa = math.radians(self.cfg.line_sigma_alpha_floor_deg) ** 2
        fr = self.cfg.line_sigma_r_floor_m**2
        return Line(line.alpha, line.r, cov + np.diag([fa, fr]), line.n_points, line.t0, line.t1)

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
        if cfg.f0_settle_readings > 0:
            tilt = math.radians(cfg.f0_settle_tilt_deg)
            xy, yaw = self.robot.sonar_xy, self.robot.sonar_yaw
            averages = []
            for wall in (corner.x_wall, corner.y_wall):
                seeing = pairs_seeing(wall, self._pairs, xy, yaw, tilt, self.sonar_range_m)
                averages.append(PairAverage(wall, seeing, xy, yaw, tilt) if seeing else None)
            if any(a is not None for a in averages):
                self._settle = _Settle(corner, self.odometry.pose.copy(), averages)
                out.settling = True
                names = [
                    f"the {axis} wall with sonars "
                    + ", ".join(f"{i + 1}/{j + 1}" for i, j in a.pairs)
                    for axis, a in zip(("x-axis", "y-axis"), averages, strict=True)
                    if a is not None
                ]
                text = f"F0 corner seen: standing still to measure {' and '.join(names)}"
                out.events.append(("f0_settle", text))
                return
        self._found(corner, out, "")

    def _settle_step(self, ds_r: float, ds_l: float, ranges: np.ndarray, out) -> None:
        """One reading while F0's corner is measured: the robot is asked to stand still, and
        the readings it takes standing still feed the pair averages (a pair needs no
        registration). Moving again clears them: they would mix two poses."""
        s = self._settle
        s.readings += 1
        if abs(ds_r) + abs(ds_l) > 1e-4:  # still moving (the stop takes a reading or two)
            s.still = 0
            for a in s.averages:
                if a is not None:
                    a.clear()
        else:
            s.still += 1
            for a in s.averages:
                if a is not None:
                    a.add(ranges)
        cfg = self.cfg
        if s.still < cfg.f0_settle_readings and s.readings < 2 * cfg.f0_settle_readings:
            out.settling = True
            return
        # The corner's walls, found at the detection, in the base frame of now.
        rel = geo.compose(geo.inverse(self.odometry.pose), s.odom_pose)
        walls = [_moved(w, rel) for w in (s.corner.x_wall, s.corner.y_wall)]
        measured = []
        floor_a = math.radians(0.05)
        for k, a in enumerate(s.averages):
            line = None if a is None else a.line(cfg.f0_settle_min_pairs, floor_a, 0.001)
            if line is not None:
                walls[k] = line
                measured.append((k, line))
        corner = None
        if measured:
            keep = min(measured, key=lambda m: m[1].cov[0, 0])
            corner = corner_of(walls[0], walls[1], walls[keep[0]])
        if corner is None:
            self._settle = None
            self._found(_moved_corner(s.corner, rel), out, "; the side sonars measured no wall")
            return
        self._settle = None
        texts = [
            f"{('x', 'y')[k]}-axis wall {math.degrees(line.alpha):.2f} deg "
            f"+/- {math.degrees(math.sqrt(line.cov[0, 0])):.2f} "
            f"({len(s.averages[k])} pair readings)"
            for k, line in measured
        ]
        self._found(corner, out, f"; standing still {s.still} readings: {', '.join(texts)}")

    def _found(self, corner: Corner, out: LocalizerOutput, how: str) -> None:
        out.corner = corner
        self._start_tracking(corner.robot_in_f0, corner.cov, corner)
        p = corner.robot_in_f0
        out.events.append(
            (
                "f0_found",
                f"F0 found: robot at ({p[0]:.3f}, {p[1]:.3f}, {math.degrees(p[2]):.1f} deg) "
                f"in F0{how}",
            )
        )

    def _grow_map(self, lines: list[Line], out: LocalizerOutput) -> None:
        cfg = self.cfg
        pose, P = self.ekf.pose, self.ekf.cov
        for ln in lines:
            if ln.n_points < cfg.map_add_min_points or ln.length < cfg.map_add_min_length_m:
                continue
            wall, J_pose, J_line = wall_in_f0(ln, pose, P, jacobians=True)
            if any(
                m.facing == wall.facing
                and abs(geo.wrap_angle(wall.alpha - m.alpha)) < math.radians(10)
                and abs(wall.r - m.r) < 0.3
                for m in self.ekf.map
            ):
                continue  # a known wall that missed the gate: not a new one
            snapped = round(wall.alpha / (math.pi / 2)) * (math.pi / 2)
            snaps = abs(geo.wrap_angle(wall.alpha - snapped)) < math.radians(cfg.map_snap_deg)
            if cfg.map_axis_aligned_only and not snaps:
                continue
            if snaps:
                wall, J_snap = snap_wall(wall, snapped, jacobian=True)
            wall.name = f"wall {len(self.ekf.map) + 1}"
            t = wall.along(geo.transform_points(pose, ln.endpoints()))
            wall.t0, wall.t1 = float(t.min()), float(t.max())
            if snaps and cfg.wall_states:
                g_line = (J_snap @ J_line)[1]
                self.ekf.add_wall_state(wall, (J_snap @ J_pose)[1], float(g_line @ ln.cov @ g_line))
            else:
                self.ekf.map.append(wall)
            out.added.append((ln, len(self.ekf.map) - 1))
            out.events.append(
                (
                    "map_line",
                    f"new wall in the map: alpha {math.degrees(wall.alpha):.1f} deg, "
                    f"r {wall.r:.3f} m (sigma {100 * math.sqrt(wall.cov[1, 1]):.1f} cm)",
                )
            )


@dataclass
class _Settle:
    """F0's corner as found (base frame at ``odom_pose``) while its walls are measured."""

    corner: Corner
    odom_pose: np.ndarray
    averages: list[PairAverage | None]  # x-axis wall, y-axis wall (None: no pair sees it)
    readings: int = 0
    still: int = 0  # readings in a row standing still


def _moved(line: Line, rel: np.ndarray) -> Line:
    """``line`` given in the frame whose pose is ``rel`` (in the frame wanted)."""
    alpha, r = line_in_frame(line, rel)
    ends = geo.transform_points(rel, line.endpoints())
    t = np.sort(ends @ np.array([-math.sin(alpha), math.cos(alpha)]))
    return Line(alpha, r, line.cov, line.n_points, float(t[0]), float(t[1]))


def _moved_corner(corner: Corner, rel: np.ndarray) -> Corner:
    """``corner`` seen from a base frame moved to ``rel`` (the old base frame's pose in it)."""
    return Corner(
        geo.compose(rel, corner.f0_in_base),
        geo.compose(geo.inverse(corner.f0_in_base), geo.inverse(rel)),
        corner.cov,
        _moved(corner.x_wall, rel),
        _moved(corner.y_wall, rel),
    )


def _common_drift(bp: BufferPoints, idx: np.ndarray) -> tuple[np.ndarray, float]:
    """Mean odometry drift (position 2 x 2, heading variance) of the points ``idx``."""
    if len(idx) == 0:
        return np.zeros((2, 2)), 0.0
    return bp.drift_pos[idx].mean(axis=0), float(bp.drift_th[idx].mean())


def scene_line_map(scene: CompiledScene, min_length_m: float) -> list[MapLine]:
    """The scene's sonar-visible faces at least ``min_length_m`` long as map walls in F0 (each
    seen from the side its outward normal points to)."""
    to_f0 = geo.inverse(scene.f0_pose)
    seg = scene.sonar
    keep = np.hypot(*(seg.b - seg.a).T) >= min_length_m
    a = geo.transform_points(to_f0, seg.a[keep])
    b = geo.transform_points(to_f0, seg.b[keep])
    c, s = math.cos(to_f0[2]), math.sin(to_f0[2])
    n_out = seg.n[keep] @ np.array([[c, s], [-s, c]])  # rotated into F0
    walls = []
    for k in range(len(a)):
        n, facing = -n_out[k], 1  # the normal from the F0 origin's side
        r = float(a[k] @ n)
        if r < 0:
            n, r, facing = -n, -r, -1
        m = MapLine(math.atan2(n[1], n[0]), r, f"scene face {k + 1}", facing=facing)
        t = m.along(np.array([a[k], b[k]]))
        m.t0, m.t1 = float(t.min()), float(t.max())
        walls.append(m)
    return walls


_FLIP = np.diag([1.0, -1.0])  # (alpha, r) -> (alpha + pi, -r), to first order


def wall_in_f0(line: Line, pose: np.ndarray, pose_cov: np.ndarray, jacobians: bool = False):
    """A line seen from ``pose`` (base frame) as a map wall in F0, with the covariance of its
    (alpha, r) from the line's and the pose's, and the side it faces (the robot's). With
    ``jacobians`` also d(alpha, r) / d(pose) (2 x 3) and d(alpha, r) / d(line) (2 x 2)."""
    alpha = line.alpha + pose[2]
    ca, sa = math.cos(alpha), math.sin(alpha)
    r = line.r + pose[0] * ca + pose[1] * sa
    u = -pose[0] * sa + pose[1] * ca  # dr / dalpha
    J_pose = np.array([[0.0, 0.0, 1.0], [ca, sa, u]])
    J_line = np.array([[1.0, 0.0], [u, 1.0]])
    facing = 1
    if r < 0:
        alpha, r, facing = alpha + math.pi, -r, -1
        J_pose, J_line = _FLIP @ J_pose, _FLIP @ J_line
    cov = J_pose @ pose_cov @ J_pose.T + J_line @ line.cov @ J_line.T
    wall = MapLine(geo.wrap_angle(alpha), r, facing=facing, cov=cov)
    return (wall, J_pose, J_line) if jacobians else wall


def snap_wall(wall: MapLine, axis: float, jacobian: bool = False):
    """``wall`` turned to the direction ``axis`` about the foot of its normal (indoor walls are
    orthogonal): its angle becomes exact and its r follows the foot. With ``jacobian`` also
    d(alpha, r)_snapped / d(alpha, r) (2 x 2)."""
    d = wall.alpha - axis
    r = wall.r * math.cos(d)
    J = np.array([[0.0, 0.0], [-wall.r * math.sin(d), math.cos(d)]])
    alpha, facing = geo.wrap_angle(axis), wall.facing
    if r < 0:
        alpha, r, facing = geo.wrap_angle(axis + math.pi), -r, -facing
        J = _FLIP @ J
    snapped = MapLine(alpha, r, facing=facing, cov=J @ wall.cov @ J.T)
    return (snapped, J) if jacobian else snapped
