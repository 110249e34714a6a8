"""The door pass locates the robot across a doorway before it enters (``navigation.doorfix``)
and backs off to try again when a crossing is blocked or off the centre line."""

from __future__ import annotations

import math

import numpy as np
import pytest

from navigation.behaviours import DoorPass
from navigation.doorfix import DoorModel
from navigation.navigator import NavigationConfig, Navigator, Task, _lost_centres, _ring_points
from navigation.posture import PostureConfig
from sim import geometry as geo
from sim.sonar import SonarConfig, SonarModel

SONAR = SonarConfig(profile="coppeliasim", sigma_range_m=0.005)  # the default run's noise


def _door(advrob, name):
    """The doorway's opening (world), its depth, its frame seen from the main room (south of
    the partition: x through the door, northwards) and its leaves in that frame."""
    d = advrob.scene.doorway(name)
    opening = np.asarray(d.opening, dtype=float)
    frame = np.array([*opening.mean(axis=0), math.pi / 2])
    leaves = tuple(geo.transform_points(geo.inverse(frame), p) for p in advrob.scene.leaves_of(d))
    return opening, d.depth, frame, leaves


def _approach(sonar, robot, frame, w, psi, u_end, rng, n=30, speed=0.25, dt=0.05):
    """Poses (n, 3) in the door frame of a straight drive ending at u_end, w (heading psi),
    and the noisy readings there (the scene's, world frame)."""
    s = np.arange(n)[::-1] * speed * dt
    poses = np.column_stack([u_end - s * math.cos(psi), w - s * math.sin(psi), np.full(n, psi)])
    mounts = np.ascontiguousarray(np.column_stack([robot.sonar_xy, robot.sonar_yaw]))
    world = geo.transform_poses(frame, poses)
    ranges = np.array([sonar.add_noise(sonar.exact_mounted(mounts, p), rng) for p in world])
    return poses, ranges


@pytest.mark.parametrize("name", ["left_door", "right_door"])
def test_the_approach_fix_finds_the_offset_across_the_door(advrob, robot, name):
    """Straight approaches off the centre line by up to 0.29 m (0.09 m on the leaf's side:
    farther, the robot would be in the leaf), heading off by up to 5 deg, the guess centred,
    aligned and 11-14 cm wrong in depth (off the search grids): every fix within 2 cm across
    and 3 cm along, and few refused."""
    opening, depth, frame, leaves = _door(advrob, name)
    assert len(leaves) == 1  # the leaf swung into the main room
    sonar = SonarModel(SONAR, advrob.sonar)
    mounts = np.column_stack([robot.sonar_xy, robot.sonar_yaw])
    model = DoorModel(float(np.ptp(opening[:, 0])), depth, SONAR, mounts, leaves=leaves)
    rng = np.random.default_rng(7)
    errors, refused = [], 0
    for w in (-0.287, -0.143, 0.012, 0.093):
        for psi in np.radians([-4.7, 0.3, 5.2]):
            for du in (-0.137, 0.113):
                poses, ranges = _approach(sonar, robot, frame, w, psi, -0.55, rng)
                rel = geo.transform_poses(geo.inverse(poses[-1]), poses)
                loc = model.locate(rel, ranges, np.array([poses[-1, 0] + du, 0.0, 0.0]))
                if loc is None:
                    refused += 1
                    continue
                errors.append((loc.w - poses[-1, 1], loc.u - poses[-1, 0]))
    errors = np.abs(np.array(errors))
    assert refused <= 3
    assert errors[:, 0].max() < 0.02
    assert errors[:, 1].max() < 0.03
    assert np.median(errors[:, 0]) < 0.006


def test_the_scenes_faces_give_the_fix_leaving_the_west_office(advrob, robot):
    """Out of the west office through the left door, the office's west wall runs 0.5 m
    beside the door: the doorway alone explains too few of the echoes to give a fix (57-69 %
    on the tour); matched against the scene's faces within 2 m of the door, every approach
    gets one, within 2 cm across and 3 cm along."""
    d = advrob.scene.doorway("left_door")
    opening = np.asarray(d.opening, dtype=float)
    frame = np.array([*opening.mean(axis=0), -math.pi / 2])  # from the office, southwards
    width = float(np.ptp(opening[:, 0]))
    sonar = SonarModel(SONAR, advrob.sonar)
    mounts = np.column_stack([robot.sonar_xy, robot.sonar_yaw])
    doorway = DoorModel(width, d.depth, SONAR, mounts)  # its leaf is on the far side
    faces = advrob.faces_near(opening.mean(axis=0), 2.0, frame)
    scene = DoorModel(width, d.depth, SONAR, mounts, faces=faces)
    rng = np.random.default_rng(5)
    errors, doorway_fixes = [], 0
    for w in (-0.12, 0.0, 0.1):
        for psi in np.radians([-3.1, 2.4]):
            for du in (-0.12, 0.1):
                poses, ranges = _approach(sonar, robot, frame, w, psi, -0.55, rng)
                rel = geo.transform_poses(geo.inverse(poses[-1]), poses)
                guess = np.array([poses[-1, 0] + du, 0.0, 0.0])
                doorway_fixes += doorway.locate(rel, ranges, guess) is not None
                loc = scene.locate(rel, ranges, guess)
                assert loc is not None
                errors.append((loc.w - poses[-1, 1], loc.u - poses[-1, 0]))
    errors = np.abs(np.array(errors))
    assert doorway_fixes <= 2
    assert errors[:, 0].max() < 0.02 and errors[:, 1].max() < 0.03


def test_no_echo_is_no_fix(robot):
    mounts = np.column_stack([robot.sonar_xy, robot.sonar_yaw])
    model = DoorModel(0.77, 0.18, SONAR, mounts)
    rel = np.zeros((30, 3))
    rel[:, 0] = -np.arange(30)[::-1] * 0.0125
    ranges = np.full((30, robot.n_sonars), np.inf)  # nothing within 1 m
    assert model.locate(rel, ranges, np.array([-1.5, 0.0, 0.0])) is None


def _drive(pose, v, omega, dt=0.05):
    return np.array(
        [
            pose[0] + v * dt * math.cos(pose[2]),
            pose[1] + v * dt * math.sin(pose[2]),
            pose[2] + omega * dt,
        ]
    )


@pytest.mark.parametrize("offset", [-0.3, 0.1])
def test_a_crossing_off_the_centre_line_backs_off_before_the_posts(advrob, robot, offset):
    """The estimate says centred, the robot is 0.3 m off (0.1 m towards the leaf): the
    approach fix says so, the
    estimate takes it (as the EKF does), and the crossing backs off to the staging distance
    long before the robot reaches the wall; then it is ready to approach again."""
    opening, depth, frame, leaves = _door(advrob, "left_door")
    sonar = SonarModel(SONAR, advrob.sonar)
    mounts = np.ascontiguousarray(np.column_stack([robot.sonar_xy, robot.sonar_yaw]))
    model = DoorModel(float(np.ptp(opening[:, 0])), depth, SONAR, mounts, leaves=leaves)
    true = geo.compose(frame, np.array([-1.2, offset, 0.0]))  # at the staging distance
    shift = geo.compose(frame, np.array([0.0, -offset, 0.0]))[:2] - frame[:2]
    door = DoorPass(opening, depth, true, sonar_xy=robot.sonar_xy)
    door.model = model
    door.phase = "cross"
    rng = np.random.default_rng(8)
    events, fixes, closest = [], 0, math.inf
    for _ in range(400):
        est = true.copy()
        est[:2] += shift
        ranges = sonar.add_noise(sonar.exact_mounted(mounts, true), rng)
        if door.phase == "cross":
            out = door.cross(est, ranges, true)
        else:
            out = door.retreat(est, ranges)
            if out.done:
                break
        events += [kind for kind, _ in out.events]
        if out.fix is not None:
            fixes += 1
            shift = out.fix[0][:2] - true[:2]  # the filter takes the fix
        true = _drive(true, out.v, out.omega)
        closest = min(closest, -geo.compose(geo.inverse(frame), true)[0] - depth / 2)
    assert fixes == 1 and events == ["door_blocked"] and door.retries == 1
    assert door.phase == "approach"
    assert door.realigning  # by the fix's lateral error: a lost robot may simply retry
    assert closest > 0.3  # the base point stayed 0.3 m short of the wall face
    assert geo.compose(geo.inverse(frame), true)[0] < -1.05  # back at the staging distance


@pytest.mark.parametrize("name, located", [("right_door", True), ("left_door", False)])
def test_a_crossing_blocked_at_the_staging_pose_backs_off_and_locates_itself(
    advrob, robot, name, located
):
    """At the staging pose by the estimate, the robot 8.5 cm towards the leaf and turned
    4.5 deg towards it (seed 19 of the consistent profile, at the right door): the leaf's end
    is 0.2 m ahead of a front sonar within five periods, before the approach fix has its
    readings. The retreat must not end on the spot (it did: the staging distance was
    reached, and the four attempts went in 0.15 s); it backs off 0.3 m, the readings on the
    way locate the robot at the right door, and the estimate that takes the fix is on the
    true pose when the crossing is tried again. At the left door the same readings are
    ambiguous (the fix refused four times): no fix, never a wrong one."""
    opening, depth, frame, leaves = _door(advrob, name)
    sonar = SonarModel(SONAR, advrob.sonar)
    mounts = np.ascontiguousarray(np.column_stack([robot.sonar_xy, robot.sonar_yaw]))
    model = DoorModel(float(np.ptp(opening[:, 0])), depth, SONAR, mounts, leaves=leaves)
    true = geo.compose(frame, np.array([-1.2, 0.085, math.radians(4.5)]))
    est = geo.compose(frame, np.array([-1.2, 0.0, 0.0]))
    door = DoorPass(opening, depth, est, sonar_xy=robot.sonar_xy)
    door.model = model
    door.phase = "cross"
    rng = np.random.default_rng(11)
    events, fixes, periods = [], [], 0
    while door.phase != "approach" and periods < 100:
        ranges = sonar.add_noise(sonar.exact_mounted(mounts, true), rng)
        if door.phase == "cross":
            out = door.cross(est, ranges, true)
        else:
            out = door.retreat(est, ranges, true)
        events += [kind for kind, _ in out.events]
        if out.fix is not None:
            fixes.append(out.fix[0])
            est = out.fix[0].copy()  # the filter takes the fix
        moved = _drive(true, out.v, out.omega)
        est = geo.compose(est, geo.compose(geo.inverse(true), moved))  # odometry
        true = moved
        periods += 1
    assert events == ["door_blocked"] and door.retries == 1 and door.phase == "approach"
    assert not door.realigning  # by an echo: a lost robot waits again before it retries
    assert periods > 20  # not on the spot: 0.3 m at 0.15 m/s
    assert geo.compose(geo.inverse(frame), true)[0] < -1.4  # behind the staging pose
    assert len(fixes) == int(located)
    if located:
        err = geo.compose(geo.inverse(true), est)
        assert np.hypot(err[0], err[1]) < 0.03 and abs(math.degrees(err[2])) < 2.0


@pytest.mark.parametrize("name", ["left_door", "right_door"])
def test_a_guess_beyond_the_search_gives_no_fix_rather_than_a_wrong_one(advrob, robot, name):
    """The estimate 1.1-1.3 m wrong along the normal (the pose lies beyond the search's
    1 m): refused every time, never a wrong pose."""
    opening, depth, frame, leaves = _door(advrob, name)
    sonar = SonarModel(SONAR, advrob.sonar)
    mounts = np.column_stack([robot.sonar_xy, robot.sonar_yaw])
    model = DoorModel(float(np.ptp(opening[:, 0])), depth, SONAR, mounts, leaves=leaves)
    rng = np.random.default_rng(9)
    for du in (1.1, 1.2, -1.3):
        for w in (-0.2, 0.05):
            for u_end in (-0.55, -0.8, -1.1):
                poses, ranges = _approach(sonar, robot, frame, w, 0.05, u_end, rng)
                rel = geo.transform_poses(geo.inverse(poses[-1]), poses)
                guess = np.array([poses[-1, 0] + du, 0.0, 0.0])
                assert model.locate(rel, ranges, guess) is None


def test_a_false_echo_does_not_block_a_crossing_that_confirms_its_triggers(robot):
    """With ``confirm_steps`` 10 (the faulty-sonar settings) one close echo ahead is noise;
    ten in a row block the crossing."""
    opening = np.array([[-0.385, 0.0], [0.385, 0.0]])
    pose = np.array([0.0, -1.2, math.pi / 2])  # at the staging distance, facing the door
    door = DoorPass(opening, 0.18, pose, sonar_xy=robot.sonar_xy, confirm_steps=10)
    door.phase = "cross"
    clear = np.full(robot.n_sonars, np.inf)
    spike = clear.copy()
    spike[3] = 0.1
    for k in range(30):  # one false echo every third period, moving on
        pose = pose + np.array([0.0, 0.0125, 0.0])
        out = door.cross(pose, spike if k % 3 == 0 else clear)
        assert out.events == [] and door.phase == "cross"
    for k in range(10):
        out = door.cross(pose + np.array([0.0, 0.0125 * (k + 1), 0.0]), spike)
    assert [kind for kind, _ in out.events] == ["door_blocked"] and door.phase == "retreat"


def test_between_the_posts_only_an_echo_straight_on_blocks_the_crossing(robot):
    """Between the posts (by the estimate) the outer front sonars (+-30 deg) have them beside:
    their close echoes do not block. An echo straight on does: a robot that is not where its
    estimate says faces a wall, not the office (slip-burst seed 13, lost 2.6 m off, drove
    into the partition through a doorway it believed it was in)."""
    opening = np.array([[-0.385, 0.0], [0.385, 0.0]])
    between = np.array([0.0, 0.0, math.pi / 2])  # on the opening's line, facing through
    outer = np.full(robot.n_sonars, np.inf)
    outer[[2, 5]] = 0.15
    door = DoorPass(opening, 0.18, between, sonar_xy=robot.sonar_xy)
    door.phase = "cross"
    for k in range(5):
        assert door.cross(between + np.array([0.0, 0.0125 * k, 0.0]), outer).events == []
    centre = np.full(robot.n_sonars, np.inf)
    centre[4] = 0.15
    out = door.cross(between + np.array([0.0, 0.07, 0.0]), centre)
    assert out.events == [("door_blocked", "echo 0.15 m ahead straight on in the doorway")]
    assert door.phase == "retreat"


@pytest.mark.parametrize("confirm_steps", [1, 4, 10])
def test_a_confirmed_block_comes_as_far_from_the_post_as_an_unconfirmed_one(robot, confirm_steps):
    """A post closing in ahead at the door speed. With ``confirm_steps`` 10 and the trigger at
    0.2 m the block came ten periods later, 12 cm on, the front sonar reading 8 cm: the body's
    front is 5 cm ahead of it, its corner 10 cm at 18 deg (slip-burst seed 20 touched the
    post). The trigger moves out by the confirmation's travel: the block comes at 0.2 m."""
    opening = np.array([[-0.385, 0.0], [0.385, 0.0]])
    pose = np.array([0.0, -1.2, math.pi / 2])
    door = DoorPass(opening, 0.18, pose, sonar_xy=robot.sonar_xy, confirm_steps=confirm_steps)
    door.phase = "cross"
    ranges = np.full(robot.n_sonars, np.inf)
    near = 0.5
    for _ in range(60):
        near -= 0.25 * 0.05  # at the door speed (0.25 m/s), one period
        ranges[3] = near
        out = door.cross(pose, ranges)
        if out.events:
            break
    assert [kind for kind, _ in out.events] == ["door_blocked"]
    assert 0.2 - 0.0125 <= near < 0.2


@pytest.mark.parametrize("start, end", [(-0.95, -1.1), (-1.15, -1.45)])
def test_the_retreat_backs_off_farther_only_when_blocked_at_the_staging_distance(robot, start, end):
    """Blocked 0.25 m past the staging distance (1.2 m; the retreat ends 0.1 m short of it),
    the robot backs off to that distance, as it always did; blocked behind it, 0.3 m farther
    than where it was blocked. (Backing off 0.3 m from every block took the 20-tour mission
    from 179 to 113 of 180 goals.)"""
    opening = np.array([[-0.385, 0.0], [0.385, 0.0]])
    pose = np.array([0.0, start, math.pi / 2])  # facing the door, ``start`` along its normal
    door = DoorPass(opening, 0.18, pose, sonar_xy=robot.sonar_xy)
    door.phase = "cross"
    spike = np.full(robot.n_sonars, np.inf)
    spike[3] = 0.1
    assert [kind for kind, _ in door.cross(pose, spike).events] == ["door_blocked"]
    clear = np.full(robot.n_sonars, np.inf)
    while door.phase == "retreat":
        out = door.retreat(pose, clear)
        pose = pose + np.array([0.0, out.v * 0.05, 0.0])
    assert pose[1] == pytest.approx(end, abs=0.01)


def _goal_run(advrob, robot, cov, steps=45, offset=(0.2, -0.15, 4.0), oracle=False):
    """The navigator heading for ghost_default (0.8 m from the partition, beside a plant),
    its estimate 25 cm and 4 deg off (``offset``: x, y, deg) while the robot creeps towards
    the goal: the first command with a fix and the true pose then (None, None: no fix).
    ``oracle``: the navigator drives with the true pose and is given the estimate beside."""
    f0 = advrob.f0_pose
    goal = geo.compose(f0, advrob.scene.goal("ghost_default").as_array())
    faces = advrob.faces_near(goal[:2], 2.0, np.zeros(3))
    tasks = [Task("goal", "ghost_default", pose=goal, faces=faces)]
    nav = Navigator(
        tasks, robot, PostureConfig(), NavigationConfig(), advrob.bounds, 0.05, sonar=SONAR
    )
    sonar = SonarModel(SONAR, advrob.sonar)
    mounts = np.ascontiguousarray(np.column_stack([robot.sonar_xy, robot.sonar_yaw]))
    true = geo.compose(goal, np.array([-0.6, 0.3, -0.4]))
    offset = np.array([offset[0], offset[1], math.radians(offset[2])])
    rng = np.random.default_rng(3)
    for k in range(steps):
        true = _drive(true, 0.1, 0.0)
        ranges = sonar.add_noise(sonar.exact_mounted(mounts, true), rng)
        if oracle:
            cmd = nav.update(
                true.copy(), ranges, 0.05 * k, true.copy(), cov, estimate=true + offset
            )
        else:
            cmd = nav.update(true + offset, ranges, 0.05 * k, true.copy(), cov)
        if cmd.position_fix is not None:
            return cmd, true
    return None, None


def test_an_uncertain_estimate_is_located_on_the_way_to_a_goal(advrob, robot):
    """A goal beside a plant and the partition: with an uncertain estimate the navigator
    matches the last 30 readings against the scene's faces around the goal and returns the
    pose, to be confirmed before it may re-localise; a pose without a covariance never
    asks."""
    cov = np.diag([0.2**2, 0.2**2, math.radians(5.0) ** 2])
    cmd, true = _goal_run(advrob, robot, cov)
    assert cmd is not None and cmd.position_fix_confirm
    z, R = cmd.position_fix
    assert np.hypot(*(z[:2] - true[:2])) < 0.03
    assert abs(math.degrees(geo.wrap_angle(z[2] - true[2]))) < 1.5
    assert np.sqrt(np.diag(R)) == pytest.approx([0.08, 0.08, math.radians(4.0)])
    assert _goal_run(advrob, robot, None)[0] is None
    confident = np.diag([0.03**2, 0.03**2, math.radians(1.0) ** 2])  # below place_fix_sigma_m
    assert _goal_run(advrob, robot, confident)[0] is None


@pytest.mark.parametrize("stuck_place_fix", [True, False])
def test_a_stuck_robot_is_located_however_certain_its_estimate(advrob, robot, stuck_place_fix):
    """The robot held 0.6 m from ghost_default (something it cannot see pins it), its
    estimate 10 cm off with a std of 7.5 cm, below ``place_fix_sigma_m``: no place fix while it
    is stuck; when the escape starts (10 s), ``stuck_place_fix`` tries one window whatever the
    std, and it finds the true pose (consistent profile seed 11: 10 cm off, std 7.5 cm, stuck
    beside the plant until the goal was given up)."""
    f0 = advrob.f0_pose
    goal = geo.compose(f0, advrob.scene.goal("ghost_default").as_array())
    tasks = [
        Task(
            "goal", "ghost_default", pose=goal, faces=advrob.faces_near(goal[:2], 2.0, np.zeros(3))
        )
    ]
    cfg = NavigationConfig(stuck_place_fix=stuck_place_fix)
    nav = Navigator(tasks, robot, PostureConfig(), cfg, advrob.bounds, 0.05, sonar=SONAR)
    sonar = SonarModel(SONAR, advrob.sonar)
    mounts = np.ascontiguousarray(np.column_stack([robot.sonar_xy, robot.sonar_yaw]))
    true = geo.compose(goal, np.array([-0.6, 0.3, -0.4]))
    offset = np.array([0.08, -0.06, math.radians(1.0)])
    cov = np.diag([0.075**2, 0.075**2, math.radians(2.0) ** 2])
    rng = np.random.default_rng(5)
    fixes, stuck_at = [], None
    for k in range(260):
        ranges = sonar.add_noise(sonar.exact_mounted(mounts, true), rng)
        cmd = nav.update(true + offset, ranges, 0.05 * k, true.copy(), cov)
        if stuck_at is None and any(e.kind == "stuck" for e in cmd.events):
            stuck_at = k
        if cmd.position_fix is not None:
            fixes.append((k, cmd.position_fix[0]))
    assert stuck_at is not None and 195 <= stuck_at <= 205  # stuck_s = 10 s
    if not stuck_place_fix:
        assert fixes == []
        return
    assert [k for k, _ in fixes] == [stuck_at]
    z = fixes[0][1]
    assert np.hypot(*(z[:2] - true[:2])) < 0.03
    assert abs(math.degrees(geo.wrap_angle(z[2] - true[2]))) < 3.0  # the fix's std is 4 deg


def test_the_fixes_serve_the_estimate_whatever_drives(advrob, robot):
    """Driving with the true pose (the oracle) and given the localiser's uncertain estimate
    beside it, the navigator takes the place fix around the estimate, as when the estimate
    drives: the same fix. With the estimate 2.5 m off, away from the goal's surroundings,
    none, though the true pose is beside the goal."""
    cov = np.diag([0.2**2, 0.2**2, math.radians(5.0) ** 2])
    cmd, true = _goal_run(advrob, robot, cov, oracle=True)
    ref, _ = _goal_run(advrob, robot, cov)
    assert cmd is not None and cmd.position_fix_confirm
    np.testing.assert_array_equal(cmd.position_fix[0], ref.position_fix[0])
    assert np.hypot(*(cmd.position_fix[0][:2] - true[:2])) < 0.03
    assert _goal_run(advrob, robot, cov, offset=(-2.5, 0.0, 0.0), oracle=True)[0] is None


OFF = np.array([-0.3, 0.27, math.radians(15.0)])  # a lost estimate's error: 40 cm, 15 deg


def _creep(advrob, robot, offset, lost, steps, sd=(0.03, 1.0), cfg=None):
    """The robot creeping along beside the plant and the partition near ghost_default while
    its estimate, confident (``sd``: 3 cm, 1 deg), is ``offset`` off, on the way to a goal far
    away (no goal or door to fix against on its way): (command, true pose) each period."""
    far = geo.compose(advrob.f0_pose, np.array([0.5, 0.5, 0.0]))
    tasks = [Task("goal", "far", pose=far, faces=np.zeros((0, 3, 2)))]
    faces = advrob.faces_near(np.zeros(2), math.inf, np.zeros(3))
    nav = Navigator(
        tasks, robot, PostureConfig(), cfg or NavigationConfig(), advrob.bounds, 0.05,
        sonar=SONAR, scene_faces=faces,
    )  # fmt: skip
    sonar = SonarModel(SONAR, advrob.sonar)
    mounts = np.ascontiguousarray(np.column_stack([robot.sonar_xy, robot.sonar_yaw]))
    goal = geo.compose(advrob.f0_pose, advrob.scene.goal("ghost_default").as_array())
    true = geo.compose(goal, np.array([-0.6, 0.3, -0.4]))
    cov = np.diag([sd[0] ** 2, sd[0] ** 2, math.radians(sd[1]) ** 2])
    rng = np.random.default_rng(3)
    for k in range(steps):
        true = _drive(true, 0.1, 0.0)
        ranges = sonar.add_noise(sonar.exact_mounted(mounts, true), rng)
        yield nav.update(true + offset, ranges, 0.05 * k, true.copy(), cov, lost=lost), true


def _lost_run(advrob, robot, lost, steps=45):
    """The first command of ``_creep`` (40 cm, 15 deg off) with a fix and the true pose then
    (None, None: no fix)."""
    runs = _creep(advrob, robot, OFF, lost, steps)
    return next(((c, t) for c, t in runs if c.position_fix is not None), (None, None))


def test_a_lost_estimate_is_located_against_the_scene_wherever_it_has_faces(advrob, robot):
    """A filter that says it is lost: its covariance says nothing of its error, so the
    readings are matched against the scene's faces around the estimate within 0.75 m and
    25 deg of it, away from any goal or door, and the pose found is to be confirmed."""
    cmd, true = _lost_run(advrob, robot, lost=True)
    assert cmd is not None and cmd.position_fix_confirm
    z, _ = cmd.position_fix
    assert np.hypot(*(z[:2] - true[:2])) < 0.03
    assert abs(math.degrees(geo.wrap_angle(z[2] - true[2]))) < 1.5
    assert _lost_run(advrob, robot, lost=False)[0] is None  # confident, not lost: no fix


def test_ring_points_cover_the_plane_nearest_first():
    pts = _ring_points(2, 1.0)
    assert len(pts) == 1 + 6 + 12
    assert np.all(np.diff(np.hypot(*pts.T)) >= -1e-12)
    # Every point within 2 m lies within 0.75 m (the lost search's half-width) of one of them.
    g = np.mgrid[-2:2:0.05, -2:2:0.05].reshape(2, -1).T
    g = g[np.hypot(*g.T) <= 2.0]
    nearest = np.min(np.abs(g[:, None, :] - pts[None]).max(axis=2), axis=1)
    assert nearest.max() <= 0.75


def test_lost_searches_go_round_the_rings_every_other_window(advrob, robot):
    """With rings, every other lost search is centred on the estimate, the others on the ring
    points in turn, and the tries around the estimate stay ``lost_fix_tries``."""
    centres = _lost_centres(2, 1.0)
    assert len(centres) == 2 * 18 and np.all(centres[0::2] == 0.0)
    np.testing.assert_array_equal(centres[1::2], _ring_points(2, 1.0)[1:])
    np.testing.assert_array_equal(_lost_centres(0, 1.0), np.zeros((1, 2)))
    faces = advrob.faces_near(np.zeros(2), math.inf, np.zeros(3))
    for rings, tries in ((0, 3), (2, 6)):
        cfg = NavigationConfig(lost_fix_rings=rings, lost_fix_tries=3)
        nav = Navigator(
            [], robot, PostureConfig(), cfg, advrob.bounds, 0.05, sonar=SONAR, scene_faces=faces
        )
        nav._lost = True
        nav._lost_tries = tries - 1
        assert nav._lost_fixes()
        nav._lost_tries = tries
        assert not nav._lost_fixes()


def test_a_lost_estimate_beyond_the_search_is_found_around_it(advrob, robot):
    """A lost estimate 1.2 m and 15 deg off, beyond the 0.75 m of the search: with
    ``lost_fix_rings`` the windows are searched around it and, every other one, around the
    points about it in turn, and (searched within 35 deg) the first fix is the true pose,
    within 3 cm and 1.5 deg; searched around the estimate only, no window gives it. With the
    default's 3 rings and 50 deg a wrong fix comes first here (the wider search finds more
    poses that explain a window), then the true pose."""
    off = np.array([1.2, 0.0, math.radians(15.0)])
    found = {}
    for rings, deg in ((0, 35.0), (2, 35.0), (3, 50.0)):
        cfg = NavigationConfig(lost_fix_rings=rings, lost_fix_search_deg=deg)
        fixes = [
            (c.position_fix[0], t)
            for c, t in _creep(advrob, robot, off, True, 9 * 30 + 5, cfg=cfg)
            if c.position_fix is not None
        ]
        found[rings] = [
            np.hypot(*(z[:2] - t[:2])) < 0.03
            and abs(math.degrees(geo.wrap_angle(z[2] - t[2]))) < 1.5
            for z, t in fixes
        ]
    assert not any(found[0])
    assert found[2] and found[2][0]
    assert any(found[3])


def test_a_window_of_few_echoes_does_not_move_the_rings_on(advrob, robot):
    """With ``lost_fix_rings``, a lost fix's window of fewer than 40 echoes (the open room) is
    no try and leaves the next centre where it was; one that can tell moves it on."""
    faces = advrob.faces_near(np.zeros(2), math.inf, np.zeros(3))
    cfg = NavigationConfig(lost_fix_rings=2)
    nav = Navigator(
        [], robot, PostureConfig(), cfg, advrob.bounds, 0.05, sonar=SONAR, scene_faces=faces
    )
    goal = geo.compose(advrob.f0_pose, advrob.scene.goal("ghost_default").as_array())
    pose = geo.compose(goal, np.array([-0.6, 0.3, -0.4]))
    frames = np.repeat(pose[None], 30, axis=0)
    sonar = SonarModel(SONAR, advrob.sonar)
    mounts = np.ascontiguousarray(np.column_stack([robot.sonar_xy, robot.sonar_yaw]))
    ranges = np.repeat(sonar.exact_mounted(mounts, pose)[None], 30, axis=0)
    assert np.isfinite(ranges).sum() >= 40
    few = np.full_like(ranges, np.inf)
    few[:3, :] = ranges[:3, :]  # 3 readings' echoes
    assert 0 < np.isfinite(few).sum() < 40
    assert nav._lost_fix(pose, frames, few) is None
    assert (nav._lost_centre, nav._lost_tries) == (0, 0)
    # 25 cm off, standing still: the centre's search finds it, and the next is the centre.
    off = pose + np.array([0.25, 0.0, 0.0])
    assert nav._lost_fix(off, frames, ranges) is not None
    assert (nav._lost_centre, nav._lost_tries) == (0, 1)
    # 1.3 m off the other way along the partition: the centre's search does not reach it,
    # and the ring moves on.
    far = pose + np.array([0.0, -1.3, 0.0])
    nav._lost_fix(far, frames, ranges)
    assert nav._lost_centre == 1 and nav._lost_tries == 2


def test_an_uncertain_estimate_is_located_against_the_scene_wherever_it_has_faces(advrob, robot):
    """Away from any goal or door, an estimate 8 cm and 2 deg off whose position std (6 cm)
    exceeds ``scene_fix_sigma_m`` is located against the scene's faces around it (the plant
    and the partition) within 3 sigma, to be confirmed: the fix lies within 3 cm and 1.5 deg
    of the truth, with the scene fixes' std. None when the std is below the threshold, or
    with the scene fixes off."""
    cfg = NavigationConfig(scene_fix_sigma_m=0.04)
    off = np.array([0.06, -0.05, math.radians(2.0)])  # 8 cm, 2 deg

    def first_fix(sd, cfg):
        runs = _creep(advrob, robot, off, False, 120, sd, cfg)
        return next(((c, t) for c, t in runs if c.position_fix is not None), (None, None))

    cmd, true = first_fix((0.06, 2.0), cfg)
    assert cmd is not None and cmd.position_fix_confirm
    z, R = cmd.position_fix
    assert np.hypot(*(z[:2] - true[:2])) < 0.03
    assert abs(math.degrees(geo.wrap_angle(z[2] - true[2]))) < 1.5
    want = [cfg.scene_fix_std_m, cfg.scene_fix_std_m, math.radians(cfg.scene_fix_std_deg)]
    assert np.sqrt(np.diag(R)) == pytest.approx(want)
    assert first_fix((0.03, 2.0), cfg)[0] is None  # confident enough
    assert first_fix((0.06, 2.0), NavigationConfig(scene_fix_sigma_m=0.0))[0] is None


def test_the_scene_check_says_when_echoes_are_not_where_the_estimate_puts_them(advrob, robot):
    """A confident estimate 40 cm and 15 deg off is declared lost at the third check in a row
    (one every 10 readings once 30 are in: reading 50) by the echoes it cannot explain
    against the scene; the right estimate or one 3 cm / 1 deg off never in 150 readings.
    While the localiser says it is lost, the right estimate is declared found, the wrong
    one never."""

    def verdicts(offset, lost=False):
        runs = _creep(advrob, robot, offset, lost, 150)
        return [(k + 1, c.scene_check[0]) for k, (c, _) in enumerate(runs) if c.scene_check]

    assert verdicts(OFF)[:2] == [(50, "lost"), (80, "lost")]
    assert verdicts(np.zeros(3)) == []
    assert verdicts(np.array([0.03, -0.02, math.radians(1.0)])) == []
    assert verdicts(np.zeros(3), lost=True)[:1] == [(50, "found")]
    assert verdicts(OFF, lost=True) == []


def test_a_place_model_is_built_once_for_the_same_faces_in_reach(advrob, robot):
    """With a cache, the place model of the same faces in reach is the same object, the
    faces of another place get their own, and a cached model reads a window as a fresh one."""
    faces = advrob.faces_near(np.zeros(2), math.inf, np.zeros(3))
    mounts = np.ascontiguousarray(np.column_stack([robot.sonar_xy, robot.sonar_yaw]))
    goal = geo.compose(advrob.f0_pose, advrob.scene.goal("ghost_default").as_array())
    cache: dict = {}
    a = DoorModel.around(faces, goal[:2], 2.0, SONAR, mounts, cache)
    assert DoorModel.around(faces, goal[:2] + 0.001, 2.0, SONAR, mounts, cache) is a
    far = DoorModel.around(faces, goal[:2] + np.array([3.0, 0.0]), 2.0, SONAR, mounts, cache)
    assert far is not a and len(cache) == 2
    fresh = DoorModel.around(faces, goal[:2], 2.0, SONAR, mounts)
    assert fresh is not a
    sonar = SonarModel(SONAR, advrob.sonar)
    rel = np.column_stack([-np.arange(30)[::-1] * 0.01, np.zeros(30), np.zeros(30)])
    rng = np.random.default_rng(8)
    ranges = np.array([sonar.add_noise(sonar.exact_mounted(mounts, p), rng)
                       for p in geo.transform_poses(goal, rel)])  # fmt: skip
    assert a.explained(goal, rel, ranges) == fresh.explained(goal, rel, ranges)
    assert a.explained(goal, rel, ranges)[1] > 60
