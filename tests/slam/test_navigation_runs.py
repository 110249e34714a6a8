"""The navigator driven through the pipeline with the true pose: avoidance, doors, stuck
detection, behaviours (seeded, small scene)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from navigation.navigator import Task
from slam import navtrials, pipeline
from slam.config import RunConfig
from slam.logger import NullLogger


def _cfg(avoider="dwa", **nav):
    cfg = RunConfig(scene="small_room")
    navigation = cfg.navigation.model_validate(
        {**cfg.navigation.model_dump(), "avoider": avoider, **nav}
    )
    return cfg.model_copy(update={"navigation": navigation})


def _run(cfg, tasks, start_world, duration=120.0):
    prepared = pipeline.prepare(cfg)
    prepared = pipeline.Prepared(prepared.scene, tasks, [], np.asarray(start_world, float))
    return pipeline.run(cfg.model_copy(update={"duration_s": duration}), prepared=prepared)


def _goal(name, cfg):
    scene = pipeline.prepare(cfg).scene
    return Task("goal", name, pose=scene.scene.goal(name).as_array(), timeout_s=90.0)


def test_box_between_start_and_goal_is_passed_without_contact():
    cfg = _cfg("dwa")
    result = _run(cfg, [_goal("past_box", cfg)], [1.0, 2.0, 0.0])
    assert result.collisions == 0
    assert result.outcomes[0].status == "reached"
    # The straight line runs through the box: the path must have gone round it.
    assert result.path_length_m > 4.0 + 0.2


def test_without_avoidance_the_box_is_hit():
    cfg = _cfg("none", max_escapes=0)
    result = _run(cfg, [_goal("past_box", cfg)], [1.0, 2.0, 0.0], duration=40.0)
    assert result.collisions >= 1  # the check above can fail: this is the same case without it


def test_doorway_of_077_m_is_crossed():
    cfg = _cfg("dwa")
    scene = pipeline.prepare(cfg).scene
    door = scene.scene.doorway("north_door")
    opening = scene.world_to_f0(np.array([[*p, 0.0] for p in door.opening]))[:, :2]
    from navigation.navigator import Doorway

    tasks = [
        _goal("before_door", cfg),
        Task("door", "north_door", door=Doorway("north_door", opening, door.depth), timeout_s=60.0),
    ]
    result = _run(cfg, tasks, [1.0, 2.0, 0.0])
    assert result.collisions == 0
    assert [o.status for o in result.outcomes] == ["reached", "reached"]
    world = scene.f0_to_world(result.truth_f0)
    assert world[-1, 1] > 4.15 + 0.5  # beyond the north wall
    # While inside the wall's depth, the base point stayed within 6 cm of the centre line.
    inside = (world[:, 1] > 3.9) & (world[:, 1] < 4.25)
    assert inside.any() and np.max(np.abs(world[inside, 0] - 4.385)) < 0.06


def test_a_door_step_is_skipped_when_the_robot_is_on_the_next_goals_side():
    """After a step given up, a door step may find the robot where the next goal is already:
    crossing would take it away (and flip every later door step to the wrong side)."""
    cfg = _cfg("dwa")
    scene = pipeline.prepare(cfg).scene
    door = scene.scene.doorway("north_door")
    opening = scene.world_to_f0(np.array([[*p, 0.0] for p in door.opening]))[:, :2]
    from navigation.navigator import Doorway

    crossing = Task("door", "north_door", door=Doorway("north_door", opening, door.depth))
    result = _run(cfg, [crossing, _goal("before_door", cfg)], [1.0, 2.0, 0.0])
    assert [o.status for o in result.outcomes] == ["skipped", "reached"]
    assert result.collisions == 0
    assert np.max(scene.f0_to_world(result.truth_f0)[:, 1]) < 3.9  # never in the doorway


def test_the_goals_beyond_a_door_given_up_are_skipped():
    """A doorway that cannot be crossed (here one drawn on the solid north wall) is given up,
    and the goal beyond it with it, instead of pushing towards it along the wall; the way
    back through the doorway finds the robot on the next goal's side and is skipped too."""
    cfg = _cfg("dwa")
    scene = pipeline.prepare(cfg).scene
    from navigation.navigator import Doorway

    wall = np.array([[1.5, 4.075, 0.0], [2.27, 4.075, 0.0]])  # world: no opening there
    fake = Doorway("painted_door", scene.world_to_f0(wall)[:, :2], 0.15)
    outside = scene.world_to_f0(np.array([1.885, 5.2, math.pi / 2]))
    tasks = [
        Task("door", "painted_door", door=fake, timeout_s=90.0),
        Task("goal", "outside", pose=outside, timeout_s=60.0),
        Task("door", "painted_door", door=fake, timeout_s=90.0),
        _goal("before_door", cfg),
    ]
    result = _run(cfg, tasks, [1.885, 2.5, math.pi / 2], duration=150.0)
    assert [o.status for o in result.outcomes] == ["failed", "skipped", "skipped", "reached"]
    assert result.collisions == 0
    skipped = result.outcomes[1]
    assert skipped.t_end == skipped.t_start == result.outcomes[0].t_end


def test_stuck_is_detected_and_escaped():
    cfg = _cfg("braitenberg", stuck_s=4.0, max_escapes=1)
    # The goal lies outside, behind the north wall: Braitenberg and the goal pull balance out.
    task = Task(
        "goal",
        "outside",
        pose=pipeline.prepare(cfg).scene.world_to_f0(np.array([2.0, 5.5, math.pi / 2])),
        timeout_s=60.0,
    )
    events = []

    class Events(NullLogger):
        def event(self, text, level="INFO"):
            events.append(text)

    prepared = pipeline.prepare(cfg)
    prepared = pipeline.Prepared(prepared.scene, [task], [], np.array([2.0, 2.5, math.pi / 2]))
    result = pipeline.run(
        cfg.model_copy(update={"duration_s": 60.0}), logger=Events(), prepared=prepared
    )
    out = result.outcomes[0]
    assert out.escapes == 1 and out.status == "failed"
    assert result.collisions == 0
    # The escape turned its quarter turn in the open: logged as done, not as blocked (every
    # finished escape read "blocked both ways" before the fourteenth session).
    ends = [e for e in events if "escape manoeuvre" in e]
    assert ends and all(e.endswith("escape manoeuvre done, resuming") for e in ends), ends


def test_scan_turn_and_wall_following():
    cfg = _cfg("dwa")
    tasks = [
        Task("scan", "scan", scan_rad=2 * math.pi, timeout_s=30.0),
        Task("wall_follow", "left wall", wall=("left", 0.4, 3.0, False), timeout_s=60.0),
    ]
    # Start next to the west wall (x = 0), heading north, the wall on the left at 0.4 m.
    start = [0.4 + 0.2075, 0.8, math.pi / 2]
    result = _run(cfg, tasks, start)
    assert [o.status for o in result.outcomes] == ["reached", "reached"]
    assert result.collisions == 0
    scene = pipeline.prepare(cfg).scene
    world = scene.f0_to_world(result.truth_f0)
    t = result.t
    scan = t <= result.outcomes[0].t_end
    total_turn = np.sum(np.abs(np.diff(np.unwrap(world[scan, 2]))))
    assert total_turn == pytest.approx(2 * math.pi, abs=math.radians(6))
    follow = (t > result.outcomes[1].t_start + 2.0) & (world[:, 1] < 3.0)
    side_gap = world[follow, 0] - 0.2075  # distance of the robot's left side to the wall
    assert np.all(np.abs(side_gap - 0.4) < 0.08)


@pytest.mark.parametrize("source", ["truth", "ekf"])
def test_random_goal_trials_with_dwa(source):
    """Driven by the true pose or by the EKF (started at the known start): every goal reached
    without a collision, the true pose at the end within the controller's tolerance (truth)
    or, by the EKF, within 25 cm (its errors there: 1-18 cm)."""
    cfg = RunConfig(localisation={"pose_source": source})
    scene = pipeline.prepare(cfg).scene
    trials = navtrials.draw_trials(scene, cfg.robot, 6, seed=11)
    for i, trial in enumerate(trials):
        res = navtrials.run_trial(cfg, scene, trial, seed=i, timeout_s=90.0)
        assert res.reached and res.collisions == 0, (i, res)
        assert res.final_error_m < (0.02 if source == "truth" else 0.25), (i, res)


def test_wall_following_stops_at_the_concave_corner():
    cfg = _cfg("dwa")
    tasks = [Task("wall_follow", "left wall", wall=("left", 0.4, 8.0, True), timeout_s=60.0)]
    result = _run(cfg, tasks, [0.4 + 0.2075, 0.8, math.pi / 2])
    assert result.outcomes[0].status == "reached" and result.collisions == 0
    world = pipeline.prepare(cfg).scene.f0_to_world(result.truth_f0)
    # Stopped facing the north wall (y = 4.0): its nose within the set distance + 5 cm.
    nose = world[-1, 1] + 0.2092
    assert 4.0 - 0.45 - 0.06 < nose < 4.0 - 0.3
    assert result.path_length_m < 3.2  # it did not go round the corner
