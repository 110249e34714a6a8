"""Waypoints (``via`` steps): passed once within their tolerance, whatever the heading, and
not counted as goals."""

from __future__ import annotations

import math

import numpy as np

from navigation.navigator import NavigationConfig, Navigator, Task
from navigation.posture import PostureConfig
from sim.mission import ViaStep
from slam.config import load_config
from slam.pipeline import mission_tasks, prepare


def _nav(robot, first: Task) -> Navigator:
    after = Task("goal", "beyond", pose=np.array([8.0, 2.0, 0.0]))
    cfg = NavigationConfig(avoider="none")
    return Navigator([first, after], robot, PostureConfig(), cfg, (0, 10, 0, 10), 0.05)


def test_a_waypoint_is_passed_whatever_the_heading_where_a_goal_is_not(robot):
    """0.2 m short of a pose whose heading is 90 deg off the robot's: the waypoint (0.25 m,
    any heading) is done and the robot drives on to the next step; the goal with the same
    tolerance and the posture controller's heading tolerance is not."""
    pose = np.array([5.0, 2.0, math.pi / 2])
    here, none = np.array([4.8, 2.0, 0.0]), np.full(robot.n_sonars, np.inf)
    via = _nav(robot, Task("via", "w", pose=pose, tol_m=0.25, tol_deg=math.inf))
    cmd = via.update(here, none, 0.0, here)
    assert via.outcomes[0].status == "reached" and via.outcomes[1].status == "active"
    assert cmd.v > 0
    goal = _nav(robot, Task("goal", "g", pose=pose, tol_m=0.25))
    goal.update(here, none, 0.0, here)
    assert goal.outcomes[0].status == "active"


def test_via_steps_become_waypoint_tasks_and_the_goal_figures_leave_them_out():
    cfg = load_config(None)
    prepared = prepare(cfg)
    vias = [t for t in prepared.tasks if t.kind == "via"]
    assert [t.name for t in vias] == ["partition_east_of_right_door", "cupboard_front"]
    assert all(t.tol_deg == math.inf for t in vias)
    assert [t.tol_m for t in vias] == [0.25, 0.2]
    want = prepared.scene.scene.waypoint("cupboard_front").as_array()
    np.testing.assert_allclose(vias[1].pose, want)
    # The tour's nine goals are the practical's; the two waypoints are not among them.
    assert sum(t.kind == "goal" for t in prepared.tasks) == 9
    one = mission_tasks(prepared.scene, [ViaStep(via="cupboard_front", timeout_s=7.0)], cfg)
    assert one[0].kind == "via" and one[0].timeout_s == 7.0 and one[0].tol_m == 0.25


def test_a_fix_where_the_robot_cannot_stand_is_refused(robot):
    """``free_pose`` says where the footprint is clear of the scene's blocking bodies: a fix
    beyond x = 5 m (inside a cupboard, say) is refused with an event, one before it kept."""
    task = Task("goal", "g", pose=np.array([8.0, 2.0, 0.0]))
    nav = Navigator(
        [task], robot, PostureConfig(), NavigationConfig(), (0, 10, 0, 10), 0.05,
        free_pose=lambda p: p[0] < 5.0,
    )  # fmt: skip
    cov = np.eye(3) * 1e-4
    events = []
    kept = (np.array([4.9, 2.0, 0.0]), cov)
    assert nav._possible(kept, 1.0, events) is kept and not events
    assert nav._possible((np.array([5.1, 2.0, 0.0]), cov), 1.0, events) is None
    assert [e.kind for e in events] == ["fix_impossible"]
    assert nav._possible(None, 1.0, events) is None and len(events) == 1


def test_the_scene_says_where_the_robot_cannot_stand():
    """The pipeline's check, on the advRob scene: in front of the cupboard the robot stands;
    2-6 cm past the cupboard's end, where a lost fix once put it, it does not (a footprint
    3 cm inside each side still overlaps)."""
    from slam.pipeline import _free_pose

    cfg = load_config(None)
    prepared = prepare(cfg)
    free = _free_pose(prepared.scene, cfg.robot, 0.03)
    assert free(np.array([6.1, 1.2, math.pi / 2]))
    assert not free(np.array([6.46, 0.52, math.radians(-10.7)]))
    assert not free(np.array([5.8, 0.3, 0.0]))  # inside the cupboard
