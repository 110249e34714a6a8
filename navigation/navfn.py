"""A navigation function: cost-to-go to a goal over the remembered obstacles (Dijkstra).

The local planner follows this field downhill, which is what keeps it out of the local minima
of purely reactive avoidance (a goal behind a door leaf, a U of chairs). Unknown space counts
as free; remembered echo cells are inflated by about half the robot's width. The graph is the
grid itself, 8-connected, an edge as long as the step between the cell centres; Dijkstra runs
compiled on it (a binary heap), with the same edge weights and the same sums as the sparse
graph of ``scipy.sparse.csgraph.dijkstra``, whose field it reproduces bit for bit (a shortest
distance does not depend on the order in which ties leave the heap).

Coastal navigation (Roy, Burgard, Fox & Thrun, ICRA 1999): a sonar robot localises only where
a known wall is within range, so a cell further than ``range_m`` from every known wall costs
``1 + weight * (excess distance)`` per metre instead of 1. Routes then keep a wall in view
when the detour is cheaper than the blind stretch it saves.
"""

from __future__ import annotations

import math

import cv2
import numba
import numpy as np

_BLOCKED_COST = 1e6  # cost of entering a blocked cell: finite, so the field is defined there


class NavigationFunction:
    """Cost-to-go [m] on a grid of ``cell_m`` covering ``extent`` (same frame as the poses)."""

    def __init__(self, extent: tuple[float, float, float, float], cell_m: float = 0.1):
        xmin, xmax, ymin, ymax = extent
        self.origin = np.array([xmin, ymin], dtype=float)
        self.cell = cell_m
        self.shape = (math.ceil((ymax - ymin) / cell_m), math.ceil((xmax - xmin) / cell_m))
        # The 8 neighbour offsets and their edge lengths [m].
        steps = [(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if dr or dc]
        self._steps = np.array(steps, dtype=np.int64)
        self._lengths = np.array([cell_m * math.hypot(dr, dc) for dr, dc in steps])
        self.cost = np.zeros(self.shape)
        self.goal: np.ndarray | None = None
        self._inputs: tuple | None = None  # (blocked, goal cell, cell cost) of the last plan

    @property
    def cell_cost(self) -> np.ndarray | None:
        """The cost per metre of each cell the current field was computed with (None: 1)."""
        return None if self._inputs is None else self._inputs[2]

    def cell_of(self, xy: np.ndarray) -> tuple[int, int]:
        c, r = np.floor((np.asarray(xy, dtype=float) - self.origin) / self.cell).astype(int)
        return int(np.clip(r, 0, self.shape[0] - 1)), int(np.clip(c, 0, self.shape[1] - 1))

    def plan(
        self,
        blocked: np.ndarray,
        goal_xy: np.ndarray,
        robot_xy: np.ndarray | None = None,
        cell_cost: np.ndarray | None = None,
    ) -> None:
        """Recompute the field towards ``goal_xy`` with ``blocked`` cells (shape ``self.shape``)
        and a cost per metre of each cell (>= 1, default 1: plain path length).

        The goal's own cells are treated as free, so that a goal an echo smear reaches stays
        the bottom of the field, and so are the robot's at ``robot_xy`` if given. Freed inside
        a smear, they are a pit (every way out crosses a blocked cell) and a local planner
        sees no arc that keeps its distance gain; left blocked (None), the robot sees the
        smear's gradient of the way out.
        """
        blocked = blocked.copy()
        for xy in (goal_xy,) if robot_xy is None else (goal_xy, robot_xy):
            r, c = self.cell_of(xy)
            blocked[max(r - 1, 0) : r + 2, max(c - 1, 0) : c + 2] = False
        r, c = self.cell_of(goal_xy)
        inputs = (blocked, r * self.shape[1] + c, cell_cost)
        if self._inputs is not None and _same_inputs(self._inputs, inputs):
            self.goal = np.asarray(goal_xy, dtype=float).copy()
            return  # the field would come out the same
        self._inputs = (blocked, inputs[1], None if cell_cost is None else cell_cost.copy())
        cc = np.zeros((0, 0)) if cell_cost is None else np.asarray(cell_cost)
        self.cost = _dijkstra(blocked, cc, r, c, self._steps, self._lengths, _BLOCKED_COST)
        self.goal = np.asarray(goal_xy, dtype=float).copy()

    def descend(self, xy: np.ndarray, length_m: float) -> np.ndarray:
        """Where the shortest path from ``xy`` leads after about ``length_m``: steepest descent
        from cell to cell of the field (Dijkstra's field has no minimum but the goal, so this
        is the start of the path itself; unlike the field's value at points around the robot
        it never jumps a thin smear of blocked cells). The centre of the cell reached."""
        r, c = self.cell_of(xy)
        r, c = _descend(self.cost, r, c, self._steps, max(1, round(length_m / self.cell)))
        return self.origin + self.cell * (np.array([c, r], dtype=float) + 0.5)

    def value(self, xy: np.ndarray) -> np.ndarray:
        """Cost-to-go at points (N, 2), bilinear between cell centres [m]."""
        xy = np.ascontiguousarray(np.atleast_2d(xy), dtype=float)
        return _bilinear(self.cost, self.origin[0], self.origin[1], self.cell, xy)


@numba.njit(cache=True, nogil=True)
def _bilinear(k, x0, y0, cell, xy):
    """Bilinear interpolation of the cell-centred field ``k`` (rows y, columns x) at the points
    (N, 2); beyond the outer centres the edge cells' values are held."""
    rows, cols = k.shape
    out = np.empty(xy.shape[0])
    for n in range(xy.shape[0]):
        fx, fy = (xy[n, 0] - x0) / cell - 0.5, (xy[n, 1] - y0) / cell - 0.5
        c0 = min(max(math.floor(fx), 0), cols - 2)
        r0 = min(max(math.floor(fy), 0), rows - 2)
        tx = min(max(fx - c0, 0.0), 1.0)
        ty = min(max(fy - r0, 0.0), 1.0)
        top = k[r0, c0] * (1 - tx) + k[r0, c0 + 1] * tx
        bottom = k[r0 + 1, c0] * (1 - tx) + k[r0 + 1, c0 + 1] * tx
        out[n] = top * (1 - ty) + bottom * ty
    return out


@numba.njit(cache=True, nogil=True)
def _descend(k, r, c, steps, n):
    """Up to ``n`` moves from (r, c), each to the neighbour of lowest cost-to-go below the
    current cell's; stops at the bottom."""
    rows, cols = k.shape
    for _ in range(n):
        br, bc, best = r, c, k[r, c]
        for e in range(steps.shape[0]):
            rr, cc = r + steps[e, 0], c + steps[e, 1]
            if 0 <= rr < rows and 0 <= cc < cols and k[rr, cc] < best:
                br, bc, best = rr, cc, k[rr, cc]
        if br == r and bc == c:
            break
        r, c = br, bc
    return r, c


def _same_inputs(a: tuple, b: tuple) -> bool:
    (blocked_a, goal_a, cost_a), (blocked_b, goal_b, cost_b) = a, b
    if goal_a != goal_b or not np.array_equal(blocked_a, blocked_b):
        return False
    if cost_a is None or cost_b is None:
        return cost_a is cost_b
    return np.array_equal(cost_a, cost_b)


@numba.njit(cache=True, nogil=True)
def _dijkstra(blocked, cell_cost, r0, c0, steps, lengths, blocked_cost):
    """Cost-to-go from every cell to (r0, c0) on the 8-connected grid: an edge costs its
    length, times ``blocked_cost`` when either end is blocked, times the mean of its ends'
    ``cell_cost`` (none when that is empty). A binary heap of (distance, cell) pairs with
    decrease-key (each cell queued once) over the grid framed by settled cells, so that no
    neighbour needs a bounds check."""
    rows, cols = blocked.shape
    has_cost = cell_cost.shape[0] > 0
    W = cols + 2  # padded: a frame of settled cells stops the search at the edges
    N = (rows + 2) * W
    dist = np.full(N, np.inf)
    pos = np.full(N, -1, dtype=np.int64)  # heap slot, -1 never queued, -2 settled
    blk = np.zeros(N, dtype=np.bool_)
    cc = np.ones(N, dtype=cell_cost.dtype) if has_cost else np.ones(1, dtype=cell_cost.dtype)
    for r in range(rows):
        for c in range(cols):
            blk[(r + 1) * W + c + 1] = blocked[r, c]
            if has_cost:
                cc[(r + 1) * W + c + 1] = cell_cost[r, c]
    for c in range(W):
        pos[c] = pos[(rows + 1) * W + c] = -2
    for r in range(rows + 2):
        pos[r * W] = pos[r * W + W - 1] = -2
    off = np.empty(steps.shape[0], dtype=np.int64)
    for e in range(steps.shape[0]):
        off[e] = steps[e, 0] * W + steps[e, 1]
    heap = np.empty(rows * cols, dtype=np.int64)
    # Each slot's distance beside its cell (a copy of dist[heap[k]]): the sifts compare
    # neighbouring slots without a second indirection (2.47 -> 2.20 ms a plan).
    hd = np.empty(rows * cols)
    src = (r0 + 1) * W + c0 + 1
    dist[src] = 0.0
    heap[0], hd[0], pos[src], n = src, 0.0, 0, 1
    while n:
        node = heap[0]
        pos[node] = -2
        n -= 1
        if n:
            last, dl, k = heap[n], hd[n], 0
            while True:
                child = 2 * k + 1
                if child >= n:
                    break
                if child + 1 < n and hd[child + 1] < hd[child]:
                    child += 1
                if hd[child] >= dl:
                    break
                heap[k], hd[k] = heap[child], hd[child]
                pos[heap[k]] = k
                k = child
            heap[k], hd[k] = last, dl
            pos[last] = k
        d = dist[node]
        b = blk[node]
        for e in range(off.shape[0]):
            nb = node + off[e]
            p = pos[nb]
            if p == -2:
                continue
            w = lengths[e] * (blocked_cost if b or blk[nb] else 1.0)
            if has_cost:
                # The ends' sum in the array's own precision, as numpy sums them.
                w = w * (0.5 * (cc[nb] + cc[node]))
            nd = d + w
            if nd < dist[nb]:
                dist[nb] = nd
                if p == -1:
                    p = n
                    n += 1
                while p:
                    parent = (p - 1) // 2
                    if hd[parent] <= nd:
                        break
                    heap[p], hd[p] = heap[parent], hd[parent]
                    pos[heap[p]] = p
                    p = parent
                heap[p], hd[p] = nb, nd
                pos[nb] = p
    out = np.empty((rows, cols))
    for r in range(rows):
        for c in range(cols):
            out[r, c] = dist[(r + 1) * W + c + 1]
    return out


def blocked_cells(points: np.ndarray, target: NavigationFunction, radius_m: float) -> np.ndarray:
    """Cells of ``target`` that hold one of ``points`` (N, 2), grown by ``radius_m``."""
    rows, cols = target.shape
    grid = np.zeros((rows, cols), dtype=np.uint8)
    if len(points):
        ij = np.floor((points - target.origin) / target.cell).astype(int)
        ok = (ij[:, 0] >= 0) & (ij[:, 0] < cols) & (ij[:, 1] >= 0) & (ij[:, 1] < rows)
        grid[ij[ok, 1], ij[ok, 0]] = 1
    k = max(0, round(radius_m / target.cell))
    if k:
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * k + 1, 2 * k + 1))
        grid = cv2.dilate(grid, kernel)
    return grid > 0


def coastal_cost(
    target: NavigationFunction,
    walls: np.ndarray,
    range_m: float,
    weight: float,
    profile: str = "excess",
) -> np.ndarray:
    """Cost per metre of each cell of ``target``: 1 within ``range_m`` of one of the wall
    segments ``walls`` (K, 2, 2); beyond it, ``profile`` ``"excess"`` adds ``weight`` per
    metre of the excess distance, ``"blind"`` adds ``weight`` wherever it is (a blind metre
    costs the same however far the wall: what the odometry loses depends on how far the robot
    drives out of range, not on how deep into the open)."""
    rows, cols = target.shape
    if len(walls) == 0 or weight == 0:
        return np.ones((rows, cols))
    free = np.full((rows, cols), 255, dtype=np.uint8)
    px = np.round((np.asarray(walls) - target.origin) / target.cell - 0.5).astype(int)
    for (c0, r0), (c1, r1) in px:
        cv2.line(free, (int(c0), int(r0)), (int(c1), int(r1)), 0, 1)
    d = cv2.distanceTransform(free, cv2.DIST_L2, 5) * target.cell
    if profile == "blind":
        return 1.0 + weight * (d > range_m)
    return 1.0 + weight * np.maximum(d - range_m, 0.0)
