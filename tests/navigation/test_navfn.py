"""The navigation function: shortest paths, and coastal costs that keep a known wall in view."""

from __future__ import annotations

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
