"""Pose-graph smoothing in F0 with GTSAM: odometry between keyframes, wall lines as factors.

Keyframes are taken every ``keyframe_m`` of travel or ``keyframe_deg`` of turn, and at every
step where the localiser extracted a long line or measured a position (so that each factor
sits on the pose it was measured from). Factors:

* a prior on the first keyframe: the pose and covariance the F0 bootstrap gave the EKF;
* ``BetweenFactorPose2`` between consecutive keyframes: the relative motion integrated from the
  wheel increments with the (k_r, k_l) model, its covariance mapped into the body frame of the
  end pose (gtsam's tangent space), floored so that a robot standing still is not a singular
  constraint;
* a line observed in the base frame, matched (by the EKF's gated one-to-one association) to a
  map wall: a unary factor for a wall with a fixed (alpha, r) (the two F0 walls, or every wall
  of a known map), a binary one to a landmark for a wall found during the run. Snapped walls
  (indoor walls along the F0 axes) have a prior on their angle;
* a line fused only for its heading (it matched no wall, its direction is the nearest F0 axis):
  a unary 1-dof factor on theta;
* a measured position (a door passage, ``navigation.behaviours.DoorPass.fix``): a
  ``PoseTranslationPrior2D``; a measured pose (a door approach, ``navigation.doorfix``): a
  ``PriorFactorPose2``.

Line factors come in two forms (``GraphConfig.factors``), the same measurement to first order:

* ``builtin`` (default): gtsam's own factors, no Python in the optimiser. A line seen from a
  pose fixes the heading and the distance to the wall, not the position along it, so a wall
  with a fixed (alpha, r) is a ``PriorFactorPose2`` on the heading the line implies and a
  position on the wall (the estimate's projection), whose information matrix holds the line's
  (alpha, r) information in those two directions and almost none (sigma 100 m) along the wall.
  A wall landmark is a ``Pose2`` (a point of the wall, its normal's angle), and an observation
  a ``BetweenFactorPose2`` with the same kind of information: the wall's angle in the base
  frame and the point's distance from the observed line (``wall_prior``, ``wall_between``,
  ``heading_prior``);
* ``custom``: Python ``CustomFactor``s on the (alpha, r) model itself (``line_error``), the
  reference the built-in form is tested against. gtsam's binding hands each call a copy of the
  whole ``Values``, so an optimisation costs the square of the graph's size (1,200 keyframes:
  over a second for the batch, against about 35 ms built in; ``make bench``).

Line factors use a robust kernel (Huber by default, Cauchy as an option). The measurement
model and its Jacobian are the EKF's (``slam.ekf.predict_line``); gtsam wants the Jacobian in
the pose's local (body) coordinates, H = J_world blockdiag(R(theta), 1).

iSAM2 runs online (only the new factors and values go into each update), in windows of
``isam2_window_keyframes``: gtsam 4.3.0's update walks the whole Bayes tree every time (the
update took 0.03 ms at the start of a 6,000-keyframe chain and 0.64 ms at its end; upstream
gtsam#2800 removes the walk), so when a window is full a fresh iSAM2 starts from the newest
keyframe and the landmarks, each with its estimate and marginal covariance as a prior, and the
older keyframes keep their last estimates. At the end a Levenberg-Marquardt batch over the
whole graph starts from those estimates. Then every long line of
the run is paired again with the map walls from the smoothed poses (``reassociate``: gates on
r that shrink round by round, 0.6, 0.3 and 0.15 m, and 5 deg on alpha; one wall or none) and
the graph is optimised again after each round: the EKF's gate, drawn around a drifted
estimate, rejects walls the smoother can place. A pair the EKF did not make, off by more
than the last gate, also needs the smoothed pose to explain half of its distance residual at
the EKF's pose (``reassociate_explained``): where the two poses agree, a line 0.6 m off a
wall is a surface in front of it (a sweep run's graph, 0.34 m off, paired 25 s of lines of
an unmapped face 0.6 m nearer than the F0 x-axis wall with it). Last, the marginal
covariances of the keyframes.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Literal

import gtsam
import numpy as np
from gtsam.symbol_shorthand import L, X
from pydantic import Field

from sim.geometry import wrap_angle
from sim.strict import StrictModel
from slam.ekf import MapLine, map_line_jacobian, predict_line
from slam.lines import Line
from slam.odometry import OdometryConfig, propagate


class GraphConfig(StrictModel):
    enabled: bool = Field(True, description="build and optimise the pose graph")
    keyframe_m: float = Field(0.2, gt=0, description="a keyframe every this much travel [m]")
    keyframe_deg: float = Field(10.0, gt=0, description="... or this much turn [deg]")
    factors: Literal["builtin", "custom"] = Field(
        "builtin",
        description="line factors as gtsam's PriorFactorPose2 / BetweenFactorPose2 with the "
        "line's information (fast), or as Python CustomFactors on the (alpha, r) model (the "
        "reference; slow on large graphs)",
    )
    robust: Literal["huber", "cauchy", "none"] = Field("huber", description="line-factor kernel")
    huber_k: float = Field(1.345, gt=0)
    cauchy_k: float = Field(2.3849, gt=0)
    relinearize_threshold: float = Field(0.1, gt=0)
    relinearize_skip: int = Field(1, ge=1)
    isam2_window_keyframes: int = Field(
        500,
        ge=0,
        description="start a fresh iSAM2 every this many keyframes, from the newest one and the "
        "landmarks with their marginals, so that an update costs the same after an hour "
        "(0: one iSAM2 for the whole run)",
    )
    wall_axis_sigma_deg: float = Field(
        0.25, gt=0, description="prior on the angle of walls snapped to the F0 axes"
    )
    motion_sigma_floor_m: float = Field(1e-3, gt=0)
    motion_sigma_floor_deg: float = Field(0.05, gt=0)
    batch_max_iterations: int = Field(100, ge=1)
    marginals: bool = Field(True, description="marginal covariances of the optimised keyframes")
    reassociate_gates_m: list[float] = Field(
        [0.6, 0.3, 0.15],
        description="after the first batch, pair every long line again with the map walls from "
        "the smoothed poses and optimise again, once per gate on |r - r_hat| [m] (empty: keep "
        "the EKF's pairs)",
    )
    reassociate_gate_deg: float = Field(5.0, gt=0, description="... and on |alpha - alpha_hat|")
    reassociate_headings: bool = Field(
        True,
        description="... and a line that fits no wall but lies along an F0 axis within that "
        "angle (from the smoothed pose) constrains the heading (else: only where the EKF did)",
    )
    reassociate_margin_m: float = Field(
        1.0, ge=0, description="... the line overlaps the wall's seen stretch up to this margin"
    )
    reassociate_explained: float = Field(
        0.5,
        ge=0,
        le=1,
        description="... and a line the EKF did not pair with that wall, off it by more than the "
        "last gate, only if the smoothed pose explains this share of its distance residual at "
        "the EKF's pose (0: the gates alone). A surface in front of a wall is not the wall just "
        "because the gate is wide",
    )
    log_every_keyframes: int = Field(25, ge=1, description="send the graph to the .rrd every N")


def _body(theta: float) -> np.ndarray:
    """blockdiag(R(theta)^T, 1): world-frame perturbations of a pose into its body frame."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


def line_error(pose: np.ndarray, wall: MapLine, obs: Line):
    """Residual h(pose, wall) - z (angle wrapped) and its Jacobians: (e, H_pose_body, H_wall)."""
    z_hat, H = predict_line(pose, wall)
    e = np.array([wrap_angle(float(z_hat[0] - obs.alpha)), z_hat[1] - obs.r])
    H_body = H @ _body(pose[2]).T  # J_world blockdiag(R(theta), 1)
    return e, H_body, map_line_jacobian(pose, wall)


def _pose(values, key) -> np.ndarray:
    p = values.atPose2(key)
    return np.array([p.x(), p.y(), p.theta()])


# The built-in form. A line fixes two of the three directions of a pose (or of a wall point
# relative to a pose); the third gets this sigma, so that the information matrix is regular
# and the position along the wall is left to the other factors.
SLIDE_SIGMA_M = 100.0


def _information(J: np.ndarray, cov: np.ndarray, free: np.ndarray) -> np.ndarray:
    """Information (3 x 3) of an error whose constrained part is ``J e`` (2 x 3, covariance
    ``cov``) and whose direction ``free`` is all but unconstrained."""
    info = J.T @ np.linalg.inv(cov) @ J + np.outer(free, free) / SLIDE_SIGMA_M**2
    return 0.5 * (info + info.T)


def wall_prior(pose: np.ndarray, wall: MapLine, obs: Line) -> tuple[gtsam.Pose2, np.ndarray]:
    """A line seen from ``pose`` (the estimate) matched to the fixed wall ``wall``, as a prior
    on the pose: (prior pose, information in gtsam's local coordinates of the prior).

    The line says theta = alpha - alpha_b (+ pi from behind the wall's normal) and n . p = r -
    s r_b (s = +1 on the side of the F0 origin). The prior sits on that heading and on the
    estimate's projection onto that line of positions; its error's normal component u . e_xy
    (u: the wall normal in the prior's frame) and theta get the line's covariance, mapped by
    d(theta, n . p)/d(alpha_b, r_b) = diag(-1, -s)."""
    c, s_ = math.cos(wall.alpha), math.sin(wall.alpha)
    side = 1.0 if wall.r - (pose[0] * c + pose[1] * s_) >= 0.0 else -1.0
    theta = wrap_angle(wall.alpha - obs.alpha + (0.0 if side > 0 else math.pi))
    d = wall.r - side * obs.r
    n = np.array([c, s_])
    p0 = pose[:2] + (d - float(n @ pose[:2])) * n
    u = np.array([math.cos(wall.alpha - theta), math.sin(wall.alpha - theta)])
    J = np.array([[0.0, 0.0, 1.0], [u[0], u[1], 0.0]])  # (theta, normal offset) from e
    D = np.diag([1.0, side])  # (alpha_b, r_b) noise -> (e_theta, normal offset) noise
    info = _information(J, D @ obs.cov @ D, np.array([-u[1], u[0], 0.0]))
    return gtsam.Pose2(p0[0], p0[1], theta), info


def heading_prior(pose: np.ndarray, axis: float, obs: Line) -> tuple[gtsam.Pose2, np.ndarray]:
    """A line along the F0 axis ``axis`` seen from ``pose``: a prior on theta = axis - alpha_b
    with the line's alpha variance, almost none on the position."""
    info = np.diag([SLIDE_SIGMA_M**-2, SLIDE_SIGMA_M**-2, 1.0 / obs.cov[0, 0]])
    return gtsam.Pose2(pose[0], pose[1], wrap_angle(axis - obs.alpha)), info


def landmark_pose(wall: MapLine) -> gtsam.Pose2:
    """A wall as a landmark: a point of it (the middle of its seen stretch, else the foot of
    its normal) and the angle of its normal."""
    c, s_ = math.cos(wall.alpha), math.sin(wall.alpha)
    t = 0.0 if wall.t0 is None or wall.t1 is None else 0.5 * (wall.t0 + wall.t1)
    return gtsam.Pose2(wall.r * c - t * s_, wall.r * s_ + t * c, wall.alpha)


def landmark_wall(w: gtsam.Pose2, like: MapLine) -> MapLine:
    """The (alpha, r) wall of landmark ``w``, with ``like``'s name, stretch, facing and cov."""
    alpha, r, facing = w.theta(), math.cos(w.theta()) * w.x() + math.sin(w.theta()) * w.y(), 1
    if r < 0.0:  # only if the wall crossed the F0 origin: keep r >= 0
        alpha, r, facing = wrap_angle(alpha + math.pi), -r, -1
    return MapLine(alpha, r, like.name, like.t0, like.t1, facing * like.facing, like.cov)


def wall_between(pose: np.ndarray, w: gtsam.Pose2, obs: Line) -> tuple[gtsam.Pose2, np.ndarray]:
    """A line seen from ``pose`` matched to landmark ``w`` (both estimates), as the measured
    pose of the landmark in the base frame: (measurement, information in its local
    coordinates).

    The measurement's angle is the wall normal's in the base frame, alpha_b (- pi from behind
    the normal); its position is the point of the observed line level with the landmark's
    point (anchor t along the line), so that its error's x component is the landmark point's
    distance from the observed line: e_x = s (t d alpha_b - d r_b), e_theta = -d alpha_b; y,
    along the wall, is free."""
    c, s_ = math.cos(pose[2]), math.sin(pose[2])
    q = np.array([w.x() - pose[0], w.y() - pose[1]])
    q = np.array([c * q[0] + s_ * q[1], -s_ * q[0] + c * q[1]])  # the point, base frame
    na = np.array([math.cos(obs.alpha), math.sin(obs.alpha)])
    # The wall normal (direction of w's x axis) seen in the base frame is alpha - theta; the
    # observed normal points from the robot to the wall, alpha_b: they agree on the F0
    # origin's side (s = +1) and are opposite behind it.
    side = 1.0 if math.cos(wrap_angle(w.theta() - pose[2] - obs.alpha)) >= 0.0 else -1.0
    theta = wrap_angle(obs.alpha + (0.0 if side > 0 else math.pi))
    da = np.array([-na[1], na[0]])
    t = float(da @ q)
    z = obs.r * na + t * da
    J = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # (normal offset, theta) from e
    D = np.array([[side * t, -side], [-1.0, 0.0]])  # (alpha_b, r_b) noise -> those
    info = _information(J, D @ obs.cov @ D.T, np.array([0.0, 1.0, 0.0]))
    return gtsam.Pose2(z[0], z[1], theta), info


@dataclass
class GraphResult:
    key_steps: np.ndarray  # (K,) control step of each keyframe
    online: np.ndarray  # (K, 3) iSAM2 estimate at the end of the run
    optimised: np.ndarray  # (K, 3) after the batch optimisation
    cov: np.ndarray  # (K, 3, 3) marginal covariances, F0 axes (NaN if not computed)
    stats: dict = field(default_factory=dict)
    walls: dict[int, tuple[float, float]] = field(default_factory=dict)  # landmark: (alpha, r)


class PoseGraph:
    """Feed it every control step after F0 is known (``step``); ``finish`` optimises."""

    def __init__(self, cfg: GraphConfig, robot, odometry: OdometryConfig):
        self.cfg = cfg
        self.track, self.offset = odometry.track_m(robot), robot.axle_offset_m
        self.odometry = odometry
        self.graph = gtsam.NonlinearFactorGraph()  # every factor, for the batch at the end
        self.base = gtsam.NonlinearFactorGraph()  # all but the re-associated line factors
        # (keyframe, line, heading axis, the wall the EKF paired it with)
        self.lines: list[tuple[int, Line, float | None, int | None]] = []
        self.initial = gtsam.Values()
        self.isam = self._new_isam()
        self._window0 = 0  # first keyframe of the current iSAM2 window
        self._frozen: list[np.ndarray] = []  # the older windows' last estimates, (n, 3) each
        self._new_f = gtsam.NonlinearFactorGraph()
        self._new_v = gtsam.Values()
        self.key_steps: list[int] = []
        self.landmarks: set[int] = set()
        self._rel = np.zeros(3)
        self._rel_cov = np.zeros((3, 3))
        self._isam_s: list[float] = []
        self.n_line = self.n_heading = 0
        if cfg.robust == "huber":
            self._kernel = gtsam.noiseModel.mEstimator.Huber.Create(cfg.huber_k)
        elif cfg.robust == "cauchy":
            self._kernel = gtsam.noiseModel.mEstimator.Cauchy.Create(cfg.cauchy_k)
        else:
            self._kernel = None

    @property
    def started(self) -> bool:
        return bool(self.key_steps)

    def _noise(self, cov: np.ndarray, robust: bool):
        return self._robust(gtsam.noiseModel.Gaussian.Covariance(np.asarray(cov, float)), robust)

    def _info_noise(self, info: np.ndarray, robust: bool):
        return self._robust(gtsam.noiseModel.Gaussian.Information(info), robust)

    def _robust(self, base, robust: bool):
        if robust and self._kernel is not None:
            return gtsam.noiseModel.Robust.Create(self._kernel, base)
        return base

    def _add(self, factor, base: bool = True) -> None:
        self.graph.add(factor)
        self._new_f.add(factor)
        if base:
            self.base.add(factor)

    # ---------------------------------------------------------------------------------------
    def start(self, k: int, pose_f0: np.ndarray, cov_f0: np.ndarray) -> None:
        """The first keyframe at step ``k`` with the F0 bootstrap's pose and covariance."""
        B = _body(pose_f0[2])
        self._keyframe(k, pose_f0)
        self._add(
            gtsam.PriorFactorPose2(
                X(0), gtsam.Pose2(*pose_f0), self._noise(B @ cov_f0 @ B.T, False)
            )
        )
        self._flush()

    def _keyframe(self, k: int, guess: np.ndarray) -> int:
        i = len(self.key_steps)
        self.key_steps.append(k)
        v = gtsam.Pose2(*guess)
        self.initial.insert(X(i), v)
        self._new_v.insert(X(i), v)
        return i

    def step(
        self,
        k: int,
        ds_r: float,
        ds_l: float,
        guess_f0: np.ndarray,
        fused: list[tuple[Line, int]],
        headings: list[tuple[Line, float]],
        added: list[tuple[Line, int]],
        line_map: list[MapLine],
        candidates: list[Line] = (),
        fix: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> bool:
        """One control step: the wheel increments, the EKF pose (the new keyframe's initial
        value), the lines fused with map walls (index), fused for heading only (axis), the
        lines that created new walls, and every line long enough for an update (kept for the
        re-association at the end), and a measured position (xy, covariance in F0) such as
        a door passage gives. Returns whether a keyframe was made."""
        self._rel, F, Q = propagate(self._rel, ds_r, ds_l, self.track, self.offset, self.odometry)
        self._rel_cov = F @ self._rel_cov @ F.T + Q
        observed = bool(fused or headings or added or candidates or fix is not None)
        moved = math.hypot(*self._rel[:2]) >= self.cfg.keyframe_m or abs(
            self._rel[2]
        ) >= math.radians(self.cfg.keyframe_deg)
        if not (observed or moved):
            return False
        i = self._keyframe(k, guess_f0)
        B = _body(self._rel[2])
        floor = np.diag(
            [self.cfg.motion_sigma_floor_m**2] * 2
            + [math.radians(self.cfg.motion_sigma_floor_deg) ** 2]
        )
        self._add(
            gtsam.BetweenFactorPose2(
                X(i - 1),
                X(i),
                gtsam.Pose2(*self._rel),
                self._noise(B @ self._rel_cov @ B.T + floor, False),
            )
        )
        self._rel, self._rel_cov = np.zeros(3), np.zeros((3, 3))
        made = {id(obs) for obs, _ in added}
        # A line that made a wall: its wall factor says it all (no heading factor besides).
        headings = [(obs, axis) for obs, axis in headings if id(obs) not in made]
        pose = np.asarray(guess_f0, dtype=float)
        for obs, j in added:  # a new wall and the line that found it: kept in every round
            self._new_landmark(j, line_map[j])
            self._add(self._line_factor(i, pose, obs, j, line_map[j]))
        for obs, j in fused:
            self._add(self._line_factor(i, pose, obs, j, line_map[j]), base=False)
        for obs, axis in headings:
            self._add(self._heading_factor(i, pose, obs, axis), base=False)
        self.n_line += len(fused) + len(added)
        self.n_heading += len(headings)
        if fix is not None and len(fix[0]) == 2:  # a translation prior (F0 axes: gtsam's
            xy, cov = fix  # error is in the world frame)
            self._add(gtsam.PoseTranslationPrior2D(X(i), gtsam.Point2(*xy), self._noise(cov, True)))
        elif fix is not None:  # a pose prior: its error is in the measured pose's frame
            z, cov = fix
            J = _body(float(z[2]))
            noise = self._noise(J @ cov @ J.T, True)
            self._add(gtsam.PriorFactorPose2(X(i), gtsam.Pose2(*z), noise))
        axis_of = {id(obs): axis for obs, axis in headings}
        wall_of = {id(obs): j for obs, j in fused}
        self.lines.extend(
            (i, obs, axis_of.get(id(obs)), wall_of.get(id(obs)))
            for obs in candidates
            if id(obs) not in made
        )
        self._flush()
        return True

    def _new_isam(self):
        p = gtsam.ISAM2Params()
        p.setRelinearizeThreshold(self.cfg.relinearize_threshold)
        p.relinearizeSkip = self.cfg.relinearize_skip
        return gtsam.ISAM2(p)

    def _flush(self) -> None:
        """One iSAM2 update with the factors and values added since the last one; a new
        window when this one is full."""
        t0 = time.perf_counter()
        self.isam.update(self._new_f, self._new_v)
        self._new_f = gtsam.NonlinearFactorGraph()
        self._new_v = gtsam.Values()
        newest = len(self.key_steps) - 1
        window = self.cfg.isam2_window_keyframes
        if window and newest - self._window0 >= window:
            self._next_window(newest)
        self._isam_s.append(time.perf_counter() - t0)

    def _next_window(self, newest: int) -> None:
        """Freeze the estimates of the keyframes before ``newest`` and start a fresh iSAM2
        from ``newest`` and the landmarks, each with a prior of its estimate and marginal
        covariance (their correlations are dropped: this is the online estimate only; the
        batch at the end has every factor)."""
        est = self.isam.calculateEstimate()
        self._frozen.append(
            np.array([_pose(est, X(i)) for i in range(self._window0, newest)]).reshape(-1, 3)
        )
        factors, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
        for key in [X(newest), *(L(j) for j in sorted(self.landmarks))]:
            noise = gtsam.noiseModel.Gaussian.Covariance(self.isam.marginalCovariance(key))
            if key != X(newest) and self.cfg.factors == "custom":
                v = est.atVector(key)
                factors.add(gtsam.PriorFactorVector(key, v, noise))
            else:
                v = est.atPose2(key)
                factors.add(gtsam.PriorFactorPose2(key, v, noise))
            values.insert(key, v)
        self.isam = self._new_isam()
        self.isam.update(factors, values)
        self._window0 = newest

    def _new_landmark(self, j: int, wall: MapLine) -> None:
        if j in self.landmarks:
            return
        self.landmarks.add(j)
        axis = round(wall.alpha / (math.pi / 2)) * (math.pi / 2)
        snapped = abs(wrap_angle(wall.alpha - axis)) < 1e-9  # along an F0 axis: a prior on it
        sigma_a = math.radians(self.cfg.wall_axis_sigma_deg)
        if self.cfg.factors == "builtin":
            v = landmark_pose(wall)
            prior = gtsam.PriorFactorPose2(
                L(j), v, self._info_noise(np.diag([SLIDE_SIGMA_M**-2] * 2 + [sigma_a**-2]), False)
            )
        else:
            v = np.array([wall.alpha, wall.r])
            prior = gtsam.PriorFactorVector(
                L(j), v, gtsam.noiseModel.Diagonal.Sigmas(np.array([sigma_a, 100.0]))
            )
        self.initial.insert(L(j), v)
        self._new_v.insert(L(j), v)
        if snapped:
            self._add(prior)

    def _landmark(self, values, j: int, like: MapLine) -> MapLine:
        """Landmark ``j``'s wall in ``values``."""
        if self.cfg.factors == "builtin":
            return landmark_wall(values.atPose2(L(j)), like)
        a, r = values.atVector(L(j))
        return MapLine(a, r, like.name, like.t0, like.t1, like.facing, like.cov)

    def _line_factor(self, i: int, pose, obs: Line, j: int, wall: MapLine, values=None):
        """The factor of line ``obs`` seen from keyframe ``i`` (estimate ``pose``) matched to
        wall ``j`` (a landmark's estimate is taken from ``values`` if given)."""
        if self.cfg.factors == "builtin":
            if wall.cov is None:  # a wall with a fixed (alpha, r): unary
                prior, info = wall_prior(pose, wall, obs)
                return gtsam.PriorFactorPose2(X(i), prior, self._info_noise(info, True))
            self._new_landmark(j, wall)
            w = (self.initial if values is None else values).atPose2(L(j))
            z, info = wall_between(pose, w, obs)
            return gtsam.BetweenFactorPose2(X(i), L(j), z, self._info_noise(info, True))
        noise = self._noise(obs.cov, True)
        if wall.cov is None:  # a wall with a fixed (alpha, r): unary
            fixed = MapLine(wall.alpha, wall.r, facing=wall.facing)

            def unary(this, values, H, obs=obs, fixed=fixed):
                e, Hp, _ = line_error(_pose(values, this.keys()[0]), fixed, obs)
                if H is not None:
                    H[0] = Hp
                return e

            return gtsam.CustomFactor(noise, [X(i)], unary)
        self._new_landmark(j, wall)

        def binary(this, values, H, obs=obs, facing=wall.facing):
            keys = this.keys()
            a, r = values.atVector(keys[1])
            e, Hp, Hw = line_error(_pose(values, keys[0]), MapLine(a, r, facing=facing), obs)
            if H is not None:
                H[0], H[1] = Hp, Hw
            return e

        return gtsam.CustomFactor(noise, [X(i), L(j)], binary)

    def _heading_factor(self, i: int, pose, obs: Line, axis: float):
        if self.cfg.factors == "builtin":
            prior, info = heading_prior(pose, axis, obs)
            return gtsam.PriorFactorPose2(X(i), prior, self._info_noise(info, True))
        noise = self._noise(obs.cov[:1, :1], True)

        def heading(this, values, H, obs=obs, axis=axis):
            th = values.atPose2(this.keys()[0]).theta()
            if H is not None:
                H[0] = np.array([[0.0, 0.0, -1.0]])
            return np.array([wrap_angle(axis - th - obs.alpha)])

        return gtsam.CustomFactor(noise, [X(i)], heading)

    # ---------------------------------------------------------------------------------------
    def online_poses(self, est=None) -> np.ndarray:
        """The online estimate of every keyframe (K, 3): the current window's from iSAM2
        (``est``, its estimate, if already at hand), the older ones' as their window left them."""
        est = self.isam.calculateEstimate() if est is None else est
        live = [_pose(est, X(i)) for i in range(self._window0, len(self.key_steps))]
        return np.vstack([*self._frozen, np.array(live).reshape(-1, 3)])

    def _online_values(self, online: np.ndarray, est):
        """``online`` and the landmarks' estimates in ``est`` (iSAM2's) as Values: the batch's
        start."""
        values = gtsam.Values()
        for i, p in enumerate(online):
            values.insert(X(i), gtsam.Pose2(*p))
        for j in self.landmarks:
            if self.cfg.factors == "custom":
                values.insert(L(j), est.atVector(L(j)))
            else:
                values.insert(L(j), est.atPose2(L(j)))
        return values

    def _optimise(self, graph, start, stats: dict):
        params = gtsam.LevenbergMarquardtParams()
        params.setMaxIterations(self.cfg.batch_max_iterations)
        try:
            opt = gtsam.LevenbergMarquardtOptimizer(graph, start, params)
            values = opt.optimize()
            stats["batch_iterations"] = stats.get("batch_iterations", 0) + opt.iterations()
            return values
        except RuntimeError as e:  # an indeterminant system: keep the estimate we had
            stats["batch_error"] = str(e).splitlines()[0]
            return start

    def reassociate(self, values, line_map: list[MapLine], gate_m: float):
        """The graph with every stored line paired again, from the poses in ``values``, with
        the one map wall it fits (gates on alpha, r and the wall's seen stretch; a line two
        walls could explain is left out); a line that fits none keeps its heading factor if
        the EKF used it for the heading. Returns (graph, wall factors, heading factors)."""
        graph = gtsam.NonlinearFactorGraph(self.base)
        walls = []
        for j, m in enumerate(line_map):
            if m.cov is not None:
                if j not in self.landmarks:
                    continue  # a wall the graph never saw
                m = self._landmark(values, j, m)
            walls.append((j, m))
        gate_a = math.radians(self.cfg.reassociate_gate_deg)
        margin = self.cfg.reassociate_margin_m
        last_gate = min(self.cfg.reassociate_gates_m, default=gate_m)
        keep = 1.0 - self.cfg.reassociate_explained
        n_wall = n_head = 0
        for i, obs, axis, ekf_wall in self.lines:
            pose = _pose(values, X(i))
            ekf_pose = None  # the EKF's pose at the keyframe, if a pair needs it
            ends = None
            fits = []
            for j, m in walls:
                if not m.seen_from(pose):
                    continue
                z_hat, _ = predict_line(pose, m)
                if abs(wrap_angle(float(z_hat[0] - obs.alpha))) > gate_a:
                    continue
                off = abs(z_hat[1] - obs.r)
                if off > gate_m:
                    continue
                if j != ekf_wall and off > last_gate:
                    # Pairs the EKF did not make need the smoothing to have moved the pose
                    # towards them, not only a wide gate.
                    if ekf_pose is None:
                        ekf_pose = _pose(self.initial, X(i))
                    if off > keep * abs(predict_line(ekf_pose, m)[0][1] - obs.r):
                        continue
                if m.t0 is not None:
                    if ends is None:
                        c, s_ = math.cos(pose[2]), math.sin(pose[2])
                        e = obs.endpoints()
                        ends = pose[:2] + e @ np.array([[c, s_], [-s_, c]])
                    t = m.along(ends)
                    if t.max() < m.t0 - margin or t.min() > m.t1 + margin:
                        continue
                fits.append((j, m))
            if len(fits) == 1:
                graph.add(self._line_factor(i, pose, obs, *fits[0], values=values))
                n_wall += 1
                continue
            if self.cfg.reassociate_headings:
                # Any long line along an F0 axis (from the smoothed heading) fixes the heading.
                axis = round((obs.alpha + pose[2]) / (math.pi / 2)) * (math.pi / 2)
                if abs(wrap_angle(obs.alpha + pose[2] - axis)) > gate_a:
                    axis = None
            if axis is not None:
                graph.add(self._heading_factor(i, pose, obs, axis))
                n_head += 1
        return graph, n_wall, n_head

    def finish(self, line_map: list[MapLine] | None = None) -> GraphResult:
        """Batch Levenberg-Marquardt from the iSAM2 estimate; then, with ``line_map``, the
        re-association rounds (``reassociate_gates_m``), each optimised again; then the
        marginals."""
        n = len(self.key_steps)
        est = self.isam.calculateEstimate()
        online = self.online_poses(est)
        start = self._online_values(online, est)
        t0 = time.perf_counter()
        stats: dict = {}
        graph = self.graph
        values = self._optimise(graph, start, stats)
        n_wall, n_head = self.n_line, self.n_heading
        if line_map is not None and self.lines:
            for gate in self.cfg.reassociate_gates_m:
                graph, n_wall, n_head = self.reassociate(values, line_map, gate)
                values = self._optimise(graph, values, stats)
        stats["batch_s"] = time.perf_counter() - t0
        optimised = np.array([_pose(values, X(i)) for i in range(n)])
        cov = np.full((n, 3, 3), np.nan)
        if self.cfg.marginals:
            t0 = time.perf_counter()
            try:
                marg = gtsam.Marginals(graph, values)
                for i in range(n):
                    B = _body(optimised[i, 2])
                    cov[i] = B.T @ marg.marginalCovariance(X(i)) @ B  # body -> F0 axes
            except RuntimeError as e:
                stats["marginals_error"] = str(e).splitlines()[0]
            stats["marginals_s"] = time.perf_counter() - t0
        stats.update(
            keyframes=n,
            landmarks=len(self.landmarks),
            ekf_line_factors=self.n_line,
            ekf_heading_factors=self.n_heading,
            line_factors=n_wall,
            heading_factors=n_head,
            factors=graph.size(),
            error_initial=graph.error(self.initial),
            error_final=graph.error(values),
            isam2_update_median_ms=1e3 * float(np.median(self._isam_s)) if self._isam_s else None,
            isam2_update_max_ms=1e3 * float(np.max(self._isam_s)) if self._isam_s else None,
        )
        walls = {}
        for j in sorted(self.landmarks):
            w = self._landmark(values, j, MapLine(0.0, 0.0))
            walls[j] = (w.alpha, w.r)
        return GraphResult(np.array(self.key_steps), online, optimised, cov, stats, walls)
