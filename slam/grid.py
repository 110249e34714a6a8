"""Log-odds occupancy grid in F0 with a sonar inverse model.

Each reading of a sonar with a cone of half-angle ``h`` says, for a cell at distance ``rho``
from the transducer and angle ``phi`` off the beam axis (Thrun, Burgard & Fox 2005, Table 9.2,
with Elfes' arc profile for the hit):

* ``|phi| > h``: nothing (the cell is outside the cone);
* ``rho < z - t/2``: free, ``l_free`` (the echo came from further away, so the cone was empty);
* ``|rho - z| <= t/2``: occupied somewhere on this arc. A sonar return says only that the
  nearest surface in the cone is at ``z``, not where on the arc; the hit is spread along it,
  strongest on the axis, ``l_hit * (1 - (phi / h)^2)``, and never below ``logit(p_hit_edge)``;
* beyond ``z + t/2``: nothing (hidden behind the obstacle).

``t`` is the obstacle thickness. A reading without an echo (``inf``) may clear the cone up to
``clear_range_m`` (configurable, off by default: the sonar also stays silent when a wall is
near but seen beyond the 45 deg incidence limit, so ``inf`` does not mean "empty").

Log-odds add up (l += inverse model - l0, with l0 = 0) and are clamped to ``[clamp_min,
clamp_max]``. The cells of each cone are found in a fixed window around it by a compiled
(numba) loop, which makes the same cells and increments as numpy array operations over the
windows did, in the same order, at half the cost; no Python loop runs over cells, and a whole
run is fused in one compiled loop.

**Rebuilding a run's map** (``OccupancyGrid.rebuild``, used for the maps written after a run)
takes a second pass that says where on each arc the echo came from. The sensor returns the
nearest surface in its cone, usually one small patch of the arc; the first pass's map says
which arc cells are walls seen from elsewhere. The second pass gives each arc cell the hit
``l_peak * (P(c) / max_arc P) ** gamma`` of the first pass's occupancy ``P`` (an echo's
responsibility, as in the E-step of EM), with the same free cone, stopping ``free_gap_m``
short of the arc (a pose a few centimetres off must not clear the wall it is looking at).
"""

from __future__ import annotations

import math
from typing import Literal

import cv2
import numba
import numpy as np
from pydantic import Field, model_validator

from sim import geometry as geo
from sim.strict import StrictModel


def logit(p: float) -> float:
    return math.log(p / (1.0 - p))


class GridConfig(StrictModel):
    resolution_m: float = Field(0.05, gt=0, le=1.0, description="cell side [m]")
    # Tuned first on the tour with the true poses (seeds 0-3, F1 of occupied cells against the
    # scene): p_hit 0.65 / t 0.1 m gave 0.62, 0.6 / 0.05 m 0.75, 0.58 / 0.05 m 0.79. Then with
    # the pose graph's poses (seeds 0-9, the maps rebuilt from saved runs; F1 / chamfer): 0.58 /
    # edge 0.5 / free 0.4 gave 0.746 / 6.1 cm, 0.55 0.762, with free 0.42 0.770, with edge 0.52
    # 0.780, 0.54 / 0.53 / 0.42 0.802 / 5.6 cm, a flat arc of 0.535 / 0.535 / 0.42 0.802 / 5.56
    # cm; held out (seeds 20-29) the flat arc gave 0.802 / 5.62 cm against 0.725 / 6.45. Weak
    # hits need several views; an echo says only that something is on the arc, not where.
    p_hit: float = Field(
        0.535, gt=0.5, lt=1, description="occupancy of a cell on the beam axis at z"
    )
    p_hit_edge: float = Field(0.535, ge=0.5, lt=1, description="... at the edge of the cone")
    p_free: float = Field(0.42, gt=0, lt=0.5, description="occupancy of a cell before the echo")
    thickness_m: float = Field(0.05, gt=0, description="obstacle thickness t (the hit arc's width)")
    clamp_min: float = Field(-2.0, lt=0)
    clamp_max: float = Field(3.5, gt=0)
    clear_on_inf: bool = Field(False, description="a reading without echo clears its cone")
    clear_range_m: float | None = Field(
        None, gt=0, description="... up to this range (None: the sonar's maximum range)"
    )
    margin_m: float = Field(0.5, ge=0, description="the grid covers the scene plus this margin")
    occupied_thresh: float = Field(0.65, gt=0, lt=1, description="p above this is occupied")
    free_thresh: float = Field(0.196, gt=0, lt=1, description="p below this is free")
    log_every_steps: int = Field(100, ge=1, description="send the grid to the .rrd every N steps")
    # The second pass of a rebuilt map (module docstring). Tuned on the pose graph's maps
    # rebuilt from saved runs (median F1 / chamfer). Seeds 0-9 (plain map 0.802 / 5.56 cm):
    # p 0.62 gamma 16 gap 0 gave 0.834 / 4.98 cm, gap 0.05 m 0.836 / 4.87, a weaker free cone
    # (p_free 0.49) 0.857 / 4.44 cm but only 54 % of the free cells below free_thresh. Seeds
    # 0-9 and 20-29 (plain 0.802 / 5.59 cm): p 0.61, gamma 16, gap 0.05 m, p_free 0.44 gave
    # 0.838 / 4.86 with 76 % free (74 % plain); gamma 8 0.832 / 4.99; gamma 4 (p 0.58) 0.817 /
    # 5.18.
    rebuild: Literal["attributed", "plain"] = Field(
        "attributed",
        description="maps rebuilt after a run: with the second, attributing pass or one pass",
    )
    attributed_p_hit: float = Field(0.61, gt=0.5, lt=1, description="arc cell of the max P")
    attributed_gamma: float = Field(16.0, gt=0, description="sharpness of the attribution")
    attributed_p_free: float = Field(0.44, gt=0, lt=0.5)
    attributed_free_gap_m: float = Field(
        0.05, ge=0, description="the second pass's free cone stops this short of the arc"
    )
    evaluate: bool = Field(
        True,
        description="after the run, measure the maps built from each pose source against the "
        "scene (graph, EKF, odometry, truth)",
    )

    @model_validator(mode="after")
    def _ordered(self) -> GridConfig:
        if self.p_hit_edge > self.p_hit:
            raise ValueError("p_hit_edge must not exceed p_hit")
        if self.free_thresh >= self.occupied_thresh:
            raise ValueError("free_thresh must be smaller than occupied_thresh")
        return self


class OccupancyGrid:
    """The grid: ``logodds[row, col]``, row 0 at the smallest y; cell (r, c) has its centre at
    ``origin + ((c + 0.5) res, (r + 0.5) res)`` in F0 (the map_server convention)."""

    def __init__(
        self,
        extent: tuple[float, float, float, float],
        cfg: GridConfig,
        sonar_xy: np.ndarray,
        sonar_yaw: np.ndarray,
        cone_half_angle_rad: float,
        range_max_m: float,
    ):
        self.cfg = cfg
        res = cfg.resolution_m
        xmin, xmax, ymin, ymax = extent
        m = cfg.margin_m
        self.origin = np.array(
            [math.floor((xmin - m) / res) * res, math.floor((ymin - m) / res) * res]
        )
        self.width = math.ceil((xmax + m - self.origin[0]) / res)
        self.height = math.ceil((ymax + m - self.origin[1]) / res)
        self.logodds = np.zeros((self.height, self.width), dtype=np.float32)
        self.sonar_xy = np.asarray(sonar_xy, dtype=float)
        self.sonar_yaw = np.asarray(sonar_yaw, dtype=float)
        self.half = float(cone_half_angle_rad)
        self.range_max = float(range_max_m)
        self.clear_range = cfg.clear_range_m or range_max_m
        self.l_hit, self.l_edge = logit(cfg.p_hit), logit(cfg.p_hit_edge)
        self.l_free = logit(cfg.p_free)
        # The box that holds one cone: the sector of radius R and half-angle h lies within
        # sqrt(5/4 - cos h) R of the point R/2 along its axis (1.07 R across for h = 15 deg).
        reach = max(range_max_m, self.clear_range) + 0.5 * cfg.thickness_m
        across = 2.0 * max(0.5, math.sqrt(1.25 - math.cos(self.half))) * reach
        self._box = math.ceil(across / res) + 2
        self._cos_half = math.cos(self.half)

    @property
    def resolution(self) -> float:
        return self.cfg.resolution_m

    def cell_of(self, xy: np.ndarray) -> np.ndarray:
        """(row, col) integer indices of points (N, 2) in F0 (may be outside the grid)."""
        ij = np.floor((np.asarray(xy, dtype=float) - self.origin) / self.resolution).astype(int)
        return ij[..., ::-1]

    def cell_centres(self, rows: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        res = self.resolution
        return self.origin[0] + (cols + 0.5) * res, self.origin[1] + (rows + 0.5) * res

    # ---------------------------------------------------------------------------------------
    def _args(self, prior: np.ndarray, gap: float, l_hit: float, l_edge: float, gamma: float,
              l_free: float) -> tuple:  # fmt: skip
        """The arguments of ``_reading`` after the pose and the ranges."""
        cfg = self.cfg
        return (
            self.sonar_xy, self.sonar_yaw, self.origin, self.resolution, self._box,
            0.5 * cfg.thickness_m, self._cos_half, self.height, self.width,
            self.clear_range if cfg.clear_on_inf else -1.0,
            prior, gap, l_hit, l_edge, self.half, gamma, l_free,
        )  # fmt: skip

    def _plain(self) -> tuple:
        """``_reading``'s arguments for the inverse model (no prior)."""
        return self._args(np.zeros(0), 0.0, self.l_hit, self.l_edge, 0.0, self.l_free)

    def inverse_model(self, pose: np.ndarray, ranges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The log-odds change of one reading of all sonars at ``pose`` (F0): flat cell
        indices into ``logodds`` and their increments (a cell may appear once per sonar)."""
        pose = np.asarray(pose, dtype=float)
        if not np.all(np.isfinite(pose)):
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.float32)
        return _reading(pose, np.asarray(ranges, dtype=float), *self._plain())

    def update(self, pose: np.ndarray, ranges: np.ndarray) -> None:
        """Fuse one reading of all sonars taken at ``pose`` (F0)."""
        flat, value = self.inverse_model(pose, ranges)
        if len(flat) == 0:
            return
        _fuse(self.logodds.reshape(-1), flat, value, self.cfg.clamp_min, self.cfg.clamp_max)

    def integrate(self, poses: np.ndarray, ranges: np.ndarray) -> OccupancyGrid:
        """Fuse a whole run: poses (N, 3) in F0 (rows with NaN are skipped) and ranges (N, S);
        the same as ``update`` reading by reading, in one compiled loop."""
        self._pass(poses, ranges, self._plain())
        return self

    def rebuild(self, poses: np.ndarray, ranges: np.ndarray) -> OccupancyGrid:
        """The map of a whole run from poses (N, 3) in F0 (rows with NaN are skipped) and ranges
        (N, S), replacing the grid's contents: ``integrate``, then with ``cfg.rebuild ==
        "attributed"`` the second pass over the same readings, each echo's hit given to the
        arc cells in proportion to the first pass's occupancy (module docstring)."""
        self.logodds[:] = 0.0
        self.integrate(poses, ranges)
        if self.cfg.rebuild == "plain":
            return self
        cfg = self.cfg
        prior = self.probability().reshape(-1)
        self.logodds[:] = 0.0
        args = self._args(
            prior,
            cfg.attributed_free_gap_m,
            logit(cfg.attributed_p_hit),
            0.0,
            cfg.attributed_gamma,
            logit(cfg.attributed_p_free),
        )
        self._pass(poses, ranges, args)
        return self

    def _pass(self, poses: np.ndarray, ranges: np.ndarray, args: tuple) -> None:
        poses, ranges = np.asarray(poses, dtype=float), np.asarray(ranges, dtype=float)
        ok = np.all(np.isfinite(poses), axis=1)
        _run_pass(
            self.logodds.reshape(-1),
            np.ascontiguousarray(poses[ok]),
            np.ascontiguousarray(ranges[ok]),
            self.cfg.clamp_min,
            self.cfg.clamp_max,
            *args,
        )

    # ---------------------------------------------------------------------------------------
    def probability(self) -> np.ndarray:
        """p(occupied) per cell (0.5 where nothing was observed)."""
        return 1.0 - 1.0 / (1.0 + np.exp(self.logodds.astype(np.float64)))

    def observed(self) -> np.ndarray:
        return self.logodds != 0.0

    def occupied(self) -> np.ndarray:
        return self.logodds > logit(self.cfg.occupied_thresh)

    def near_occupied(self, logodds: np.ndarray | None = None) -> np.ndarray:
        """Cells within a cell (3 x 3) of an occupied one, of the map or of an earlier copy of
        its ``logodds``."""
        logodds = self.logodds if logodds is None else logodds
        occ = (logodds > logit(self.cfg.occupied_thresh)).astype(np.uint8)
        return cv2.dilate(occ, np.ones((3, 3), np.uint8)).astype(bool)

    def support(
        self,
        pose: np.ndarray,
        pts_base: np.ndarray,
        near: np.ndarray,
        search_m: float = 0.0,
        tie: float = 0.05,
    ) -> tuple[float, np.ndarray, np.ndarray]:
        """How well sonar returns (M, 2) in the base frame agree with a map seen from F0 pose
        ``pose``: the fraction of them on ``near`` cells (``near_occupied``), the position and
        a 2 x 2 covariance. With ``search_m``: the best fraction over the positions within
        that distance (whole cells), and the mean and spread of the positions within ``tie``
        of it (a single wall leaves the position along it open)."""
        n = math.floor(search_m / self.resolution)
        steps = np.arange(-n, n + 1)
        di, dj = (a.ravel() for a in np.meshgrid(steps, steps, indexing="ij"))
        rc = self.cell_of(geo.transform_points(pose, pts_base))
        rows = rc[None, :, 0] + di[:, None]  # (shifts, M)
        cols = rc[None, :, 1] + dj[:, None]
        inside = (rows >= 0) & (rows < self.height) & (cols >= 0) & (cols < self.width)
        hit = near[np.clip(rows, 0, self.height - 1), np.clip(cols, 0, self.width - 1)] & inside
        score = hit.mean(axis=1) if len(pts_base) else np.zeros(len(di))
        best = float(score.max())
        shifts = self.resolution * np.column_stack([dj, di]).astype(float)[score >= best - tie]
        mid = shifts.mean(axis=0)
        dev = shifts - mid
        cov = dev.T @ dev / len(dev) + self.resolution**2 / 12.0 * np.eye(2)
        return best, np.asarray(pose[:2], dtype=float) + mid, cov


@numba.njit(cache=True, nogil=True)
def _cone_cells(sxy, u, z, hit, origin, res, box, half_t, cos_half, height, width, gap=0.0):
    """The cells of each sonar's cone, in (sonar, row, column) order: flat indices, the
    cosine of their bearing off the beam axis, and whether they are on the echo's arc (else
    free). A cone of reading ``z`` lies in a box of ``box`` cells around the point z/2 along
    its axis; a cell is in it when its centre is within the half-angle and closer than
    z + half_t; it is occupied within half_t of an echo's z, free before z - half_t - gap (up
    to z for no echo). Also the sonar (row of ``sxy``) of every cell."""
    n_max = sxy.shape[0] * box * box
    flat = np.empty(n_max, dtype=np.int64)
    cos_out = np.empty(n_max)
    occ = np.empty(n_max, dtype=np.bool_)
    sonar = np.empty(n_max, dtype=np.int64)
    m = 0
    for i in range(sxy.shape[0]):
        sx, sy, u0, u1, zi = sxy[i, 0], sxy[i, 1], u[i, 0], u[i, 1], z[i]
        r0 = math.floor(((sy + 0.5 * (zi + half_t) * u1) - origin[1]) / res) - box // 2
        c0 = math.floor(((sx + 0.5 * (zi + half_t) * u0) - origin[0]) / res) - box // 2
        free_to = zi - half_t - gap if hit[i] else zi
        for a in range(box):
            row = r0 + a
            dy = origin[1] + (row + 0.5) * res - sy
            for b in range(box):
                col = c0 + b
                dx = origin[0] + (col + 0.5) * res - sx
                rho = math.sqrt(dx * dx + dy * dy)
                cos_phi = (dx * u0 + dy * u1) / max(rho, 1e-9)
                if not (cos_phi >= cos_half and rho < zi + half_t):
                    continue
                on_arc = hit[i] and rho >= zi - half_t
                if not (on_arc or rho < free_to):
                    continue
                if row < 0 or row >= height or col < 0 or col >= width:
                    continue
                flat[m] = row * width + col
                cos_out[m] = cos_phi
                occ[m] = on_arc
                sonar[m] = i
                m += 1
    return flat[:m], cos_out[:m], occ[:m], sonar[:m]


@numba.njit(cache=True, nogil=True)
def _fuse(grid, flat, value, lo, hi):
    """Add the increments in order (a cell may get one per sonar), then clamp each cell."""
    for k in range(flat.shape[0]):
        grid[flat[k]] += value[k]
    for k in range(flat.shape[0]):
        g = grid[flat[k]]
        grid[flat[k]] = min(max(g, lo), hi)


@numba.njit(cache=True, nogil=True)
def _reading(
    pose, ranges, sonar_xy, sonar_yaw, origin, res, box, half_t, cos_half, height, width,
    clear_range, prior, gap, l_hit, l_edge, half, gamma, l_free,
):  # fmt: skip
    """One reading's cells (``_cone_cells``, the free cone stopping ``gap`` short of the arc)
    and their float32 increments. Without a ``prior`` (empty) an arc cell gets the inverse
    model's arc profile, ``l_hit (1 - (phi/half)^2)`` but at least ``l_edge``; with one, an arc
    cell c of sonar i gets ``l_hit (prior[c] / max over i's arc of prior) ** gamma`` (the
    second pass of ``OccupancyGrid.rebuild``). Free cells get ``l_free``; ``inf`` readings
    clear up to ``clear_range`` when it is positive, NaN readings are skipped."""
    n_s = sonar_xy.shape[0]
    sxy = np.empty((n_s, 2))
    u = np.empty((n_s, 2))
    z = np.empty(n_s)
    hit = np.empty(n_s, dtype=np.bool_)
    c, s = math.cos(pose[2]), math.sin(pose[2])
    m = 0
    for i in range(n_s):
        r = ranges[i]
        echo = math.isfinite(r)
        if not echo and not (clear_range > 0.0 and r == math.inf):
            continue
        # The sensor and its beam in F0.
        sxy[m, 0] = (sonar_xy[i, 0] * c + sonar_xy[i, 1] * -s) + pose[0]
        sxy[m, 1] = (sonar_xy[i, 0] * s + sonar_xy[i, 1] * c) + pose[1]
        yaw = sonar_yaw[i] + pose[2]
        u[m, 0], u[m, 1] = math.cos(yaw), math.sin(yaw)
        z[m] = r if echo else clear_range
        hit[m] = echo
        m += 1
    flat, cos_phi, occ, sonar = _cone_cells(
        sxy[:m], u[:m], z[:m], hit[:m], origin, res, box, half_t, cos_half, height, width, gap
    )
    attributed = prior.shape[0] > 0
    arc_max = np.zeros(m)
    if attributed:
        for j in range(flat.shape[0]):
            if occ[j] and prior[flat[j]] > arc_max[sonar[j]]:
                arc_max[sonar[j]] = prior[flat[j]]
    value = np.empty(flat.shape[0], dtype=np.float32)
    for j in range(flat.shape[0]):
        if not occ[j]:
            value[j] = l_free
        elif attributed:
            value[j] = l_hit * (prior[flat[j]] / arc_max[sonar[j]]) ** gamma
        else:
            phi = math.acos(min(max(cos_phi[j], -1.0), 1.0))
            value[j] = max(l_hit * (1.0 - (phi / half) ** 2), l_edge)
    return flat, value


@numba.njit(cache=True, nogil=True)
def _run_pass(grid, poses, ranges, lo, hi, *args):
    """``_reading`` and ``_fuse`` for every reading of a run, in order."""
    for k in range(poses.shape[0]):
        flat, value = _reading(poses[k], ranges[k], *args)
        _fuse(grid, flat, value, lo, hi)


def make_grid(cfg: GridConfig, extent, robot, sonar_cfg) -> OccupancyGrid:
    """A grid over ``extent`` (F0) for ``robot``'s sonars with ``sonar_cfg``'s cone and range."""
    return OccupancyGrid(
        extent,
        cfg,
        robot.sonar_xy,
        robot.sonar_yaw,
        math.radians(sonar_cfg.cone_half_angle_deg),
        sonar_cfg.range_max_m,
    )


def interpolate_poses(
    key_steps: np.ndarray, key_poses: np.ndarray, odometry: np.ndarray
) -> np.ndarray:
    """Poses for every step from keyframe poses: step k takes the last keyframe i at or before
    it and adds the odometry motion since, x_k = X_i (+) (O_i^-1 (+) O_k). Steps before the
    first keyframe are NaN. ``odometry`` (N, 3) in any fixed frame; ``key_steps`` increasing."""
    n = len(odometry)
    out = np.full((n, 3), np.nan)
    if len(key_steps) == 0:
        return out
    k = np.arange(n)
    i = np.searchsorted(key_steps, k, side="right") - 1
    ok = i >= 0
    i = i[ok]
    rel = geo.between_many(odometry[key_steps[i]], odometry[ok])
    out[ok] = geo.compose_many(key_poses[i], rel)
    return out
