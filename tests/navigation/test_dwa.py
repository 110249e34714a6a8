"""Echo memory, navigation function and the dynamic window."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from navigation.dwa import DWAConfig, DynamicWindow
from navigation.memory import EchoMemory
from navigation.navfn import NavigationFunction, blocked_cells
from navigation.posture import PostureConfig, PostureController


def test_an_echo_stamps_the_cells_under_its_arc(robot):
    mem = EchoMemory(
        (0, 10, 0, 10), robot.sonar_xy, robot.sonar_yaw, arc_half_angle_deg=12, arc_samples=5
    )
    ranges = np.full(16, np.inf)
    ranges[3] = 0.5  # US4, +10 deg
    pose = np.array([5.0, 5.0, 0.3])
    sensor = (
        pose[:2]
        + np.array([[math.cos(0.3), -math.sin(0.3)], [math.sin(0.3), math.cos(0.3)]])
        @ robot.sonar_xy[3]
    )
    bearings = 0.3 + math.radians(10) + np.radians(np.linspace(-12, 12, 5))
    arc = sensor + 0.5 * np.column_stack([np.cos(bearings), np.sin(bearings)])
    want = {(int(r), int(c)) for c, r in np.floor(arc / mem.cell)}  # the extent starts at 0
    mem.add(pose, ranges, t=1.0)
    assert set(zip(*np.nonzero(mem.occupied(1.0)), strict=True)) == want
    assert len(mem.points_near(pose[:2], 1.0, t=2.0)) == len(want)
    assert len(mem.points_near(pose[:2], 1.0, t=1.0 + mem.horizon_s + 0.1)) == 0  # forgotten


def test_with_two_hits_an_echo_counts_once_another_reading_confirms_it(robot):
    mem = EchoMemory((0, 10, 0, 10), robot.sonar_xy, robot.sonar_yaw, min_hits=2, confirm_s=0.5)
    ranges = np.full(16, np.inf)
    ranges[3] = 0.5
    pose = np.array([5.0, 5.0, 0.3])
    mem.add(pose, ranges, t=1.0)
    assert not mem.occupied(1.0).any()  # one reading, even where its samples share a cell
    mem.add(pose, ranges, t=2.0)  # too late to confirm the first
    assert not mem.occupied(2.0).any()
    mem.add(pose, ranges, t=2.4)
    assert mem.occupied(2.4).sum() == (mem.stamp == 2.4).sum() > 0


def test_navigation_function_goes_round_a_wall():
    nf = NavigationFunction((0, 15, 0, 15), 0.1)
    wall = np.array([[7.5, y] for y in np.arange(2, 13, 0.05)])
    nf.plan(blocked_cells(wall, nf, 0.2), np.array([12.0, 7.5]), np.array([2.0, 7.5]))
    around = 2 * math.hypot(5.5, 5.75)  # via the wall's end at y = 13.25
    assert nf.value(np.array([[2.0, 7.5]]))[0] == pytest.approx(around, rel=0.05)
    assert nf.value(np.array([[12.0, 7.5]]))[0] < 0.15


def test_the_descent_follows_the_path_round_a_wall_not_across_it():
    nf = NavigationFunction((0, 15, 0, 15), 0.1)
    wall = np.array([[7.5, y] for y in np.arange(2, 14, 0.05)])  # its south end is nearer
    start = np.array([7.0, 7.5])  # 0.5 m before the wall, the goal 0.5 m beyond it
    nf.plan(blocked_cells(wall, nf, 0.2), np.array([8.0, 7.5]), start)
    ahead = nf.descend(start, 1.0)
    assert np.hypot(*(ahead - start)) == pytest.approx(1.0, abs=0.45)  # 10 cells, any way
    assert ahead[0] < 7.5 - 0.2 and ahead[1] < start[1] - 0.5  # along the wall, southwards
    assert np.allclose(nf.descend(np.array([8.0, 7.5]), 1.0), [8.05, 7.55])  # the bottom


@pytest.mark.parametrize("align_deg", [0.0, 100.0])
def test_the_rotation_shim_turns_round_instead_of_backing_to_a_goal_behind(align_deg):
    """Open floor, the goal 3 m behind the robot: the window's greedy progress backs towards
    it at v_min (0.15 m/s); with the shim the robot turns in place the short way until the way
    is within ``align_done_deg``, then drives on forwards."""
    d = DynamicWindow(DWAConfig(align_deg=align_deg), (0, 10, 0, 10), (0.519, 0.415), 0.0445)
    pose, goal, none = np.array([5.0, 5.0, 0.3]), np.array([2.0, 5.0]), np.zeros((0, 2))
    choices = []
    for k in range(40):  # 4 s of decisions, each held for 0.1 s
        d.maybe_replan(none, goal, pose, 0.1 * k)
        c = d.choose(pose, none, (0.0, 0.5), float(np.hypot(*(goal - pose[:2]))))
        choices.append(c)
        pose = pose + 0.1 * np.array([c.v * math.cos(pose[2]), c.v * math.sin(pose[2]), c.omega])
    if not align_deg:
        assert choices[0].v < 0 and pose[0] < 4.8  # backed towards the goal
        return
    turning = [c for c in choices if c.v == 0.0]
    assert turning == choices[: len(turning)] and all(c.omega > 0 for c in turning)  # left
    assert abs(math.remainder(pose[2] - math.pi, math.tau)) < math.radians(20)
    assert all(c.v > 0 for c in choices[len(turning) :]) and pose[0] < 4.0


def test_clearance_table_matches_the_exact_check():
    d = DynamicWindow(DWAConfig(), (0, 10, 0, 10), (0.519, 0.415), 0.0445)
    rng = np.random.default_rng(0)
    pts = rng.uniform(4, 6, (300, 2))
    pose = np.array([5.0, 5.0, 0.3])
    table = d._table_clearance(pose, pts)
    exact = d._clearance(d._rollout(pose, d._v, d._w), pts)
    near = exact < 1.0
    assert np.max(np.abs(table[near] - exact[near])) <= d.cfg.table_cell_m * math.sqrt(0.5) + 1e-6


def test_never_chooses_an_arc_into_a_wall():
    d = DynamicWindow(DWAConfig(), (0, 10, 0, 10), (0.519, 0.415), 0.0445)
    wall = np.array([[5.6, y] for y in np.arange(3.0, 7.0, 0.05)])  # 0.34 m ahead of the nose
    pose = np.array([5.0, 5.0, 0.0])
    d.maybe_replan(wall, np.array([8.0, 5.0]), pose, 0.0)
    choice = d.choose(pose, wall, (0.5, 0.0), 3.0)
    arc = d._rollout(pose, np.array([choice.v]), np.array([choice.omega]))
    assert d._clearance(arc, wall)[0] > 0.0
    assert choice.admissible > 0 and choice.v < 0.5


def test_far_goal_behind_is_faced_not_reversed():
    ctl = PostureController(PostureConfig(reverse_max_m=1.0), 0.0445)
    ctl.set_goal(np.array([-3.0, 0.0, 0.0]))
    out = ctl(np.array([0.0, 0.0, 0.0]))
    assert out.direction == 1 and out.v == 0.0 and abs(out.omega) > 0  # turn in place first
    ctl.set_goal(np.array([-0.5, 0.0, 0.0]))
    assert ctl(np.array([0.0, 0.0, 0.0])).direction == -1  # close: back up as the book says


def test_predicted_path_ends_at_the_goal():
    ctl = PostureController(PostureConfig(), 0.0445)
    ctl.set_goal(np.array([1.0, 0.5, 0.0]))
    path = ctl.predict(np.array([0.0, 0.0, 0.0]), horizon_s=10.0, dt=0.02)
    assert np.hypot(*(path[-1, :2] - [1.0, 0.5])) < 0.02
    assert ctl(np.array([0.0, 0.0, 0.0])).v > 0  # predict() left the controller as it was


@pytest.mark.parametrize("w_heading", [0.0, 0.3])
def test_the_heading_term_turns_a_robot_whose_way_ahead_is_blocked(w_heading):
    """Walls 0.42 m ahead and 0.55 m behind, the goal 3.5 m to the left: every arc that
    moves is blocked or leads away, and progress alone scores a turn in place as standing
    still, so without the heading term the robot creeps on at 1.3 cm/s; with it, once that
    has lasted ``heading_after_s``, it turns left, where the navigation function falls."""
    cfg = DWAConfig(w_heading=w_heading, heading_after_s=2.0)
    d = DynamicWindow(cfg, (0, 10, 0, 10), (0.519, 0.415), 0.0445)
    ys = np.arange(3.0, 7.0, 0.05)
    walls = np.vstack(
        [
            np.column_stack([np.full_like(ys, 5.42), ys]),
            np.column_stack([np.full_like(ys, 4.45), ys]),
        ]
    )
    pose = np.array([5.0, 5.0, 0.0])
    choices = []
    for k in range(25):  # 2.5 s of decisions, the robot held in place
        d.maybe_replan(walls, np.array([5.0, 8.5]), pose, 0.1 * k)
        choices.append(d.choose(pose, walls, (0.0, 0.5), 3.5))
    assert all(c.admissible > 0 for c in choices)
    for c in choices[:20]:  # stalled for less than heading_after_s: as without the term
        assert c.omega == 0.0 and c.v < 0.02
    for c in choices[20:]:
        if w_heading:
            assert c.omega > 0.5 and c.v < 0.1
        else:
            assert c.omega == 0.0 and c.v < 0.02


@pytest.mark.parametrize("progress_in", ["cost", "metres"])
def test_progress_in_metres_follows_the_coastal_route(progress_in):
    """A known wall along y = 0, the robot 1.6 m from it (out of sonar range) heading for a
    goal 8 m ahead, the posture controller's command straight on. The coastal field falls
    fastest towards the wall, but out there it falls by 2.8 per metre: in cost units every
    arc that moves on gains more than the clip and they tie, so the reference keeps the robot
    going straight, blind. In metres of descent the arc down the field wins: it drops to the
    wall's coastal range and runs along it."""
    d = DynamicWindow(DWAConfig(progress_in=progress_in), (0, 10, -1, 6), (0.519, 0.415), 0.0445)
    d.set_known_walls(np.array([[[0.0, 0.0], [10.0, 0.0]]]))
    pose, goal, none = np.array([1.0, 1.6, 0.0]), np.array([9.0, 1.6]), np.zeros((0, 2))
    ys = []
    for k in range(60):  # 6 s, each choice held for 0.1 s
        d.maybe_replan(none, goal, pose, 0.1 * k)
        c = d.choose(pose, none, (0.5, 0.0), float(np.hypot(*(goal - pose[:2]))))
        th = pose[2]
        pose = pose + 0.1 * np.array([c.v * math.cos(th), c.v * math.sin(th), c.omega])
        ys.append(pose[1])
    assert pose[0] > 3.5  # it went on, either way
    if progress_in == "cost":
        assert min(ys) > 1.55
    else:
        assert ys[-1] < 0.8 and min(ys) > 0.6


def test_known_walls_can_be_planned_as_running_on():
    """``coastal_extend_m``: the coastal cost treats a known wall as longer than its seen
    stretch, by that much at both ends."""
    seen = np.array([[[0.0, 0.0], [2.0, 0.0]]])  # along y = 0, seen from x = 0 to 2
    costs = {}
    for extend in (0.0, 2.0):
        d = DynamicWindow(
            DWAConfig(coastal_extend_m=extend), (-3, 7, -1, 4), (0.519, 0.415), 0.0445
        )
        d.set_known_walls(seen)
        costs[extend] = {
            x: float(d._cell_cost[d.navfn.cell_of(np.array([x, 0.3]))]) for x in (1.0, 3.5, 5.0)
        }
    assert costs[0.0][1.0] == costs[2.0][1.0] == 1.0
    assert costs[0.0][3.5] > 2.0 and costs[2.0][3.5] == 1.0  # 1.5 m past the end: in view
    assert costs[2.0][5.0] > 1.0  # 1 m past the extension: not


@pytest.mark.parametrize("still_reference_weight", [1.0, 0.0])
def test_a_reference_the_robot_has_no_room_for_does_not_keep_it_standing(still_reference_weight):
    """Tour seed 34 at ghost_default, in the gap between the ghost's foliage and the partition
    (2.8 cm of clearance): the posture controller asks for a turn in place to the right, which
    the gap has no room for. The admissible arc nearest that command is standing still, and
    with the reference term at full weight it beat every arc that descends the navigation
    function, for 10 s at a time (four escapes, the goal given up). Chosen again without the
    reference, the robot backs out turning left."""
    data = json.loads((Path(__file__).parent / "data" / "tight_spot.json").read_text())
    cfg = DWAConfig(coastal_weight=3.0, still_reference_weight=still_reference_weight)
    d = DynamicWindow(cfg, (-2.075, 12.925, -4.55, 10.45), (0.519, 0.415), 0.0445)
    d.set_known_walls(np.array(data["known_walls"]))
    pose, echoes = np.array(data["pose"]), np.array(data["memory_points"])
    d.maybe_replan(echoes, np.array(data["goal"]), pose, 0.0)
    c = d.choose(pose, echoes, tuple(data["reference"]), data["goal_distance"])
    assert c.admissible > 0
    if still_reference_weight == 1.0:
        assert c.v == 0.0 and c.omega == 0.0
    else:
        assert c.v < 0.0 and c.omega > 0.5


def test_without_a_stand_still_arc_the_window_still_chooses():
    """An even ``n_omega`` has no zero turn rate: no arc stands still, so the second choice of
    ``still_reference_weight`` never applies, and the window is built and chooses as ever."""
    d = DynamicWindow(DWAConfig(n_omega=16), (0, 10, 0, 10), (0.519, 0.415), 0.0445)
    pose, none = np.array([5.0, 5.0, 0.0]), np.zeros((0, 2))
    d.maybe_replan(none, np.array([8.0, 5.0]), pose, 0.0)
    c = d.choose(pose, none, (0.3, 0.0), 3.0)
    assert c.admissible > 0 and c.v > 0.3
