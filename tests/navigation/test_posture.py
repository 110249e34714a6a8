"""The Siegwart posture controller: stability conditions, and the issue's accuracy figures."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from navigation.kinematics import wheel_command
from navigation.posture import PostureConfig, PostureController, PostureGains
from sim.simulator import SimConfig, Simulator


def test_book_gains_satisfy_every_condition():
    report = PostureGains().stability()
    assert report.locally_stable and report.strongly_stable
    assert report.strong_margin == pytest.approx(8 - 2.5 - 6 / math.pi)  # 3.59
    skeleton = PostureGains(k_rho=0.2, k_alpha=1.0, k_beta=-0.2).stability()
    assert skeleton.strong_margin == pytest.approx(1 - 1 / 3 - 0.4 / math.pi)  # 0.54


@pytest.mark.parametrize(
    "gains", [dict(k_beta=0.5), dict(k_rho=-1.0), dict(k_alpha=2.0, k_rho=3.0)]
)
def test_unstable_gains_are_refused_unless_allowed(gains):
    with pytest.raises(ValidationError, match="not stable"):
        PostureGains(**gains)
    g = PostureGains(**gains, allow_unstable=True)
    assert not g.stability().locally_stable


def test_locally_stable_but_not_strongly():
    report = PostureGains(k_rho=3.0, k_alpha=4.0, k_beta=-1.5).stability()
    assert report.locally_stable and not report.strongly_stable
    assert "VIOLATED" in report.describe()


def test_reverse_when_goal_is_behind():
    ctl = PostureController(PostureConfig())
    ctl.set_goal(np.array([-2.0, 0.0, 0.0]))
    out = ctl(np.array([0.0, 0.0, 0.0]))
    assert out.direction == -1 and out.v < 0
    ctl.set_goal(np.array([2.0, 0.0, 0.0]))
    assert ctl(np.array([0.0, 0.0, 0.0])).direction == 1


def test_a_restart_backs_up_to_a_goal_a_jump_put_behind_the_robot():
    """A fix moves the estimate 0.2 m past the goal, which was approached forwards: kept,
    the forward direction turns at the limit with the goal behind (a loop round it); chosen
    again (``restart``), the robot backs up to it."""
    ctl = PostureController(PostureConfig(omega_max_rad_s=1.5, reverse_max_m=1.0))
    goal = np.array([0.0, 0.0, math.pi])
    ctl.set_goal(goal)
    assert ctl(np.array([1.0, 0.0, math.pi])).direction == 1  # approached facing it
    past = np.array([-0.2, 0.0, math.pi])  # the jump: now 0.2 m beyond it
    kept = ctl(past)
    assert kept.direction == 1 and abs(kept.omega) == pytest.approx(1.5)
    ctl.restart()
    again = ctl(past)
    assert again.direction == -1 and again.v < 0 and abs(again.omega) < 1e-9
    assert ctl(goal).reached and ctl(past).reached  # reached is kept ...
    ctl.restart()
    assert not ctl(past).reached  # ... until a restart judges it again


def test_hundred_random_goals_in_an_empty_room(empty_room, robot):
    """Issue figure: 100 seeded starts 1-5 m from a random goal, book gains (3, 8, -1.5),
    speed limited only by the wheels, true pose: rho < 1 cm, |dtheta| < 1 deg, no reversal."""
    rng = np.random.default_rng(2024)
    ctl = PostureController(PostureConfig(tol_rho_m=0.005, tol_theta_deg=0.5), robot.axle_offset_m)
    sim = Simulator(empty_room, robot, SimConfig(), np.random.default_rng(0))
    worst_rho = worst_th = 0.0
    reversals = 0
    for _ in range(100):
        goal = np.array([rng.uniform(3, 7), rng.uniform(3, 7), rng.uniform(-math.pi, math.pi)])
        d, b = rng.uniform(1, 5), rng.uniform(-math.pi, math.pi)
        start = np.array(
            [goal[0] + d * math.cos(b), goal[1] + d * math.sin(b), rng.uniform(-math.pi, math.pi)]
        )
        start[:2] = np.clip(start[:2], 0.4, 9.6)  # keep the start in the room
        sim.start_pose = start
        frame = sim.reset()
        ctl.set_goal(goal)
        last_sign = 0
        for _ in range(600):
            out = ctl(frame.true_pose)
            if out.reached:
                break
            if abs(out.v) > 1e-9:
                s = 1 if out.v > 0 else -1
                reversals += last_sign != 0 and s != last_sign
                last_sign = s
            frame = sim.step(wheel_command(out.v, out.omega, robot))
        assert out.reached
        p = frame.true_pose
        worst_rho = max(worst_rho, math.hypot(p[0] - goal[0], p[1] - goal[1]))
        worst_th = max(worst_th, abs(math.remainder(p[2] - goal[2], 2 * math.pi)))
    assert sim.collisions == 0
    assert worst_rho < 0.01
    assert math.degrees(worst_th) < 1.0
    assert reversals == 0
