"""EKF localisation in F0 with wall lines (filterpy's ExtendedKalmanFilter).

State: the reference-point pose [x, y, theta] in F0. Prediction from the wheel increments with
the (k_r, k_l) odometry model (``slam.odometry``); update with lines extracted in the base
frame, matched to a line map in F0 (Siegwart & Nourbakhsh 1st ed. section 5.6.3):

    z_hat = [alpha_W - theta,  r_W - (x cos alpha_W + y sin alpha_W)]
    H = [[0, 0, -1], [-cos alpha_W, -sin alpha_W, 0]]

When the predicted r is negative the robot is behind the line's normal: the prediction is
flipped to (alpha + pi, -r) and the second row of H changes sign. Matching uses the innovation
covariance S = H P H^T + R and a chi-square gate with 2 degrees of freedom (9.21 = 99 %);
the residual wraps the angle. Each observation is paired with at most one map line and each map
line with at most one observation (greedy in increasing Mahalanobis distance); an observation
inside the gates of two map lines is ambiguous and left out.

A map wall is one face of a wall: it is seen only from the side it faces (the partition's two
faces, 0.15 m apart, are two map lines and never stand in for each other). A wall added to the
map during the run either carries the (alpha, r) covariance it was added with, added to R at
each update (the filter does not keep the wall in its state, so this is the part of the wall's
error it can still account for), or, for a wall along an F0 axis (``add_wall_state``), has its
distance r in the filter's state: EKF SLAM, the state then [x, y, theta, r_1, ..., r_n], each
r correlated with the pose it was seen from and refined by every later look at it.

Single echoes (``update_echoes``) are fused too, each reading, with the walls known exactly
(the F0 walls, a known map): ``predict_echoes`` gives the range each sensor's cone would
measure off each wall, the simulator's closed form, and its Jacobian; each echo is a scalar
update against the nearest wall that explains it.

In an orthogonal building any long wall also fixes the heading up to quarter turns
(``update_heading``): the line's direction in F0 is the nearest axis. This one-dimensional
update (chi-square gate with 1 degree of freedom) keeps the heading between map walls.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from sim.geometry import wrap_angle
from slam.lines import Line
from slam.odometry import OdometryConfig, propagate


@dataclass
class MapLine:
    """A wall of the line map, in F0: alpha [rad], r [m] >= 0, and the stretch of it seen so
    far, [t0, t1] [m] along (-sin alpha, cos alpha) from the foot of its normal (None: the
    whole line)."""

    alpha: float
    r: float
    name: str = ""
    t0: float | None = None
    t1: float | None = None
    facing: int = 1  # +1: seen from where r - p.n > 0 (the F0 origin's side); -1: the other
    cov: np.ndarray | None = None  # (alpha, r) covariance in F0; None: exact (the F0 walls)
    state: int | None = None  # index of r in the filter's state (``LineEKF.add_wall_state``)

    @property
    def in_filter(self) -> bool:
        """Whether the filter accounts for this wall's error exactly: it has none (the F0
        walls, a known map) or it is in the filter's state."""
        return self.cov is None or self.state is not None

    def seen_from(self, pose: np.ndarray) -> bool:
        """Whether this face of the wall looks towards ``pose``."""
        r = self.r - (pose[0] * math.cos(self.alpha) + pose[1] * math.sin(self.alpha))
        return self.facing * r > 0.0

    def along(self, pts: np.ndarray) -> np.ndarray:
        return pts @ np.array([-math.sin(self.alpha), math.cos(self.alpha)])

    def segment(self) -> np.ndarray | None:
        """The stretch seen so far as its two end points (2, 2) in F0; None if unbounded."""
        if self.t0 is None or self.t1 is None:
            return None
        c, s = math.cos(self.alpha), math.sin(self.alpha)
        foot, d = self.r * np.array([c, s]), np.array([-s, c])
        return np.array([foot + self.t0 * d, foot + self.t1 * d])


def predict_line(pose: np.ndarray, m: MapLine) -> tuple[np.ndarray, np.ndarray]:
    """Predicted (alpha, r) of map line ``m`` seen from ``pose``, and its Jacobian H (2 x 3)."""
    ca, sa = math.cos(m.alpha), math.sin(m.alpha)
    r = m.r - (pose[0] * ca + pose[1] * sa)
    z = np.array([wrap_angle(m.alpha - pose[2]), r])
    H = np.array([[0.0, 0.0, -1.0], [-ca, -sa, 0.0]])
    if r < 0.0:
        z = np.array([wrap_angle(z[0] + math.pi), -r])
        H[1] = -H[1]
    return z, H


def map_line_jacobian(pose: np.ndarray, m: MapLine) -> np.ndarray:
    """d z_hat / d (alpha_W, r_W) (2 x 2): how an error of the map wall shows in the prediction."""
    ca, sa = math.cos(m.alpha), math.sin(m.alpha)
    J = np.array([[1.0, 0.0], [pose[0] * sa - pose[1] * ca, 1.0]])
    if m.r - (pose[0] * ca + pose[1] * sa) < 0.0:
        J[1] = -J[1]
    return J


def observation_cov(pose: np.ndarray, m: MapLine, obs: Line) -> np.ndarray:
    """R of an observation of ``m``: the line's own covariance plus the map wall's (unless the
    wall's error is in the filter's state)."""
    if m.in_filter:
        return obs.cov
    J = map_line_jacobian(pose, m)
    return obs.cov + J @ m.cov @ J.T


def _residual(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    d[0] = wrap_angle(float(d[0]))
    return d


@dataclass(frozen=True)
class Match:
    observation: int
    map_index: int
    mahalanobis2: float


class LineEKF:
    """The filter; ``predict`` each control period, ``update`` when lines were extracted."""

    def __init__(
        self,
        pose: np.ndarray,
        cov: np.ndarray,
        robot,
        odometry: OdometryConfig,
        gate: float = 9.21,
        extent_margin_m: float = 0.5,
        heading_gate: float = 6.63,
        reject_ambiguous: bool = True,
        heading_max_rad: float = math.inf,
    ):
        self.kf = ExtendedKalmanFilter(dim_x=3, dim_z=2)
        self.kf.x = np.asarray(pose, dtype=float).reshape(3, 1).copy()
        self.kf.P = np.asarray(cov, dtype=float).copy()
        self.track = odometry.track_m(robot)
        self.offset = robot.axle_offset_m
        self.odometry = odometry
        self.gate = gate
        self.extent_margin_m = extent_margin_m
        self.heading_gate = heading_gate
        self.heading_max_rad = heading_max_rad
        self.reject_ambiguous = reject_ambiguous
        self.map: list[MapLine] = []

    @property
    def pose(self) -> np.ndarray:
        return self.kf.x[:3, 0].copy()

    @property
    def cov(self) -> np.ndarray:
        """The pose's covariance (3 x 3)."""
        return self.kf.P[:3, :3].copy()

    @property
    def n_state(self) -> int:
        return self.kf.x.shape[0]

    def predict(self, ds_r: float, ds_l: float) -> None:
        """Propagate with the wheel increments [m] (nonlinear model; filterpy's predict is
        linear, so x and P are set directly, as its documentation suggests). Walls in the
        state do not move: only the pose's rows of P change."""
        x2, F, Q = propagate(self.pose, ds_r, ds_l, self.track, self.offset, self.odometry)
        P = self.kf.P
        Ppp = F @ P[:3, :3] @ F.T + Q
        Ppp = 0.5 * (Ppp + Ppp.T)
        if P.shape[0] == 3:
            self.kf.x, self.kf.P = x2.reshape(3, 1), Ppp
            return
        P = P.copy()
        P[:3, :3] = Ppp
        P[:3, 3:] = F @ P[:3, 3:]
        P[3:, :3] = P[:3, 3:].T
        x = self.kf.x.copy()
        x[:3, 0] = x2
        self.kf.x, self.kf.P = x, P

    def add_wall_state(self, wall: MapLine, g_pose: np.ndarray, var_own: float) -> None:
        """Add ``wall``, whose angle is exact (along an F0 axis), to the map with its distance
        r in the state. ``g_pose`` (3,) is dr / d(pose) at the pose it was seen from (the
        present one), ``var_own`` the part of r's variance that comes from the observation
        itself: r is correlated with everything the pose is."""
        n = self.n_state
        P = self.kf.P
        cross = np.asarray(g_pose, dtype=float) @ P[:3, :]
        P2 = np.zeros((n + 1, n + 1))
        P2[:n, :n] = P
        P2[n, :n] = P2[:n, n] = cross
        P2[n, n] = float(cross[:3] @ g_pose) + var_own
        kf = ExtendedKalmanFilter(dim_x=n + 1, dim_z=2)
        kf.x = np.vstack([self.kf.x, [[wall.r]]])
        kf.P = P2
        self.kf = kf
        wall.state = n
        self.map.append(wall)
        self._sync_walls()

    def _sync_walls(self) -> None:
        """Write the state's wall distances and variances back to their map lines."""
        if self.n_state == 3:
            return
        x, P = self.kf.x, self.kf.P
        for m in self.map:
            if m.state is not None:
                m.r = float(x[m.state, 0])
                m.cov = np.array([[0.0, 0.0], [0.0, float(P[m.state, m.state])]])

    def _full(self, H_pose: np.ndarray) -> np.ndarray:
        """A Jacobian on the pose (m x 3) padded with zeros to the whole state."""
        if self.n_state == 3:
            return H_pose
        H = np.zeros((H_pose.shape[0], self.n_state))
        H[:, :3] = H_pose
        return H

    def associate(self, lines: list[Line]) -> list[Match]:
        """Gated, one-to-one pairing of observed lines with map lines."""
        cands = []
        P = self.kf.P
        x0, x1, th = self.kf.x[:3, 0].tolist()
        ends: list[np.ndarray] | None = None  # observations' end points in F0, when needed
        (p00, p01, p02), (_, p11, p12), (_, _, p22) = P[:3, :3].tolist()
        margin = self.extent_margin_m + 3.0 * math.sqrt(max(p00, p11))
        obs_cov = [(c[0][0], c[0][1], c[1][1]) for c in (o.cov.tolist() for o in lines)]
        for j, m in enumerate(self.map):
            # predict_line, observation_cov and H P H^T written out for the 2 x 2 gate, with P
            # and the (alpha, r) covariances symmetric (the update itself goes through
            # filterpy with the matrices).
            ca, sa = math.cos(m.alpha), math.sin(m.alpha)
            r = m.r - (x0 * ca + x1 * sa)
            if m.facing * r <= 0.0:
                continue  # the robot is behind this face of the wall
            z0, z1, sign = wrap_angle(m.alpha - th), r, 1.0
            if r < 0.0:
                z0, z1, sign = wrap_angle(z0 + math.pi), -r, -1.0
            s00 = p22
            s01 = sign * (ca * p02 + sa * p12)
            s11 = ca * ca * p00 + 2.0 * ca * sa * p01 + sa * sa * p11
            if m.state is not None:  # H gains sign at r's column (d z_r / d r_W)
                k = m.state
                s01 -= sign * float(P[2, k])
                s11 += float(P[k, k]) - 2.0 * (ca * float(P[0, k]) + sa * float(P[1, k]))
            elif m.cov is not None:
                c00, c01, c11 = float(m.cov[0, 0]), float(m.cov[0, 1]), float(m.cov[1, 1])
                j10, j11 = sign * (x0 * sa - x1 * ca), sign
                s00 += c00
                s01 += c00 * j10 + c01 * j11
                s11 += j10 * j10 * c00 + 2.0 * j10 * j11 * c01 + j11 * j11 * c11
            for i, obs in enumerate(lines):
                if m.t0 is not None:
                    # Only walls the observation overlaps (up to a margin that grows with the
                    # pose uncertainty): a chair's edge is not the far end of the partition.
                    if ends is None:
                        ends = [_to_f0(self.kf.x[:3, 0], o.endpoints()) for o in lines]
                    t = m.along(ends[i])
                    if t.max() < m.t0 - margin or t.min() > m.t1 + margin:
                        continue
                v0, v1 = wrap_angle(obs.alpha - z0), obs.r - z1
                r00, r01, r11 = obs_cov[i]
                a, b, d = s00 + r00, s01 + r01, s11 + r11
                d2 = (d * v0 * v0 - 2.0 * b * v0 * v1 + a * v1 * v1) / (a * d - b * b)
                if d2 <= self.gate:
                    cands.append((d2, i, j))
        cands.sort()
        used_obs, used_map, out = set(), set(), []
        if self.reject_ambiguous:
            # An observation that two walls could explain is left out: with a wide gate the
            # nearer one is not reliably the right one.
            per_obs: dict[int, int] = {}
            for _, i, _ in cands:
                per_obs[i] = per_obs.get(i, 0) + 1
            cands = [c for c in cands if per_obs[c[1]] == 1]
        for d2, i, j in cands:
            if i in used_obs or j in used_map:
                continue
            used_obs.add(i)
            used_map.add(j)
            out.append(Match(i, j, d2))
        return out

    def update(
        self, lines: list[Line], skip: set[int] | frozenset[int] = frozenset()
    ) -> list[tuple[Match, float]]:
        """Fuse the matched observations one after the other; returns (match, NIS) pairs.
        Observations matched to the map lines ``skip`` are paired but not fused (their NIS is
        the gate's Mahalanobis distance)."""
        done = []
        for match in self.associate(lines):
            obs, m = lines[match.observation], self.map[match.map_index]
            if match.map_index in skip:
                done.append((match, match.mahalanobis2))
                continue
            # filterpy evaluates both at the prior state: predict the line once.
            prior = self.pose
            z_hat, H = predict_line(prior, m)
            H = self._full(H)
            if m.state is not None:
                # d z_r / d r_W: 1, or -1 where the prediction was flipped (behind the line)
                behind = m.r < prior[0] * math.cos(m.alpha) + prior[1] * math.sin(m.alpha)
                H[1, m.state] = -1.0 if behind else 1.0
            z = np.array([[obs.alpha], [obs.r]])
            self.kf.update(
                z,
                lambda x, H=H: H,
                lambda x, z_hat=z_hat: z_hat.reshape(2, 1),
                R=observation_cov(prior, m, obs),
                residual=lambda a, b: _residual(a[:, 0], b[:, 0]).reshape(2, 1),
            )
            self.kf.x[2, 0] = wrap_angle(float(self.kf.x[2, 0]))
            y = self.kf.y[:, 0]
            done.append((match, float(y @ self.kf.SI @ y)))
            if m.t0 is not None:  # the wall is now known to reach as far as this observation
                t = m.along(_to_f0(self.pose, obs.endpoints()))
                m.t0, m.t1 = min(m.t0, float(t.min())), max(m.t1, float(t.max()))
            self._sync_walls()
        return done

    def update_heading(
        self, lines: list[Line], max_rad: float | None = None
    ) -> list[tuple[int, float, float]]:
        """Heading-only updates from lines along the F0 axes (an orthogonal building): the
        line's normal in F0 is taken to be the nearest quarter turn. Returns (index, NIS,
        axis) of the lines fused; the others failed the 1-dof gate or lie more than
        ``max_rad`` (default ``heading_max_rad``) off their axis."""
        max_rad = self.heading_max_rad if max_rad is None else max_rad
        done = []
        for i, obs in enumerate(lines):
            axis = round((obs.alpha + self.pose[2]) / (math.pi / 2)) * (math.pi / 2)
            H = self._full(np.array([[0.0, 0.0, -1.0]]))
            R = obs.cov[:1, :1]
            v = wrap_angle(obs.alpha - (axis - self.pose[2]))
            S = float((H @ self.kf.P @ H.T + R)[0, 0])
            if v * v / S > self.heading_gate or abs(v) > max_rad:
                continue
            self.kf.update(
                np.array([[obs.alpha]]),
                lambda x, H=H: H,
                lambda x, axis=axis: np.array([[axis - x[2, 0]]]),
                R=R,
                residual=lambda a, b: np.array([[wrap_angle(float(a[0, 0] - b[0, 0]))]]),
            )
            self.kf.x[2, 0] = wrap_angle(float(self.kf.x[2, 0]))
            done.append((i, v * v / S, axis))
        if done:
            self._sync_walls()
        return done

    def update_echoes(
        self,
        ranges: np.ndarray,
        model: EchoModel,
        gate: float,
        ambiguity_m: float,
        inset_m: float,
        exact_walls_only: bool = True,
        floor_m: float = 0.0,
        max_sigma_m: float = math.inf,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Fuse single echoes (ranges (S,) [m], inf: none) with the walls of the map that
        explain them (``predict_echoes``): each sensor's echo is paired with the nearest wall
        predicted to give one, unless a second wall is predicted within ``ambiguity_m`` of it
        (a corner), and fused when it passes the chi-square gate ``gate`` (1 dof), their noise
        independent. With ``exact_walls_only`` only walls without a covariance (the F0 walls,
        a known map) are used: an echo a reading is many looks at one wall, whose own error
        the filter does not keep and would count anew each time. An echo whose predicted range
        the filter already knows to within ``floor_m`` (std; after the echoes fused before it)
        is left out: the walls' own error (the practical's F0 lies 3 mm outside the advRob
        walls' faces) and the sensor's unmodelled ones do not average away over thousands of
        echoes; and so is one whose predicted range the filter knows worse than
        ``max_sigma_m`` (std): an uncertain filter cannot tell a wall's echo from clutter in
        front of it, which its gate then lets through. Returns the sensors fused and their
        NIS."""
        walls = [w for w in self.map if w.in_filter or not exact_walls_only]
        have = np.isfinite(ranges)
        if not walls or not have.any():
            return np.zeros(0, dtype=int), np.zeros(0)
        pred = predict_echoes(self.pose, model, walls, inset_m)
        rho = pred.range
        order = np.argsort(rho, axis=1)
        rows = np.arange(len(rho))
        j = order[:, 0]
        best = rho[rows, j]
        second = rho[rows, order[:, 1]] if rho.shape[1] > 1 else np.full(len(rho), math.inf)
        use = have & np.isfinite(best)
        use[use] = second[use] - best[use] > ambiguity_m
        if not use.any():
            return np.zeros(0, dtype=int), np.zeros(0)
        i = np.flatnonzero(use)
        j = j[i]
        H = self._full(np.column_stack([pred.d_x[i, j], pred.d_y[i, j], pred.d_theta[i, j]]))
        if self.n_state > 3:
            for k, jk in enumerate(j):
                w = walls[jk]
                if w.state is not None:
                    # Moving the wall along its normal is moving the robot the other way.
                    H[k, w.state] = -(H[k, 0] * math.cos(w.alpha) + H[k, 1] * math.sin(w.alpha))
        # One scalar update per echo, all linearised at the prior (as one stacked update would
        # be, which this equals when none is left out), so that the floor and the gate see the
        # covariance the echoes before left. Written out on the filter's x and P, as
        # ``predict`` is: a 3-state scalar update is cheaper than filterpy's matrix one.
        x0 = self.kf.x[:, 0].copy()
        x, P = x0.copy(), self.kf.P.copy()
        R, floor2, cap2 = model.sigma**2, floor_m**2, max_sigma_m**2
        fused, nis = [], []
        for k, sensor in enumerate(i):
            h = H[k]
            ph = P @ h
            hph = float(h @ ph)
            if hph < floor2 or hph > cap2:
                continue
            s = hph + R
            v = float(ranges[sensor] - best[sensor] - h @ (x - x0))
            if v * v > gate * s:
                continue
            gain = ph / s
            x = x + gain * v
            P = P - np.outer(gain, ph)
            fused.append(sensor)
            nis.append(v * v / s)
        if fused:
            x[2] = wrap_angle(float(x[2]))
            self.kf.x = x.reshape(-1, 1)
            self.kf.P = 0.5 * (P + P.T)
            self._sync_walls()
        return np.array(fused, dtype=int), np.array(nis)

    def update_position(self, z: np.ndarray, cov: np.ndarray, gate: float) -> float | None:
        """Fuse a measured position (x, y) of the reference point, or a whole pose
        (x, y, theta), with covariance ``cov`` (2 x 2 or 3 x 3); returns its NIS, or None if
        it failed the gate ``gate`` (chi-square with as many degrees of freedom)."""
        z = np.asarray(z, dtype=float)
        m = len(z)
        H = np.eye(self.n_state)[:m]
        v = z - self.pose[:m]
        if m == 3:
            v[2] = wrap_angle(float(v[2]))
        S = self.kf.P[:m, :m] + cov
        d2 = float(v @ np.linalg.solve(S, v))
        if d2 > gate:
            return None

        def residual(a, b):
            r = a - b
            if m == 3:
                r[2, 0] = wrap_angle(float(r[2, 0]))
            return r

        self.kf.update(z.reshape(m, 1), lambda x: H, lambda x: H @ x, R=cov, residual=residual)
        self.kf.x[2, 0] = wrap_angle(float(self.kf.x[2, 0]))
        self._sync_walls()
        return d2

    def relocalise_position(self, z: np.ndarray, cov: np.ndarray) -> None:
        """Take the position (x, y), or the pose (x, y, theta), from a trusted measurement
        with covariance ``cov``: the estimate jumps there and takes its covariance; given a
        position only, the heading and its variance are kept, their correlation dropped."""
        z = np.asarray(z, dtype=float)
        m = len(z)
        x = self.kf.x.copy()
        x[:m, 0] = z
        x[2, 0] = wrap_angle(float(x[2, 0]))
        # The measured part is independent of the rest (heading and walls keep theirs).
        P = self.kf.P.copy()
        P[:m, :], P[:, :m] = 0.0, 0.0
        P[:m, :m] = cov
        self.kf.x, self.kf.P = x, P

    def relocalise_heading(self, heading: float, var_heading: float) -> None:
        """Take the heading from a trusted measurement (variance ``var_heading``); the
        position and its covariance are kept, the correlations dropped."""
        self.kf.x[2, 0] = wrap_angle(heading)
        P = self.kf.P.copy()
        P[2, :], P[:, 2] = 0.0, 0.0
        P[2, 2] = var_heading
        self.kf.P = P


@dataclass(frozen=True)
class EchoModel:
    """The sonar ring as the filter models it, for updates with single echoes
    (``LineEKF.update_echoes``): sensor positions (S, 2) [m] and beam yaws (S,) [rad] in the
    base frame, the cone's half angle and the incidence limit [rad], the reach [m], and the
    range std assumed per echo [m]."""

    xy: np.ndarray
    yaw: np.ndarray
    half_angle: float
    incidence_max: float
    range_min: float
    range_max: float
    sigma: float

    @classmethod
    def of_ring(cls, robot, sonar, sigma: float) -> EchoModel:
        """The model of ``robot``'s ring with the cone of ``sonar`` (``sim.sonar.SonarConfig``)."""
        return cls(
            robot.sonar_xy,
            robot.sonar_yaw,
            math.radians(sonar.cone_half_angle_deg),
            math.radians(sonar.incidence_max_deg),
            sonar.range_min_m,
            sonar.range_max_m,
            sigma,
        )


@dataclass(frozen=True)
class EchoPrediction:
    """Each sensor's predicted echo off each map wall, (S, M) arrays: the range [m] (inf where
    the wall gives none: behind the sensor, outside the cone's reach or the incidence limit,
    or off the wall's seen stretch) and its derivatives by the pose (x, y, theta)."""

    range: np.ndarray
    d_x: np.ndarray
    d_y: np.ndarray
    d_theta: np.ndarray


def predict_echoes(
    pose: np.ndarray, model: EchoModel, walls: list[MapLine], inset_m: float = 0.0
) -> EchoPrediction:
    """The echo each sensor would receive from each wall alone, with its Jacobian: the
    simulator's closed form for a straight wall (``sim.sonar``) at angle phi between the beam
    and the wall's normal, d the sensor's perpendicular distance to it:

        |phi| <= half angle:              rho = d              (the foot of the perpendicular)
        half < |phi| <= half + incidence: rho = d / cos(|phi| - half)   (the cone's edge)

    The reflecting point must lie on the wall's seen stretch, ``inset_m`` inside its ends
    (beyond them the wall may stop or open: a door)."""
    walls_arr = np.array(
        [
            (
                w.alpha,
                w.r,
                float(w.facing),
                -math.inf if w.t0 is None else w.t0 + inset_m,
                math.inf if w.t1 is None else w.t1 - inset_m,
            )
            for w in walls
        ],
        dtype=float,
    ).reshape(-1, 5)
    out = np.empty((4, len(model.yaw), len(walls_arr)))
    _echo_kernel(
        float(pose[0]), float(pose[1]), float(pose[2]), model.xy, model.yaw, walls_arr,
        model.half_angle, model.incidence_max, model.range_min, model.range_max, out,
    )  # fmt: skip
    return EchoPrediction(out[0], out[1], out[2], out[3])


@numba.njit(cache=True, nogil=True)
def _echo_kernel(x, y, th, mount_xy, mount_yaw, walls, half, inc_max, r_min, r_max, out):
    """``predict_echoes`` for sensors at ``mount_xy`` (S, 2) with yaws ``mount_yaw`` (S,) on a
    body at (x, y, th), against ``walls`` (M, 5: alpha, r, facing, t0, t1): ``out`` (4, S, M)
    the range (inf where there is none) and its derivatives by x, y and theta (0 by theta
    where there is no range)."""
    c, s = math.cos(th), math.sin(th)
    for j in range(walls.shape[0]):
        a, r, f, t0, t1 = walls[j, 0], walls[j, 1], walls[j, 2], walls[j, 3], walls[j, 4]
        ca, sa = math.cos(a), math.sin(a)
        # The direction from the sensor to the wall is facing * n.
        n_dir = a + (math.pi if f < 0 else 0.0)
        for i in range(mount_yaw.shape[0]):
            mx, my = mount_xy[i, 0], mount_xy[i, 1]
            sx, sy = x + c * mx - s * my, y + s * mx + c * my  # the sensor in F0
            dsx, dsy = -s * mx - c * my, c * mx - s * my  # its derivative by theta
            psi = th + mount_yaw[i]  # the beam's direction
            # d = facing (r - n.s): the distance towards the face it sees, > 0 on its side.
            d = f * (r - sx * ca - sy * sa)
            phi = _wrap(n_dir - psi)
            e = max(abs(phi) - half, 0.0)
            # Beyond the incidence limit cos e may reach 0: those ranges are dropped below.
            ce = math.cos(min(e, inc_max))
            rho = d / ce
            # The reflecting point: along the cone's nearer edge, or the perpendicular's foot.
            ray = psi + math.copysign(half, phi) if abs(phi) > half else psi + phi
            px, py = sx + rho * math.cos(ray), sy + rho * math.sin(ray)
            t = -px * sa + py * ca
            out[1, i, j] = -f * ca / ce
            out[2, i, j] = -f * sa / ce
            if d > 0.0 and e <= inc_max and r_min <= rho <= r_max and t0 <= t <= t1:
                # d rho / d theta: d's change over cos e, plus rho tan e times de/dtheta =
                # -sign(phi) (tan e is 0 inside the cone).
                sign = 1.0 if phi > 0 else (-1.0 if phi < 0 else 0.0)
                out[0, i, j] = rho
                out[3, i, j] = -f * (dsx * ca + dsy * sa) / ce - rho * math.tan(e) * sign
            else:
                out[0, i, j] = math.inf
                out[3, i, j] = 0.0


@numba.njit(inline="always")
def _wrap(a):
    """``sim.geometry.wrap_angle`` for one angle: to (-pi, pi]."""
    w = np.mod(a + math.pi, 2.0 * math.pi)
    if w <= 0.0:
        w += 2.0 * math.pi
    return w - math.pi


def _to_f0(pose: np.ndarray, pts_base: np.ndarray) -> np.ndarray:
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.column_stack(
        [
            pose[0] + c * pts_base[:, 0] - s * pts_base[:, 1],
            pose[1] + s * pts_base[:, 0] + c * pts_base[:, 1],
        ]
    )
