"""Adding walls to the line map: the wall's covariance and the side it faces."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from sim import geometry as geo
from slam.lines import Line
from slam.localizer import (
    Localizer,
    LocalizerConfig,
    LocalizerOutput,
    scene_line_map,
    snap_wall,
    wall_in_f0,
)
from slam.scan import ScanConfig


@given(
    x=st.floats(-5, 5),
    y=st.floats(-5, 5),
    th=st.floats(-3.1, 3.1),
    a=st.floats(-3.1, 3.1),
    r=st.floats(0.2, 1.0),
)
def test_wall_covariance_matches_monte_carlo(x, y, th, a, r):
    pose = np.array([x, y, th])
    P = np.diag([0.03**2, 0.02**2, math.radians(1.5) ** 2])
    R = np.diag([math.radians(1.0) ** 2, 0.01**2])
    line = Line(a, r, R, 40)
    wall = wall_in_f0(line, pose, P)
    # (alpha, r) is discontinuous for lines through the F0 origin: keep r clear of 0.
    assume(wall.r > 5 * math.sqrt(wall.cov[1, 1]))
    # The robot is on the side the wall faces.
    rp = wall.r - (x * math.cos(wall.alpha) + y * math.sin(wall.alpha))
    assert wall.facing * rp > 0 and abs(abs(rp) - r) < 1e-9
    rng = np.random.default_rng(1)
    n = 4000
    poses = pose + rng.multivariate_normal(np.zeros(3), P, n)
    obs = np.array([a, r]) + rng.multivariate_normal(np.zeros(2), R, n)
    samples = []
    for p, z in zip(poses, obs, strict=True):
        w = wall_in_f0(Line(z[0], z[1], R, 40), p, P)
        samples.append([math.remainder(w.alpha - wall.alpha, 2 * math.pi), w.r - wall.r])
    mc = np.cov(np.array(samples).T)
    assert np.allclose(np.sqrt(np.diag(mc)), np.sqrt(np.diag(wall.cov)), rtol=0.1, atol=1e-4)


def test_snapping_keeps_the_foot_and_fixes_the_angle():
    wall = wall_in_f0(
        Line(math.radians(2.0), 1.0, np.diag([1e-4, 1e-4]), 40),
        np.array([0.0, 0.0, 0.0]),
        np.diag([1e-4, 1e-4, 1e-4]),
    )
    snapped = snap_wall(wall, 0.0)
    assert snapped.alpha == 0.0 and snapped.facing == wall.facing
    assert abs(snapped.r - math.cos(math.radians(2.0))) < 1e-12
    assert snapped.cov[0, 0] == 0.0 and snapped.cov[1, 1] > 0


def test_scene_line_map_faces_the_rooms(advrob):
    walls = scene_line_map(advrob, 1.0)
    start = advrob.world_to_f0(advrob.start_pose)
    seen = [m for m in walls if m.seen_from(start)]
    # The F0 walls themselves (y0 = 0 and x0 = 0, to the scene's few mm) are faces of the
    # scene, seen from the start in the main room.
    assert any(abs(math.sin(m.alpha)) > 0.999 and m.r < 0.01 for m in seen)
    assert any(abs(math.cos(m.alpha)) > 0.999 and m.r < 0.01 for m in seen)
    # The partition's office faces (y0 = -0.15) are not seen from the main room.
    office = [m for m in walls if abs(math.sin(m.alpha)) > 0.999 and abs(m.r - 0.15) < 0.008]
    assert office and not any(m.seen_from(start) for m in office)


def test_a_line_carries_the_drift_its_points_share(robot):
    # Points taken before a turn are all rotated by the odometry's heading error since: the
    # fit, which treats them as independent, cannot see it, so the line's alpha variance gets
    # the heading drift and its r variance the position drift along the normal.
    loc = Localizer(robot, LocalizerConfig())
    line = Line(0.3, 0.8, np.diag([1e-6, 1e-6]), 40)
    d_pos = np.diag([4e-4, 1e-4])
    out = loc._inflate(line, 1.0, (d_pos, 3e-4))
    floor_a = math.radians(loc.cfg.line_sigma_alpha_floor_deg) ** 2
    floor_r = loc.cfg.line_sigma_r_floor_m**2
    n = np.array([math.cos(0.3), math.sin(0.3)])
    assert out.cov[0, 0] == pytest.approx(1e-6 + 3e-4 + floor_a)
    assert out.cov[1, 1] == pytest.approx(1e-6 + n @ d_pos @ n + floor_r)
    fresh = loc._inflate(line, 1.0, (np.zeros((2, 2)), 0.0))
    assert fresh.cov[0, 0] == pytest.approx(1e-6 + floor_a)


def _lost_localizer(robot, occupied: bool) -> Localizer:
    """Tracking at (2.2, 2.1, 20 deg) while the robot is at (2, 2, 0), lost, with a grid that
    has walls at x = 3 m and y = 1 m (or, ``occupied`` False, that saw only free space)."""
    from slam.grid import GridConfig, OccupancyGrid

    cfg = LocalizerConfig(divergence_fresh_readings=80, relocalise_heading=True)
    loc = Localizer(robot, cfg, start_f0=np.array([2.2, 2.1, math.radians(20.0)]))
    grid = OccupancyGrid(
        (0.0, 4.0, 0.0, 4.0),
        GridConfig(margin_m=0.0),
        robot.sonar_xy,
        robot.sonar_yaw,
        math.radians(15.0),
        1.0,
    )
    grid.logodds[:] = -1.0
    if occupied:
        r, c = grid.cell_of(np.array([3.025, 1.025]))
        grid.logodds[:, c] = grid.logodds[r, :] = 3.0
    loc.grid, loc.lost = grid, True
    loc._old_near.extend([grid.near_occupied()] * 2)
    return loc


def test_a_lost_filter_takes_the_heading_its_lines_and_the_map_agree_on(robot):
    loc = _lost_localizer(robot, occupied=True)
    # The two walls seen from the true pose, in the base frame: both 20 deg off the axes in
    # the estimate's frame.
    lines = [
        Line(0.0, 1.0, np.diag([1e-4, 1e-4]), 80, -0.5, 0.5),
        Line(-math.pi / 2, 1.0, np.diag([1e-4, 1e-4]), 80, -0.8, 0.8),
    ]
    pts = np.vstack(
        [
            np.column_stack([np.full(20, 1.0), np.linspace(-0.5, 0.5, 20)]),
            np.column_stack([np.linspace(-0.8, 0.8, 20), np.full(20, -1.0)]),
        ]
    )
    for k in range(loc.cfg.relocalise_heading_extractions):
        out = LocalizerOutput(np.zeros(3), True, None, None)
        loc._relocalise_heading(lines, pts, out)
        assert (loc.heading_relocalisations == 1) == (
            k == loc.cfg.relocalise_heading_extractions - 1
        )
    assert [e[0] for e in out.events] == ["relocalised"]
    assert loc.ekf.pose[:2] == pytest.approx([2.0, 2.0], abs=0.05)
    assert math.degrees(loc.ekf.pose[2]) == pytest.approx(0.0, abs=0.5)
    # The turn was taken from the lines: the heading variance is theirs, the position's the
    # match's (a corner pins both coordinates).
    assert math.sqrt(loc.ekf.cov[2, 2]) == pytest.approx(0.01)
    assert np.sqrt(np.linalg.eigvalsh(loc.ekf.cov[:2, :2])).max() < 0.1


def test_a_turn_the_map_does_not_support_is_refused(robot):
    loc = _lost_localizer(robot, occupied=False)
    lines = [Line(0.0, 1.0, np.diag([1e-4, 1e-4]), 80, -0.5, 0.5)]
    pts = np.column_stack([np.full(20, 1.0), np.linspace(-0.5, 0.5, 20)])
    before = loc.ekf.pose.copy()
    for _ in range(loc.cfg.relocalise_heading_extractions):
        out = LocalizerOutput(np.zeros(3), True, None, None)
        loc._relocalise_heading(lines, pts, out)
    assert [e[0] for e in out.events] == ["relocalise_refused"]
    assert loc.heading_relocalisations == 0 and loc.ekf.pose == pytest.approx(before)


def test_a_door_approach_pose_fix_is_fused_or_relocalises_the_whole_pose(robot):
    start = np.array([4.3, 1.2, -math.pi / 2])
    loc = Localizer(robot, LocalizerConfig(), start_f0=start)
    R = np.diag([0.05**2, 0.025**2, math.radians(1.5) ** 2])
    near = start + np.array([0.02, -0.01, math.radians(1.0)])
    kind, text = loc.position_fix(near, R)
    assert kind == "fused" and text.startswith("door approach fix at (4.320, 1.190, -89.0 deg)")
    far = start + np.array([0.6, 0.0, math.radians(12.0)])  # beyond the 3-dof gate
    kind, text = loc.position_fix(far, R)
    assert kind == "relocalised" and text.endswith("failed the gate (60 cm off): re-localised")
    np.testing.assert_allclose(loc.ekf.pose, far)
    np.testing.assert_allclose(loc.ekf.cov, R)


def test_walls_beyond_the_sonars_reach_are_not_fused(small_room, robot):
    # Along the west wall of the small room, then away from it: the buffer keeps the wall's
    # returns for 3 m of travel, so its line is still extracted 2-3 m behind the robot, out
    # of the sonars' reach (1 m from a ring 0.21 m from the base point).
    from sim.simulator import Simulator
    from slam.config import RunConfig

    w2f = geo.inverse(small_room.f0_pose)
    start = np.array([0.45, 0.5, math.pi / 2])
    north, turn = np.array([3.0, 3.0]), np.array([2.0, -2.0])
    fused = {}
    for margin in (None, 0.6):
        sim = Simulator(small_room, robot, RunConfig().sim, np.random.default_rng(0), start)
        frame = sim.reset()
        # update_min_new_points would refuse the line of old returns too: off (the default)
        # to see the gate alone.
        cfg = LocalizerConfig(
            update_reach_margin_m=margin,
            line_map="scene",
            update_min_new_points=0,
            scan=ScanConfig(track_length_m=None, track_turn_rad=None),  # 3 m, as the search's
        )
        loc = Localizer(robot, cfg, geo.compose(w2f, start), scene_line_map(small_room, 1.0), 1.0)
        fused[margin] = []
        for cmd in [north] * 172 + [turn] * 27 + [north] * 172:
            out = loc.step(frame.wheel_angles, frame.sonar_ranges)
            fused[margin] += [line.r for line, _ in out.fused or []]
            frame = sim.step(cmd)
        assert sim.collisions == 0 and frame.true_pose[0] > 2.5  # it drove east, away
    assert max(fused[None]) > 2.5  # the remembered wall, fused without the gate
    assert fused[0.6] and max(fused[0.6]) <= 1.0 + 0.6


def test_a_place_fix_relocalises_only_when_a_second_one_agrees(robot):
    """A place fix (``confirm``) that fails the gate is refused and kept; one that agrees
    with it (carried over by the odometry since) re-localises; one that disagrees, or comes
    too late, is refused and kept in its place."""
    start = np.array([4.3, 1.2, -math.pi / 2])
    cfg = LocalizerConfig()
    loc = Localizer(robot, cfg, start_f0=start)
    R = np.diag([0.08**2, 0.08**2, math.radians(4.0) ** 2])
    far = start + np.array([0.6, 0.0, math.radians(12.0)])  # beyond the 3-dof gate
    kind, text = loc.position_fix(far, R, confirm=True)
    assert kind == "refused" and text.startswith("place fix at (4.900, 1.200, -78.0 deg)")
    assert loc.ekf.pose == pytest.approx(start)
    other = far + np.array([0.0, 0.4, 0.0])  # 40 cm from the first: no confirmation
    assert loc.position_fix(other, R, confirm=True)[0] == "refused"
    kind, _ = loc.position_fix(other + np.array([0.01, -0.01, 0.0]), R, confirm=True)
    assert kind == "relocalised"
    np.testing.assert_allclose(loc.ekf.pose, other + np.array([0.01, -0.01, 0.0]))
    # Too old to confirm: the robot stands still, the same fix comes back after the window.
    loc = Localizer(robot, cfg, start_f0=start)
    assert loc.position_fix(far, R, confirm=True)[0] == "refused"
    still = np.zeros(2)
    for _ in range(cfg.fix_confirm_readings + 1):
        loc.step(still, np.full(robot.n_sonars, np.inf))
    assert loc.position_fix(far, R, confirm=True)[0] == "refused"
    # A fix within the gate is fused either way.
    assert (
        loc.position_fix(loc.ekf.pose + np.array([0.02, 0.0, 0.0]), R, confirm=True)[0] == "fused"
    )


def _turn(loc, deg):
    """Turn the localiser's dead reckoning in place by ``deg`` (as the robot would); the turn
    [rad]."""
    rad = math.radians(deg)
    loc.odometry.pose = geo.compose(loc.odometry.pose, np.array([0.0, 0.0, rad]))
    return rad


def test_a_lost_filter_takes_a_place_fix_only_when_a_second_one_agrees(robot):
    """While lost, a place fix is not gated (a wrong one inside the gate would be fused): the
    first is kept, a second from another standpoint (the same one's would agree whatever its
    error) that agrees within 5 cm re-localises and ends the loss; a door approach fix (no
    ``confirm``) is gated as ever."""
    start = np.array([4.3, 1.2, -math.pi / 2])
    loc = Localizer(robot, LocalizerConfig(), start_f0=start)
    R = np.diag([0.08**2, 0.08**2, math.radians(4.0) ** 2])
    near = start + np.array([0.05, 0.0, math.radians(2.0)])  # inside the gate
    loc.lost = True
    kind, text = loc.position_fix(near, R, confirm=True)
    assert kind == "refused" and "while lost" in text
    assert loc.ekf.pose == pytest.approx(start) and loc.lost
    kind, text = loc.position_fix(near, R, confirm=True)  # the robot has not moved
    assert kind == "refused" and text.endswith("where the last one was") and loc.lost
    # Turned by 6 deg (its fixes turn with it), 8 cm off the first: enough for a place fix
    # of a filter that is not lost, not here.
    near = near + np.array([0.08, 0.0, _turn(loc, 6.0)])
    assert loc.position_fix(near, R, confirm=True)[0] == "refused"
    near = near + np.array([0.01, 0.0, _turn(loc, 6.0)])
    kind, _ = loc.position_fix(near, R, confirm=True)
    assert kind == "relocalised" and not loc.lost
    np.testing.assert_allclose(loc.ekf.pose, near)
    loc.lost = True
    assert loc.position_fix(loc.ekf.pose + np.array([0.02, 0.0, 0.0]), R)[0] == "fused"


def test_a_lost_filter_can_take_its_kept_fix_meanwhile(robot):
    """With ``lost_fix_adopt`` the kept fix of a filter the scene check declared lost becomes
    its estimate at once (the next fix is then searched around it) and the loss goes on,
    whatever the scene check says, until a second one confirms it, with which it is fused;
    without, or lost by its lines alone, the estimate stays where it was."""
    start = np.array([4.3, 1.2, -math.pi / 2])
    R = np.diag([0.08**2, 0.08**2, math.radians(4.0) ** 2])
    fix = start + np.array([0.4, -0.3, math.radians(20.0)])
    for adopt in (False, True):
        loc = Localizer(robot, LocalizerConfig(lost_fix_adopt=adopt), start_f0=start)
        loc.declare_lost()
        kind, text = loc.position_fix(fix, R, confirm=True)
        assert kind == "refused" and loc.lost
        assert ("taken, to be confirmed" in text) == adopt
        np.testing.assert_allclose(loc.ekf.pose, fix if adopt else start)
        if adopt:
            np.testing.assert_allclose(loc.ekf.cov, R)
        # The scene check's "found" ends the loss, but not while a taken fix waits: a wrong
        # one may explain every echo for a while.
        assert loc.declare_found() != adopt and loc.lost == adopt
    # A fix from a window of few echoes is kept, not taken.
    few = Localizer(robot, LocalizerConfig(lost_fix_adopt=True), start_f0=start)
    few.declare_lost()
    n = few.cfg.lost_fix_adopt_min_echoes
    assert "kept to be confirmed" in few.position_fix(fix, R, confirm=True, echoes=n - 1)[1]
    np.testing.assert_allclose(few.ekf.pose, start)
    enough = Localizer(robot, LocalizerConfig(lost_fix_adopt=True), start_f0=start)
    enough.declare_lost()
    assert "taken" in enough.position_fix(fix, R, confirm=True, echoes=n)[1]
    np.testing.assert_allclose(enough.ekf.pose, fix)
    # Lost by its lines alone (the divergence test), the estimate keeps its own pose.
    lines = Localizer(robot, LocalizerConfig(lost_fix_adopt=True), start_f0=start)
    lines.lost = True
    assert "kept to be confirmed" in lines.position_fix(fix, R, confirm=True)[1]
    np.testing.assert_allclose(lines.ekf.pose, start)
    still = np.zeros(2)
    for _ in range(loc.cfg.lost_confirm_readings + 1):
        loc.step(still, np.full(robot.n_sonars, np.inf))
    assert loc.declare_found() and not loc.lost  # it waited too long: found again
    loc.declare_lost()
    assert "taken" in loc.position_fix(fix, R, confirm=True)[1]  # the old one too old
    # Driven 8 cm straight on, the estimate (the kept fix, carried by the odometry) and the
    # next fix, 2 cm beside that, agree: the two are fused, half-way, and the loss ends.
    angles = np.zeros(2)
    for _ in range(8):
        angles += 0.01 / robot.wheel_radius_m
        loc.step(angles.copy(), np.full(robot.n_sonars, np.inf))
    carried = loc.ekf.pose.copy()
    assert np.hypot(*(carried[:2] - fix[:2])) == pytest.approx(0.08, abs=0.005)
    again = carried + np.array([0.02, 0.0, 0.0])
    kind, text = loc.position_fix(again, R, confirm=True)
    assert kind == "relocalised" and "fused" in text and not loc.lost
    np.testing.assert_allclose(loc.ekf.pose, carried + np.array([0.01, 0.0, 0.0]), atol=2e-3)
    assert loc.ekf.cov[0, 0] < 0.6 * R[0, 0]


def test_a_lost_filters_fixes_confirm_each_other_over_lost_confirm_readings(robot):
    """While lost, the kept fix confirms a later one up to ``lost_confirm_readings`` readings
    apart (a lost robot's fixes come sparse), beyond ``fix_confirm_readings``; after that it
    gives way to the next, which is kept."""
    start = np.array([4.3, 1.2, -math.pi / 2])
    cfg = LocalizerConfig()
    assert cfg.lost_confirm_readings > 2 * cfg.fix_confirm_readings
    R = np.diag([0.08**2, 0.08**2, math.radians(4.0) ** 2])
    still = np.zeros(2)
    for wait, want in ((cfg.lost_confirm_readings - 10, "relocalised"),
                       (cfg.lost_confirm_readings + 10, "refused")):  # fmt: skip
        loc = Localizer(robot, cfg, start_f0=start)
        loc.lost = True
        fix = start + np.array([0.3, 0.2, math.radians(5.0)])
        assert loc.position_fix(fix, R, confirm=True)[0] == "refused"  # kept
        for _ in range(wait):
            loc.step(still, np.full(robot.n_sonars, np.inf))
        fix = fix + np.array([0.01, 0.0, _turn(loc, 6.0)])
        assert loc.position_fix(fix, R, confirm=True)[0] == want
        assert loc.lost == (want == "refused")


def test_a_loss_declared_by_the_scene_check_ends_only_with_a_fix(small_room, robot):
    """Lines that fit the map end a loss the innovations declared; one the navigator's scene
    check declared (the echoes are not where the scene puts them) stays until a fix
    re-localises (or the check finds the estimate again): a kidnapped estimate's lines can
    fit some wall."""
    from sim.simulator import Simulator
    from slam.config import RunConfig

    w2f = geo.inverse(small_room.f0_pose)
    start = np.array([0.45, 0.5, math.pi / 2])
    lost_after = {}
    for declared in (False, True):
        sim = Simulator(small_room, robot, RunConfig().sim, np.random.default_rng(0), start)
        frame = sim.reset()
        cfg = LocalizerConfig(line_map="scene")
        loc = Localizer(robot, cfg, geo.compose(w2f, start), scene_line_map(small_room, 1.0), 1.0)
        fitted = 0
        for k in range(200):
            if k == 40 and declared:
                loc.declare_lost()
            elif k == 40:
                loc.lost = True  # as the divergence test sets it
            out = loc.step(frame.wheel_angles, frame.sonar_ranges)
            fitted += k > 40 and bool(out.fused)
            frame = sim.step(np.array([3.0, 3.0]))
        assert fitted > 0  # the west wall's lines fitted the map
        lost_after[declared] = loc.lost
    assert lost_after == {False: False, True: True} and loc.lost_alarms == 1
    R = np.diag([0.08**2, 0.08**2, math.radians(4.0) ** 2])
    pose = loc.ekf.pose.copy()
    assert loc.position_fix(pose, R, confirm=True)[0] == "refused"  # kept to be confirmed
    pose[2] += _turn(loc, 6.0)
    assert loc.position_fix(pose, R, confirm=True)[0] == "relocalised" and not loc.lost


def test_standing_still_the_same_walls_are_not_fused_again(robot, small_room):
    """Tour seed 36: standing 8 s at a goal, the buffer's walls came back every extraction
    with the same odometry drift, and fusing them each time shrank the heading sigma from
    0.9 to 0.5 deg with the estimate 4 deg off. Once the robot stands, its lines are taken no
    more (``update_min_move_m``); rule off, they are, and the sigma shrinks."""
    from sim.simulator import Simulator
    from slam.config import RunConfig

    w2f = geo.inverse(small_room.f0_pose)
    start = np.array([0.45, 0.5, math.pi / 2])
    sd = {}
    for move in (0.01, 0.0):
        sim = Simulator(small_room, robot, RunConfig().sim, np.random.default_rng(0), start)
        frame = sim.reset()
        cfg = LocalizerConfig(update_min_move_m=move, update_min_turn_deg=0.5 if move else 0.0)
        loc = Localizer(robot, cfg, geo.compose(w2f, start))
        fused_standing = 0
        for k, cmd in enumerate([np.array([3.0, 3.0])] * 100 + [np.zeros(2)] * 200):
            out = loc.step(frame.wheel_angles, frame.sonar_ranges)
            if k == 110:
                before = math.degrees(math.sqrt(out.cov_f0[2, 2]))
            if k > 110:
                fused_standing += len(out.fused) + len(out.headings)
            frame = sim.step(cmd)
        after = math.degrees(math.sqrt(loc.ekf.cov[2, 2]))
        sd[move] = (fused_standing, before, after)
    n, before, after = sd[0.01]
    assert n == 0 and after == pytest.approx(before, rel=1e-6)
    n_off, before_off, after_off = sd[0.0]
    assert n_off > 0 and after_off < 0.9 * before_off


def test_the_axis_heading_limit_holds_only_while_tracking(robot, small_room):
    """Axis headings more than ``axis_heading_max_deg`` (3 deg) off their axis are refused
    while the filter tracks (a furniture face a few degrees off the axes) but not while it
    is lost, when the heading itself may be far off: the localiser lifts the limit."""
    from sim.simulator import Simulator
    from slam.config import RunConfig

    w2f = geo.inverse(small_room.f0_pose)
    start = np.array([0.45, 0.5, math.pi / 2])
    sim = Simulator(small_room, robot, RunConfig().sim, np.random.default_rng(0), start)
    frame = sim.reset()
    loc = Localizer(robot, LocalizerConfig(), geo.compose(w2f, start))
    assert loc.ekf.heading_max_rad == pytest.approx(math.radians(3.0))
    limits = []
    update_heading = loc.ekf.update_heading

    def spy(lines, max_rad=None):
        limits.append((loc.lost, max_rad))
        return update_heading(lines, max_rad)

    loc.ekf.update_heading = spy
    for k in range(120):
        if k == 60:
            loc.declare_lost()
        loc.step(frame.wheel_angles, frame.sonar_ranges)
        frame = sim.step(np.array([3.0, 3.0]))
    assert {False, True} <= {lost for lost, _ in limits}
    assert all(m == (math.inf if lost else None) for lost, m in limits)


def test_a_line_of_old_returns_only_is_not_fused_again(robot, small_room):
    """Up the small room's west wall towards the north one, then standing with the sonars
    that see the west wall silent: the buffer keeps that wall's returns, so every extraction
    gives its line back from the same returns while the north wall brings new ones. Its
    information is in the filter already; with ``update_min_new_points`` 1 it is not fused
    again, with 0 it is, every extraction, and the variance across it shrinks on nothing new
    (tour seed 34 with the drive's own odometry noise: one grown wall's line of the same 104
    returns fused three times, the heading 5.7 deg off with a sigma of 0.5 deg). The west wall
    stays out of the filter's state (``wall_states`` off): in it, each repeated look would shrink
    the wall's variance with the pose's, and the pose's alone says less."""
    from sim.simulator import Simulator
    from slam.config import RunConfig

    w2f = geo.inverse(small_room.f0_pose)
    start = np.array([0.45, 0.5, math.pi / 2])
    left = np.sin(robot.sonar_yaw) > math.sin(math.radians(45))  # towards the west wall
    result = {}
    for need in (1, 0):
        sim = Simulator(small_room, robot, RunConfig().sim, np.random.default_rng(0), start)
        frame = sim.reset()
        cfg = LocalizerConfig(update_min_new_points=need, wall_states=False)
        loc = Localizer(robot, cfg, geo.compose(w2f, start))
        west, echoes = [], 0
        for k in range(290):
            ranges = frame.sonar_ranges.copy()
            if k >= 190:
                ranges[left] = np.inf
            out = loc.step(frame.wheel_angles, ranges)
            if k == 190:
                before = loc.ekf.cov[1, 1]  # F0's y is the world's -x: across the west wall
            if k > 190:
                west += [ln.r for ln, _ in out.fused or [] if abs(ln.r - 0.45) < 0.1]
                echoes += int(np.isfinite(ranges).sum())
            frame = sim.step(np.array([3.0, 3.0]) if k < 190 else np.zeros(2))
        assert sim.collisions == 0
        assert echoes > 200  # the north wall's, new at every reading
        result[need] = (len(west), before, loc.ekf.cov[1, 1])
    west, before, after = result[1]
    assert west == 0 and after >= before
    west, before, after = result[0]
    assert west >= 5 and after < 0.9 * before
