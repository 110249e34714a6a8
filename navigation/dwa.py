"""The better avoider: a dynamic window over remembered echoes, guided by a navigation function.

Why this one. Braitenberg (and any purely reactive law added to the goal controller) looks at
one reading at a time: with a sparse 16-cone ring it forgets an obstacle as soon as it leaves
the cones, and it has stable equilibria in front of walls and in concave corners, where the
goal's pull and the sonars' push cancel. A vector-field histogram fixes the memory but treats
the P3-DX (0.519 x 0.415 m, base point off the centre of rotation) as a circle and still has the
local minima. The dynamic window approach (Fox, Burgard & Thrun 1997) scores short arcs
(v, omega) held for a horizon, checking the true footprint rectangle against the remembered
echo cells (``navigation.memory``), so it never chooses a move that would touch something it
has seen. Its goal term is the progress along a navigation function (cost-to-go computed by
Dijkstra over the same memory, ``navigation.navfn``), as in Brock & Khatib's global dynamic
window: the robot is drawn around obstacles instead of towards them, which removes the limit
cycles in front of walls. Progress is counted in metres down the field (its drop over the cost
per metre where the robot is): the coastal cost makes a blind metre dearer than 1, and in cost
units every arc that moves on would reach the score's clip and tie. Near the goal, when the
posture controller's own command is free, that command is used as is, so the final posture is
exactly the Siegwart controller's. Progress is greedy, though: with the way down behind the
robot, backing at v_min gains at once and a turn in place gains nothing, so while the way
leads more than ``align_deg`` off the heading the robot first turns in place, when that turn
is free (a rotation shim).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import Literal

import numba
import numpy as np
from pydantic import Field

from navigation.navfn import NavigationFunction, blocked_cells, coastal_cost
from sim.strict import StrictModel


class DWAConfig(StrictModel):
    """Dynamic window parameters (speeds of the axle centre)."""

    v_max_m_s: float = Field(0.5, gt=0)
    v_min_m_s: float = Field(-0.15, le=0, description="slowest (most backwards) speed")
    omega_max_rad_s: float = Field(1.5, gt=0)
    n_v: int = Field(9, ge=2)
    n_omega: int = Field(17, ge=3)
    horizon_s: float = Field(1.5, gt=0, description="how long each arc is held")
    n_t: int = Field(6, ge=2, description="footprint checks along each arc")
    margin_m: float = Field(0.05, ge=0, description="clearance added around the footprint")
    inflate_m: float = Field(0.22, ge=0, description="echo growth for the navigation function")
    navfn_cell_m: float = Field(0.1, gt=0)
    navfn_free_robot: bool = Field(
        False,
        description="treat the robot's own cells as free in the navigation function (false: "
        "inside an echo smear the field then leads out instead of making them a pit; "
        "docs/reliability.md)",
    )
    replan_s: float = Field(1.0, gt=0, description="navigation function refresh period")
    handover_m: float = Field(0.8, gt=0, description="posture controller takes over within")
    coastal_weight: float = Field(
        3.0,
        ge=0,
        description="extra cost per metre and per metre beyond coastal_range_m from every "
        "known wall (0: shortest paths)",
    )
    coastal_range_m: float = Field(0.7, gt=0, description="walls closer than this are in view")
    coastal_extend_m: float = Field(
        0.0,
        ge=0,
        description="plan as if each known wall ran on this far beyond both ends of its seen "
        "stretch (indoor walls are long: the robot then keeps their unseen stretches in view, "
        "where there are any; 0: the seen stretches only)",
    )
    coastal_profile: Literal["excess", "blind"] = Field(
        "excess",
        description="excess: the extra cost grows with the distance beyond coastal_range_m; "
        "blind: every cell out of range costs coastal_weight more per metre",
    )
    table_cell_m: float = Field(0.025, gt=0, description="resolution of the clearance table")
    w_progress: float = 1.0
    progress_in: Literal["metres", "cost"] = Field(
        "metres",
        description="an arc's progress, clipped at 1: the navigation function's drop over "
        "v_max * horizon_s times the cost per metre where the robot is ('metres': the metres "
        "it descends the field), or over v_max * horizon_s alone ('cost', the default until "
        "the fifteenth session: out of the walls' coastal range, where a metre costs more "
        "than 1, every arc that moves on saturates the clip, and the posture controller's "
        "straight line to the goal decides; docs/navigation.md)",
    )
    w_clearance: float = 0.2
    w_reference: float = 0.3
    still_reference_weight: float = Field(
        0.0,
        ge=0,
        description="when the best arc is standing still while an admissible one descends the "
        "navigation function, the choice is made again with w_reference times this (1: never "
        "again). In a tight spot the posture controller may ask for a turn in place the robot "
        "has no room for; the arc nearest it is then standing still, and the reference term "
        "kept it there against arcs that descend the field (docs/navigation.md)",
    )
    w_speed: float = 0.05
    w_heading: float = Field(
        0.0,
        ge=0,
        description="weight of each arc's final heading down the navigation function "
        "(the heading term of Fox, Burgard & Thrun's dynamic window), applied when the best "
        "arc makes no progress: a turn in place then beats standing still (0: off)",
    )
    heading_after_s: float = Field(
        2.0, ge=0, description="... once the best arc has made no progress for this long"
    )
    align_deg: float = Field(
        100.0,
        ge=0,
        le=180,
        description="turn in place first whenever the navigation function's way down leads "
        "more than this far off the heading (a rotation shim, as Nav2's "
        "RotationShimController: the window's progress is greedy, and with the way behind it "
        "backs along it at v_min rather than turn round; the nineteenth session's default; "
        "0: off)",
    )
    align_done_deg: float = Field(
        20.0, gt=0, le=180, description="... until the way leads within this of the heading"
    )


@dataclass(frozen=True)
class DWAChoice:
    v: float
    omega: float
    admissible: int  # how many sampled arcs were free
    clearance_m: float  # of the chosen arc
    reference_used: bool  # the posture controller's command was taken as is


class DynamicWindow:
    """Chooses (v, omega) among sampled arcs; see the module docstring."""

    def __init__(
        self,
        cfg: DWAConfig,
        extent: tuple[float, float, float, float],
        footprint_m: tuple[float, float],
        axle_offset_m: float,
    ):
        self.cfg = cfg
        self.navfn = NavigationFunction(extent, cfg.navfn_cell_m)
        self._now = 0.0  # the time of the last ``maybe_replan`` [s]
        self._stall_since = math.inf  # since when the best arc has made no progress [s]
        self._turn_sign = 0  # the rotation shim's turn in place: +1 left, -1 right, 0 none
        self._hx = 0.5 * footprint_m[0] + cfg.margin_m
        self._hy = 0.5 * footprint_m[1] + cfg.margin_m
        self._hx0, self._hy0 = 0.5 * footprint_m[0], 0.5 * footprint_m[1]
        self._d = axle_offset_m
        v = np.union1d(np.linspace(cfg.v_min_m_s, cfg.v_max_m_s, cfg.n_v), [0.0])  # + turn in place
        w = np.linspace(-cfg.omega_max_rad_s, cfg.omega_max_rad_s, cfg.n_omega)
        self._v, self._w = (a.ravel() for a in np.meshgrid(v, w, indexing="ij"))
        still = np.flatnonzero((self._v == 0.0) & (self._w == 0.0))
        self._still = int(still[0]) if len(still) else None  # none with an even n_omega
        self._tk = np.linspace(cfg.horizon_s / cfg.n_t, cfg.horizon_s, cfg.n_t)
        self._plan_t = -np.inf
        self._plan_goal: np.ndarray | None = None
        self._cell_cost: np.ndarray | None = None
        self.reach_m = (
            max(abs(cfg.v_min_m_s), cfg.v_max_m_s) * cfg.horizon_s
            + math.hypot(self._hx, self._hy)
            + axle_offset_m
        )
        # Every arc starts at the robot, so in the robot's frame the arcs never change: their
        # clearance to a point depends only on where the point is. Tabulate it once.
        ends = self._rollout(np.zeros(3), self._v, self._w)[:, -1]
        self._ends, self._end_th = ends[:, :2], ends[:, 2]
        self._table, self._table_half = _clearance_table(
            self._hx,
            self._hy,
            axle_offset_m,
            self.reach_m,
            cfg.table_cell_m,
            tuple(self._v),
            tuple(self._w),
            tuple(self._tk),
        )

    # ---------------------------------------------------------------------------------------
    def maybe_replan(
        self,
        memory_points: np.ndarray | Callable[[], np.ndarray],
        goal_xy: np.ndarray,
        pose: np.ndarray,
        t: float,
    ) -> None:
        """Refresh the navigation function every ``replan_s`` or when the goal moves; the
        remembered obstacle points (N, 2) may be given as a function, called only then."""
        self._now = t
        moved = self._plan_goal is None or np.hypot(*(goal_xy - self._plan_goal)) > 1e-6
        if moved:
            self._turn_sign = 0
        if moved or t - self._plan_t >= self.cfg.replan_s:
            pts = memory_points() if callable(memory_points) else memory_points
            blocked = blocked_cells(pts, self.navfn, self.cfg.inflate_m)
            robot = pose[:2] if self.cfg.navfn_free_robot else None
            self.navfn.plan(blocked, goal_xy, robot, self._cell_cost)
            self._plan_t, self._plan_goal = t, np.asarray(goal_xy, dtype=float).copy()

    def set_known_walls(self, walls: np.ndarray) -> None:
        """Wall segments (K, 2, 2) the localiser knows: plans keep them in sonar range
        (coastal navigation); applied from the next plan on."""
        walls = np.asarray(walls, dtype=float)
        if self.cfg.coastal_extend_m > 0 and len(walls):
            d = walls[:, 1] - walls[:, 0]
            u = d / np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)[:, None]
            ext = self.cfg.coastal_extend_m * u
            walls = np.stack([walls[:, 0] - ext, walls[:, 1] + ext], axis=1)
        self._cell_cost = coastal_cost(
            self.navfn,
            walls,
            self.cfg.coastal_range_m,
            self.cfg.coastal_weight,
            self.cfg.coastal_profile,
        )

    def _rollout(self, pose: np.ndarray, v: np.ndarray, w: np.ndarray) -> np.ndarray:
        """Base-point poses (S, K, 3) along each arc (v, w) held for the horizon."""
        th0 = pose[2]
        t = self._tk[None, :]
        vv, ww = v[:, None], w[:, None]
        th = th0 + ww * t
        small = np.abs(ww) < 1e-9
        safe_w = np.where(small, 1.0, ww)
        ax0 = pose[0] + self._d * math.cos(th0)
        ay0 = pose[1] + self._d * math.sin(th0)
        dx = np.where(small, vv * t * np.cos(th0), vv / safe_w * (np.sin(th) - math.sin(th0)))
        dy = np.where(small, vv * t * np.sin(th0), -vv / safe_w * (np.cos(th) - math.cos(th0)))
        out = np.empty((*th.shape, 3))
        out[..., 0] = ax0 + dx - self._d * np.cos(th)
        out[..., 1] = ay0 + dy - self._d * np.sin(th)
        out[..., 2] = th
        return out

    def _table_clearance(self, pose: np.ndarray, pts: np.ndarray) -> np.ndarray:
        """Clearance (S,) of every sampled arc from the points, by table look-up (float32 as
        the table, or inf everywhere when no point is within its reach)."""
        clear, hit = _table_min(
            self._table,
            float(pose[0]),
            float(pose[1]),
            math.cos(pose[2]),
            math.sin(pose[2]),
            np.ascontiguousarray(pts, dtype=float).reshape(-1, 2),
            self._table_half,
            self.cfg.table_cell_m,
        )
        return clear if hit else np.full(len(clear), np.inf)

    def _clearance(self, poses: np.ndarray, pts: np.ndarray) -> np.ndarray:
        """Smallest box distance (S,) between the footprint along each arc (poses (S, K, 3))
        and the points; negative means a point is inside the footprint grown by the margin."""
        poses = np.ascontiguousarray(poses, dtype=float)
        return _box_clearance(
            poses.reshape(-1, poses.shape[-2], 3),
            np.ascontiguousarray(pts, dtype=float).reshape(-1, 2),
            self._hx,
            self._hy,
        )

    def _downhill(self, pose: np.ndarray, ends: np.ndarray, c_end: np.ndarray) -> np.ndarray:
        """Per arc, how far its final heading points down the navigation function: the fall
        of the cost-to-go from its end (``ends`` (S, 2), where it is ``c_end``) over
        ``HEADING_LOOKAHEAD_M`` straight on, per metre, clipped to [-1, 1] (the cosine of the
        angle to the descent where the cost is 1 per metre). Progress alone scores a turn in
        place as standing still, so a robot whose arcs towards the goal are all blocked
        stands still instead of turning."""
        th = pose[2] + self._end_th
        ahead = ends + HEADING_LOOKAHEAD_M * np.column_stack([np.cos(th), np.sin(th)])
        fall = (c_end - self.navfn.value(ahead)) / HEADING_LOOKAHEAD_M
        return np.clip(fall, -1.0, 1.0)

    def _align(self, pose: np.ndarray, clear: np.ndarray, goal_distance: float) -> int | None:
        """The rotation shim (``align_deg``): the turn in place to take while the navigation
        function's way down leads behind the robot, or None (the window decides). It turns
        the short way round, and only while that turn stays clear of every echo by the
        margin: in a tight spot the window's own arcs (backing out, turning on the spot
        within the margin) know better."""
        cfg = self.cfg
        if not cfg.align_deg or goal_distance < cfg.handover_m:
            self._turn_sign = 0
            return None
        dx, dy = self.navfn.descend(pose[:2], ALIGN_LOOKAHEAD_M) - pose[:2]
        off = math.remainder(math.atan2(dy, dx) - pose[2], math.tau)
        if dx == dy == 0.0 or abs(off) < math.radians(cfg.align_done_deg):
            self._turn_sign = 0
        elif not self._turn_sign and abs(off) > math.radians(cfg.align_deg):
            self._turn_sign = 1 if off >= 0 else -1
        if not self._turn_sign:
            return None
        free = np.flatnonzero((clear > 0.0) & (self._v == 0.0) & (self._w * self._turn_sign > 0))
        if not len(free):
            self._turn_sign = 0
            return None
        # As fast as allowed, slowing down over the last ALIGN_SLOW_S of the turn.
        want = min(abs(off) / ALIGN_SLOW_S, cfg.omega_max_rad_s)
        return int(free[np.argmin(np.abs(np.abs(self._w[free]) - want))])

    def choose(
        self,
        pose: np.ndarray,
        points: np.ndarray,
        reference: tuple[float, float],
        goal_distance: float,
        reference_path: np.ndarray | None = None,
    ) -> DWAChoice:
        """Best (v, omega) for the base pose, the nearby echo points (N, 2) and the posture
        controller's command ``reference`` (with the path (K, 3) it would follow, if known);
        call ``maybe_replan`` before."""
        cfg = self.cfg
        pts = outside_footprint(pose, points, self._hx0, self._hy0)
        v_ref, w_ref = reference
        now = float(self._clearance(np.asarray(pose, dtype=float)[None, None, :], pts)[0])
        if goal_distance < cfg.handover_m:
            if reference_path is None or len(reference_path) == 0:
                reference_path = self._rollout(pose, np.array([v_ref]), np.array([w_ref]))[0]
            ref_clear = float(self._clearance(reference_path[None], pts)[0])
            # Close to the goal the robot is slow: the margin may shrink to 1 cm.
            if ref_clear > 0.01 - cfg.margin_m or (now <= 0.0 and ref_clear >= now - 1e-3):
                return DWAChoice(v_ref, w_ref, -1, ref_clear, True)
        clear = self._table_clearance(pose, pts)
        # Inside the margin already (an echo smear, or parked close to a wall): moves that do
        # not get closer are allowed, or the robot could never leave.
        ok = (clear > 0.0) | ((now <= 0.0) & (clear >= now - 1e-3))
        if not ok.any():
            # Nothing is free: take the arc that gets furthest from the echoes.
            i = int(np.argmax(clear))
            return DWAChoice(float(self._v[i]), float(self._w[i]), 0, float(clear[i]), False)
        turn = self._align(pose, clear, goal_distance)
        if turn is not None:
            self._stall_since = math.inf
            return DWAChoice(0.0, float(self._w[turn]), int(ok.sum()), float(clear[turn]), False)
        c_now = float(self.navfn.value(pose[None, :2])[0])
        ends = _arc_ends(pose, self._ends)
        c_end = self.navfn.value(ends)
        span = cfg.v_max_m_s * cfg.horizon_s
        cost = self.navfn.cell_cost
        if cfg.progress_in == "metres" and cost is not None:
            span *= float(cost[self.navfn.cell_of(pose[:2])])
        progress = np.clip((c_now - c_end) / span, -1.0, 1.0)
        ref_term = -(
            ((self._v - v_ref) / cfg.v_max_m_s) ** 2
            + ((self._w - w_ref) / cfg.omega_max_rad_s) ** 2
        )

        def scores(w_reference: float) -> np.ndarray:
            score = (
                cfg.w_progress * progress
                + cfg.w_clearance * np.minimum(clear, 0.5) / 0.5
                + w_reference * ref_term
                + cfg.w_speed * self._v / cfg.v_max_m_s
            )
            return np.where(ok, score, -np.inf)

        score = scores(cfg.w_reference)
        i = int(np.argmax(score))
        if (
            cfg.still_reference_weight != 1.0
            and self._still is not None
            and i == self._still
            and np.max(np.where(ok, progress, -1.0)) >= STALL_PROGRESS
        ):
            score = scores(cfg.w_reference * cfg.still_reference_weight)
            i = int(np.argmax(score))
        stalled = progress[i] < STALL_PROGRESS
        self._stall_since = min(self._stall_since, self._now) if stalled else math.inf
        if cfg.w_heading and stalled and self._now - self._stall_since >= cfg.heading_after_s:
            # The best arc has made no headway for a while: let the heading decide (a turn in
            # place towards the descent then beats standing still).
            score = score + cfg.w_heading * self._downhill(pose, ends, c_end)
            i = int(np.argmax(score))
        return DWAChoice(
            float(self._v[i]), float(self._w[i]), int(ok.sum()), float(clear[i]), False
        )


_TABLE_ARCS = 8  # arcs per block of the clearance table
HEADING_LOOKAHEAD_M = 0.3  # ``DynamicWindow._downhill``: three cells of the navigation function
ALIGN_LOOKAHEAD_M = 0.5  # ``DynamicWindow._align``: the way down is the path's first 0.5 m
ALIGN_SLOW_S = 0.5  # ... and the turn slows down over its last 0.5 s
STALL_PROGRESS = 0.05  # the best arc gains less (of v_max * horizon_s): the heading term applies


@numba.njit(cache=True, nogil=True)
def _box_clearance(poses, pts, hx, hy):
    """Per arc (S, K poses), the smallest distance between the box of half sizes (hx, hy) at
    each pose and the points (N, 2): Euclidean outside the box's corners, the larger of the
    two axis gaps elsewhere (negative inside)."""
    out = np.full(poses.shape[0], np.inf)
    for a in range(poses.shape[0]):
        for k in range(poses.shape[1]):
            c, s = math.cos(poses[a, k, 2]), math.sin(poses[a, k, 2])
            for m in range(pts.shape[0]):
                dx, dy = pts[m, 0] - poses[a, k, 0], pts[m, 1] - poses[a, k, 1]
                u = abs(c * dx + s * dy) - hx
                w = abs(-s * dx + c * dy) - hy
                gap = math.hypot(u, w) if u > 0 and w > 0 else max(u, w)
                out[a] = min(out[a], gap)
    return out


@numba.njit(cache=True, nogil=True)
def _table_min(table, x, y, c, s, pts, half, cell):
    """Per arc, the smallest tabulated clearance (n, n, S) over the points (N, 2) given in the
    pose's frame (x, y, cos, sin of its heading), and whether any point was in the table."""
    n, n_s = table.shape[0], table.shape[2]
    out = np.full(n_s, np.inf, dtype=np.float32)
    hit = False
    for k in range(pts.shape[0]):
        dx, dy = pts[k, 0] - x, pts[k, 1] - y
        i = math.floor((c * dx + s * dy + half) / cell)
        j = math.floor((-s * dx + c * dy + half) / cell)
        if i < 0 or i >= n or j < 0 or j >= n:
            continue
        hit = True
        for a in range(n_s):
            out[a] = min(out[a], table[i, j, a])
    return out, hit


@lru_cache(maxsize=8)
def _clearance_table(hx, hy, axle, reach, cell, v, w, tk) -> tuple[np.ndarray, float]:
    """For each arc (v, w) held over the times tk from the base pose (0, 0, 0): the smallest
    box distance between the grown footprint and a point, on a grid of robot-frame points
    [-reach, reach]^2 (n, n, S: a cell's arcs side by side) [m], float32. Pure, so cached per
    geometry."""
    n = math.ceil(2 * reach / cell)
    half = 0.5 * n * cell
    centres = -half + (np.arange(n) + 0.5) * cell
    pu, pw = np.meshgrid(centres, centres, indexing="ij")
    pu, pw = pu.ravel(), pw.ravel()
    v, w, t = np.asarray(v)[:, None], np.asarray(w)[:, None], np.asarray(tk)[None, :]
    th = w * t
    small = np.abs(w) < 1e-9
    sw = np.where(small, 1.0, w)
    ax = axle + np.where(small, v * t, v / sw * np.sin(th))
    ay = np.where(small, 0.0, -v / sw * (np.cos(th) - 1.0))
    bx, by = ax - axle * np.cos(th), ay - axle * np.sin(th)
    table = np.full((len(v), n * n), np.inf, dtype=np.float32)
    # A few arcs at a time: the float64 temporaries of all arcs at once would take ~100 MB.
    for a in range(0, len(v), _TABLE_ARCS):
        rows = slice(a, a + _TABLE_ARCS)
        for k in range(th.shape[1]):
            c, s = np.cos(th[rows, k])[:, None], np.sin(th[rows, k])[:, None]
            dx, dy = pu[None, :] - bx[rows, k, None], pw[None, :] - by[rows, k, None]
            u = np.abs(c * dx + s * dy) - hx
            q = np.abs(-s * dx + c * dy) - hy
            gap = np.where((u > 0) & (q > 0), np.hypot(u, q), np.maximum(u, q))
            np.minimum(table[rows], gap.astype(np.float32), out=table[rows])
    return np.ascontiguousarray(table.reshape(len(v), n, n).transpose(1, 2, 0)), half


def _arc_ends(pose: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Arc end points (S, 2) given in the robot frame, in the pose's frame."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.column_stack(
        [pose[0] + c * ends[:, 0] - s * ends[:, 1], pose[1] + s * ends[:, 0] + c * ends[:, 1]]
    )


def outside_footprint(pose: np.ndarray, pts: np.ndarray, hx: float, hy: float) -> np.ndarray:
    """Drop echo points that lie inside the robot's own footprint now: they are arc smear (a
    real obstacle cannot be there), and keeping them would block every move."""
    if len(pts) == 0:
        return pts
    c, s = math.cos(pose[2]), math.sin(pose[2])
    dx, dy = pts[:, 0] - pose[0], pts[:, 1] - pose[1]
    inside = (np.abs(c * dx + s * dy) <= hx) & (np.abs(-s * dx + c * dy) <= hy)
    return pts[~inside]
