"""The navigation function: shortest paths, and coastal costs that keep a known wall in view."""

from __future__ import annotations

import math

import numpy as np
import pytest

from navigation.navfn import NavigationFunction, coastal_cost


def _descend(nf: NavigationFunction, start: np.ndarray, steps: int = 400) -> np.ndarray:
    """Follow the field downhill from ``start`` over the 8 neighbours (cell centres)."""
    r, c = nf.cell_of(start)
    path = [(r, c)]
    for _ in range(steps):
        best = min(
            ((r + dr, c + dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if dr or dc),
            key=lambda rc: (
                nf.cost[rc] if 0 <= rc[0] < nf.shape[0] and 0 <= rc[1] < nf.shape[1] else np.inf
            ),
        )
        if nf.cost[best] >= nf.cost[r, c]:
            break
        r, c = best
        path.append((r, c))
    rc = np.array(path)
    return nf.origin + (rc[:, ::-1] + 0.5) * nf.cell


def test_coastal_cost_grows_beyond_sonar_range():
    nf = NavigationFunction((0.0, 10.0, 0.0, 6.0), 0.1)
    wall = np.array([[[0.0, 0.0], [10.0, 0.0]]])  # along y = 0
    cost = coastal_cost(nf, wall, range_m=0.7, weight=2.0)
    ys = nf.origin[1] + (np.arange(nf.shape[0]) + 0.5) * nf.cell
    column = cost[:, 50]
    assert np.all(column[ys < 0.6] == 1.0)
    assert column[np.argmin(np.abs(ys - 3.05))] == pytest.approx(1 + 2.0 * (3.05 - 0.7), abs=0.1)
    assert np.all(coastal_cost(nf, np.zeros((0, 2, 2)), 0.7, 2.0) == 1.0)
    # The "blind" profile: out of range is out of range, however far.
    blind = coastal_cost(nf, wall, range_m=0.7, weight=2.0, profile="blind")[:, 50]
    assert np.all(blind[ys < 0.6] == 1.0)
    assert np.all(blind[ys > 0.8] == 3.0)


def test_coastal_route_keeps_the_wall_in_view():
    # From (1, 2) to (9, 2) with a known wall along y = 0: the shortest path is straight at
    # y = 2 (blind); the coastal one drops to the wall and runs along it.
    nf = NavigationFunction((0.0, 10.0, 0.0, 6.0), 0.1)
    blocked = np.zeros(nf.shape, dtype=bool)
    start, goal = np.array([1.0, 2.0]), np.array([9.0, 2.0])
    nf.plan(blocked, goal, start)
    straight = _descend(nf, start)
    cost = coastal_cost(nf, np.array([[[0.0, 0.0], [10.0, 0.0]]]), 0.7, 2.0)
    nf.plan(blocked, goal, start, cost)
    coastal = _descend(nf, start)
    assert np.max(np.abs(straight[:, 1] - 2.0)) < 0.15
    assert np.min(coastal[:, 1]) < 0.8 and np.hypot(*(coastal[-1] - goal)) < 0.15


def test_replanning_with_changed_inputs_changes_the_field():
    """A plan with the inputs of the last one keeps its field; any change recomputes it (the
    field must match a fresh planner's in every case)."""
    nf = NavigationFunction((0.0, 4.0, 0.0, 4.0), 0.1)
    goal, robot = np.array([3.5, 3.5]), np.array([0.5, 0.5])
    free = np.zeros(nf.shape, dtype=bool)
    wall = free.copy()
    wall[20, 5:40] = True
    for blocked, cost in ((free, None), (free, None), (wall, None), (wall, np.full(nf.shape, 2.0))):
        nf.plan(blocked, goal, robot, cost)
        fresh = NavigationFunction((0.0, 4.0, 0.0, 4.0), 0.1)
        fresh.plan(blocked, goal, robot, cost)
        np.testing.assert_array_equal(nf.cost, fresh.cost)
    nf.plan(wall, np.array([0.5, 3.5]), robot)
    fresh = NavigationFunction((0.0, 4.0, 0.0, 4.0), 0.1)
    fresh.plan(wall, np.array([0.5, 3.5]), robot)
    np.testing.assert_array_equal(nf.cost, fresh.cost)


def _scipy_field(nf: NavigationFunction, blocked, goal_rc, cell_cost):
    """The field as scipy's sparse Dijkstra gives it, on the graph written out edge by edge."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    rows, cols = nf.shape
    idx = np.arange(rows * cols).reshape(rows, cols)
    src, dst, length = [], [], []
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        r = np.arange(max(0, -dr), rows - max(0, dr))
        c = np.arange(max(0, -dc), cols - max(0, dc))
        a, b = idx[np.ix_(r, c)].ravel(), idx[np.ix_(r + dr, c + dc)].ravel()
        src += [a, b]
        dst += [b, a]
        length += [np.full(a.size, nf.cell * math.hypot(dr, dc))] * 2
    src, dst, length = np.concatenate(src), np.concatenate(dst), np.concatenate(length)
    flat = blocked.ravel()
    weight = length * np.where(flat[src] | flat[dst], 1e6, 1.0)
    if cell_cost is not None:
        cc = cell_cost.ravel()
        weight = weight * (0.5 * (cc[src] + cc[dst]))
    graph = csr_matrix((weight, (src, dst)), shape=(rows * cols, rows * cols))
    return dijkstra(graph, directed=True, indices=goal_rc[0] * cols + goal_rc[1]).reshape(
        rows, cols
    )


def test_the_compiled_dijkstra_is_scipys_bit_for_bit():
    # Random obstacles (some cut the room in two: the far side is reached only through
    # blocked cells) and coastal costs; the field is the sparse-graph Dijkstra's exactly.
    rng = np.random.default_rng(2)
    nf = NavigationFunction((0.0, 6.0, 0.0, 4.0), 0.1)
    walls = np.array([[[0.5, 0.5], [5.5, 0.5]], [[3.0, 0.5], [3.0, 3.5]]])
    for trial in range(6):
        blocked = rng.random(nf.shape) < 0.25
        if trial == 0:
            blocked[:, 30] = True  # a wall across
        cost = None if trial % 2 else coastal_cost(nf, walls, 1.0, rng.uniform(0.5, 5.0))
        goal = np.array([rng.uniform(0.2, 5.8), rng.uniform(0.2, 3.8)])
        nf.plan(blocked, goal, np.array([3.0, 2.0]), cost)
        freed = blocked.copy()
        for xy in (goal, np.array([3.0, 2.0])):
            r, c = nf.cell_of(xy)
            freed[max(r - 1, 0) : r + 2, max(c - 1, 0) : c + 2] = False
        want = _scipy_field(nf, freed, nf.cell_of(goal), cost)
        assert np.array_equal(nf.cost, want)
        assert np.isfinite(nf.cost).all()


def test_inside_an_echo_smear_the_field_leads_the_way_out_unless_the_robot_is_freed():
    """A robot 15 cm from an echoed wall stands in the wall's inflated cells; its goal is
    behind the wall, round its left end (the right one reaches the grid's edge). Not freed,
    the field along the smear falls towards that end; with the robot's own cells freed they
    are a pit that every way out climbs from (``DWAConfig.navfn_free_robot``)."""
    nf = NavigationFunction((0.0, 4.0, 0.0, 4.0), 0.1)
    centres = nf.origin + (np.stack(np.meshgrid(*map(np.arange, nf.shape[::-1])), -1) + 0.5) * 0.1
    x, y = centres[..., 0], centres[..., 1]
    blocked = np.hypot(x - np.clip(x, 1.0, 4.0), y - 2.0) < 0.22  # the wall y = 2, x >= 1
    robot = np.array([2.0, 1.85])
    assert blocked[nf.cell_of(robot)]
    around = robot + np.array([[-0.4, 0.0], [0.0, 0.0], [0.4, 0.0]])
    nf.plan(blocked, np.array([2.0, 3.0]))
    left, here, right = nf.value(around)
    assert left < here < right
    assert here - left == pytest.approx(0.4, abs=0.1)  # the way round is 0.4 m shorter
    nf.plan(blocked, np.array([2.0, 3.0]), robot)
    left, here, right = nf.value(around)
    assert here < left - 1e3 and here < right - 1e3
