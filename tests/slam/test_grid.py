"""Occupancy grid: the sonar inverse model cell by cell, clamping, pose interpolation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim import geometry as geo
from slam.grid import GridConfig, OccupancyGrid, interpolate_poses, logit

RES = 0.05


def _one_sonar_grid(**cfg) -> OccupancyGrid:
    """A 4 x 4 m grid and a single sonar at the robot's reference point, looking along +x."""
    return OccupancyGrid(
        (0.0, 4.0, 0.0, 4.0),
        GridConfig(margin_m=0.0, **cfg),
        sonar_xy=np.zeros((1, 2)),
        sonar_yaw=np.zeros(1),
        cone_half_angle_rad=math.radians(15.0),
        range_max_m=1.0,
    )


def _value_at(g: OccupancyGrid, x: float, y: float) -> float:
    r, c = g.cell_of(np.array([x, y]))
    return float(g.logodds[r, c])


def test_a_single_reading_frees_the_cone_marks_the_arc_and_leaves_the_rest():
    g = _one_sonar_grid(thickness_m=0.1, p_free=0.4, p_hit=0.65, p_hit_edge=0.55)
    pose = np.array([1.0 + RES / 2, 2.0 + RES / 2, 0.0])  # on a cell centre
    g.update(pose, np.array([0.6]))
    l_free, l_hit, l_edge = logit(0.4), logit(0.65), logit(0.55)
    x0, y0 = pose[:2]
    # Free: on the axis before the echo, and inside the cone off the axis.
    assert _value_at(g, x0 + 0.3, y0) == pytest.approx(l_free)
    assert _value_at(g, x0 + 0.4, y0 + 0.4 * math.tan(math.radians(10))) == pytest.approx(l_free)
    # Occupied: the arc at 0.6 m, l_hit (1 - (phi/h)^2) at angle phi off the axis, never
    # below l_edge.
    h = math.radians(15)
    for deg in (0, 6, 10, 14):
        a = math.radians(deg)
        r, c = g.cell_of(np.array([x0 + 0.6 * math.cos(a), y0 + 0.6 * math.sin(a)]))
        xc, yc = g.cell_centres(r, c)
        phi = abs(math.atan2(yc - y0, xc - x0))
        expected = max(l_hit * (1 - (phi / h) ** 2), l_edge)
        assert g.logodds[r, c] == pytest.approx(expected, rel=1e-4)
    # Untouched: behind the obstacle, outside the cone, behind the sensor.
    assert _value_at(g, x0 + 0.8, y0) == 0.0
    assert _value_at(g, x0 + 0.4, y0 + 0.4 * math.tan(math.radians(25))) == 0.0
    assert _value_at(g, x0 - 0.3, y0) == 0.0
    # Every changed cell lies in the cone up to the far edge of the arc.
    rows, cols = np.nonzero(g.logodds)
    xs, ys = g.cell_centres(rows, cols)
    rho = np.hypot(xs - x0, ys - y0)
    phi = np.abs(np.arctan2(ys - y0, xs - x0))
    assert np.all(rho <= 0.6 + 0.05 + 1e-9)
    assert np.all(phi <= math.radians(15) + 1e-9)


def test_no_echo_changes_nothing_unless_clearing_is_asked_for():
    g = _one_sonar_grid()
    pose = np.array([1.0, 2.0, 0.3])
    g.update(pose, np.array([np.inf]))
    assert not g.observed().any()
    g = _one_sonar_grid(clear_on_inf=True, clear_range_m=0.5)
    g.update(pose, np.array([np.inf]))
    rows, cols = np.nonzero(g.logodds)
    xs, ys = g.cell_centres(rows, cols)
    assert len(rows) >= 20  # the sector h R^2 = 0.065 m^2 is 26 cells
    assert np.all(g.logodds[rows, cols] < 0)  # free only: nothing was hit
    assert np.all(np.hypot(xs - pose[0], ys - pose[1]) < 0.5)


def test_nan_readings_and_poses_are_ignored():
    g = _one_sonar_grid(clear_on_inf=True)
    g.update(np.array([1.0, 2.0, 0.0]), np.array([np.nan]))
    g.update(np.array([np.nan, 2.0, 0.0]), np.array([0.5]))
    assert not g.observed().any()


def test_log_odds_are_clamped():
    g = _one_sonar_grid(clamp_min=-2.0, clamp_max=3.5)
    pose = np.array([1.0 + RES / 2, 2.0 + RES / 2, 0.0])
    for _ in range(100):
        g.update(pose, np.array([0.6]))
    assert g.logodds.max() == pytest.approx(3.5)
    assert g.logodds.min() == pytest.approx(-2.0)
    assert _value_at(g, pose[0] + 0.6, pose[1]) == pytest.approx(3.5)


def test_the_cone_follows_the_robot_pose_and_the_sonar_mounting():
    g = OccupancyGrid(
        (0.0, 4.0, 0.0, 4.0),
        GridConfig(margin_m=0.0, thickness_m=0.1),
        sonar_xy=np.array([[0.2, 0.1]]),
        sonar_yaw=np.array([math.pi / 2]),  # looking left
        cone_half_angle_rad=math.radians(15.0),
        range_max_m=1.0,
    )
    pose = np.array([2.0, 2.0, math.pi / 2])  # facing +y: the sonar looks along -x
    g.update(pose, np.array([0.5]))
    sensor = geo.transform_points(pose, np.array([[0.2, 0.1]]))[0]
    assert _value_at(g, sensor[0] - 0.5, sensor[1]) > 0  # the hit, 0.5 m towards -x
    assert _value_at(g, sensor[0] - 0.25, sensor[1]) < 0
    assert _value_at(g, sensor[0] + 0.25, sensor[1]) == 0.0


def test_interpolation_adds_the_odometry_motion_since_the_keyframe():
    rng = np.random.default_rng(0)
    odom = np.cumsum(rng.normal(0, 0.05, (50, 3)), axis=0)
    correction = np.array([0.3, -0.2, 0.1])  # the keyframes moved by one rigid correction
    keys = np.array([5, 20, 35])
    key_poses = geo.transform_poses(correction, odom[keys])
    out = interpolate_poses(keys, key_poses, odom)
    assert np.all(np.isnan(out[:5]))
    np.testing.assert_allclose(out[5:], geo.transform_poses(correction, odom[5:]), atol=1e-12)


def _walls_grid() -> OccupancyGrid:
    """A 4 x 4 m grid whose cells along x = 3 m and y = 1 m are occupied, the rest free."""
    g = _one_sonar_grid()
    g.logodds[:] = -1.0
    r, c = g.cell_of(np.array([3.0 + RES / 2, 1.0 + RES / 2]))
    g.logodds[:, c] = 3.0
    g.logodds[r, :] = 3.0
    return g


def test_map_support_finds_the_position_and_leaves_it_open_along_a_single_wall():
    g = _walls_grid()
    near = g.near_occupied()
    wall = np.column_stack([np.full(20, 1.0), np.linspace(-0.5, 0.5, 20)])  # x = 3 ahead
    corner = np.vstack([wall, np.column_stack([np.linspace(-0.8, 0.8, 20), np.full(20, -1.0)])])
    true = np.array([2.0, 2.0, 0.0])
    assert g.support(true, corner, near)[0] == pytest.approx(1.0)
    # The heading is right, the position 20 cm off in x and 15 cm in y: the search finds it.
    off = np.array([1.8, 2.15, 0.0])
    score, xy, cov = g.support(off, corner, near, search_m=0.3)
    assert score == pytest.approx(1.0) and xy == pytest.approx(true[:2], abs=RES)
    assert np.sqrt(np.linalg.eigvalsh(cov)).max() < RES
    # One wall only (x = 3): x is found, y is left open (the spread runs along the wall).
    score, xy, cov = g.support(off, wall, near, search_m=0.3)
    assert score == pytest.approx(1.0) and xy[0] == pytest.approx(2.0, abs=RES)
    assert math.sqrt(cov[1, 1]) > 0.1 > math.sqrt(cov[0, 0])
    # A turned heading puts the returns in free space.
    assert g.support(np.array([2.0, 2.0, 0.35]), corner, near, search_m=0.3)[0] < 0.5


def _inverse_model_numpy(g: OccupancyGrid, pose, ranges):
    """The inverse model written as numpy array operations over each cone's box: the
    compiled kernel's reference."""
    echo = np.isfinite(ranges)
    use = echo | (g.cfg.clear_on_inf & ~np.isnan(ranges))
    z, hit = np.where(echo, ranges, g.clear_range)[use], echo[use]
    res, half_t = g.resolution, 0.5 * g.cfg.thickness_m
    c, s = math.cos(pose[2]), math.sin(pose[2])
    sxy = g.sonar_xy[use] @ np.array([[c, s], [-s, c]]) + pose[:2]
    yaw = g.sonar_yaw[use] + pose[2]
    u = np.column_stack([np.cos(yaw), np.sin(yaw)])
    start = g.cell_of(sxy + 0.5 * (z + half_t)[:, None] * u) - g._box // 2
    rows = start[:, 0, None] + np.arange(g._box)
    cols = start[:, 1, None] + np.arange(g._box)
    dx = (g.origin[0] + (cols + 0.5) * res - sxy[:, 0, None])[:, None, :]
    dy = (g.origin[1] + (rows + 0.5) * res - sxy[:, 1, None])[:, :, None]
    rho = np.sqrt(dx * dx + dy * dy)
    cos_phi = (dx * u[:, 0, None, None] + dy * u[:, 1, None, None]) / np.maximum(rho, 1e-9)
    zz, hits = z[:, None, None], hit[:, None, None]
    inside = (cos_phi >= g._cos_half) & (rho < zz + half_t)
    occ = inside & (rho >= zz - half_t) & hits
    sel = (inside & (rho < np.where(hits, zz - half_t, zz))) | occ
    sel &= (rows[:, :, None] >= 0) & (rows[:, :, None] < g.height)
    sel &= (cols[:, None, :] >= 0) & (cols[:, None, :] < g.width)
    flat = (rows[:, :, None] * g.width + cols[:, None, :])[sel]
    phi = np.arccos(np.clip(cos_phi[sel], -1.0, 1.0))
    w_hit = np.maximum(g.l_hit * (1.0 - (phi / g.half) ** 2), g.l_edge)
    return flat, np.where(occ[sel], w_hit, g.l_free).astype(np.float32)


def test_the_compiled_inverse_model_is_the_numpy_one_exactly(robot):
    # The P3-DX ring at random poses, partly off the grid, with echoes, no-echo readings
    # (cleared up to the range) and NaN; then the fused grids agree bit for bit.
    cfg = GridConfig(margin_m=0.0, clear_on_inf=True, p_hit=0.9)
    g = OccupancyGrid(
        (0.0, 3.0, 0.0, 2.0), cfg, robot.sonar_xy, robot.sonar_yaw, math.radians(15.0), 1.0
    )
    want = np.zeros_like(g.logodds)
    rng = np.random.default_rng(11)
    touched = 0
    still = np.array([1.5, 1.0, 0.3]), np.full(16, 0.6)  # read again and again: clamped
    for i in range(80):
        pose = np.array([rng.uniform(-0.5, 3.5), rng.uniform(-0.5, 2.5), rng.uniform(-4, 4)])
        ranges = rng.uniform(0.05, 1.0, 16)
        ranges[rng.random(16) < 0.3] = np.inf
        ranges[rng.random(16) < 0.05] = np.nan
        if i % 4 == 0:
            pose, ranges = still
        flat, value = g.inverse_model(pose, ranges)
        ref_flat, ref_value = _inverse_model_numpy(g, pose, ranges)
        assert np.array_equal(flat, ref_flat) and np.array_equal(value, ref_value)
        g.update(pose, ranges)
        w = want.reshape(-1)
        np.add.at(w, ref_flat, ref_value)
        w[ref_flat] = np.clip(w[ref_flat], cfg.clamp_min, cfg.clamp_max)
        touched += len(flat)
    assert np.array_equal(g.logodds, want)
    assert touched > 10_000 and (want == cfg.clamp_max).any() and (want == cfg.clamp_min).any()


def _attributed(g: OccupancyGrid, prior: np.ndarray, pose, ranges) -> None:
    """The second pass of ``rebuild`` for one reading, with a given prior."""
    cfg = g.cfg
    args = g._args(
        prior.reshape(-1).astype(float),
        cfg.attributed_free_gap_m,
        logit(cfg.attributed_p_hit),
        0.0,
        cfg.attributed_gamma,
        logit(cfg.attributed_p_free),
    )
    g._pass(np.atleast_2d(pose), np.atleast_2d(ranges), args)


def test_the_attributed_pass_gives_the_hit_to_the_arc_cells_the_prior_believes_in():
    g = _one_sonar_grid(attributed_gamma=4.0, attributed_free_gap_m=0.1)
    pose = np.array([1.0 + RES / 2, 2.0 + RES / 2, 0.0])
    x0, y0 = pose[:2]
    plain = _one_sonar_grid()
    plain.update(pose, np.array([0.6]))
    arc = plain.logodds > 0
    prior = np.full(g.logodds.shape, 0.5)
    wall = g.cell_of(np.array([x0 + 0.6 * math.cos(0.15), y0 + 0.6 * math.sin(0.15)]))
    assert arc[wall[0], wall[1]]
    prior[wall[0], wall[1]] = 0.8
    _attributed(g, prior, pose, [0.6])
    l_peak, l_free = logit(g.cfg.attributed_p_hit), logit(g.cfg.attributed_p_free)
    # The arc: l_peak where the prior is largest, scaled by (P / P_max)^gamma elsewhere.
    assert g.logodds[wall[0], wall[1]] == pytest.approx(l_peak, rel=1e-6)
    others = arc.copy()
    others[wall[0], wall[1]] = False
    np.testing.assert_allclose(g.logodds[others], l_peak * (0.5 / 0.8) ** 4, rtol=1e-6)
    # The free cone stops the gap short of the arc; nothing changes beyond the arc.
    assert _value_at(g, x0 + 0.3, y0) == pytest.approx(l_free)
    assert _value_at(g, x0 + 0.52, y0) == 0.0 and _value_at(g, x0 + 0.8, y0) == 0.0
    assert set(np.flatnonzero(g.logodds)) <= set(np.flatnonzero(plain.logodds))


def test_a_rebuilt_map_puts_a_post_where_the_arcs_agree():
    """Readings of a thin post from around it: one pass smears each echo over its 30 deg arc;
    the attributing pass keeps the hits where the arcs cross, at the post."""
    post, radius = np.array([2.0, 2.0]), 0.03
    poses, ranges = [], []
    for bearing in np.radians(np.arange(-70.0, 71.0, 5.0)):
        for aim in np.radians([-10.0, 0.0, 10.0]):
            for d in (0.6, 0.8):
                xy = post - d * np.array([math.cos(bearing), math.sin(bearing)])
                poses.append([*xy, bearing + aim])
                ranges.append([d - radius])
    poses, ranges = np.array(poses), np.array(ranges)
    spread, occupied = {}, {}
    for kind in ("plain", "attributed"):
        g = _one_sonar_grid(rebuild=kind)
        g.rebuild(poses, ranges)
        rows, cols = np.nonzero(g.logodds > 0)
        xs, ys = g.cell_centres(rows, cols)
        w = g.logodds[rows, cols]
        spread[kind] = float(np.sum(w * np.hypot(xs - post[0], ys - post[1])) / np.sum(w))
        occupied[kind] = set(np.flatnonzero(g.occupied()))
    # Measured: the positive log-odds 8.2 cm from the post on average in one pass, 6.2 cm in
    # two; 13 occupied cells, 9 of them kept; the four cells at the post occupied in both.
    assert spread["attributed"] < 0.8 * spread["plain"]
    assert occupied["attributed"] < occupied["plain"]
    at_post = {
        int(np.ravel_multi_index(tuple(g.cell_of(post + d)), g.logodds.shape))
        for d in np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]]) * 0.01
    }
    assert at_post <= occupied["attributed"]
    # Rebuilding replaces the grid's contents: the same readings again, the same map.
    g = _one_sonar_grid()
    g.rebuild(poses, ranges)
    once = g.logodds.copy()
    g.rebuild(poses, ranges)
    np.testing.assert_array_equal(g.logodds, once)


@pytest.mark.parametrize(
    "cfg",
    [{}, {"p_hit": 0.7, "p_hit_edge": 0.55}, {"clear_on_inf": True, "p_hit": 0.9}],
    ids=["default", "arc profile", "clearing"],
)
def test_a_plain_rebuild_is_the_online_grid_exactly(robot, cfg):
    # The compiled whole-run pass against the numpy inverse model fused reading by reading:
    # the P3-DX ring at random poses (some NaN, some off the grid), echoes, no-echo and NaN
    # readings, clamping.
    rng = np.random.default_rng(4)
    n = 300
    poses = np.column_stack(
        [rng.uniform(-0.5, 3.5, n), rng.uniform(-0.5, 2.5, n), rng.uniform(-4, 4, n)]
    )
    poses[::50] = np.nan
    poses[1::10] = [1.5, 1.0, 0.3]  # read again and again: clamped
    ranges = rng.uniform(0.05, 1.0, (n, 16))
    ranges[rng.random((n, 16)) < 0.3] = np.inf
    ranges[rng.random((n, 16)) < 0.05] = np.nan
    ranges[1::10] = 0.6

    def grid(**extra):
        c = GridConfig(margin_m=0.0, **cfg, **extra)
        return OccupancyGrid(
            (0.0, 3.0, 0.0, 2.0), c, robot.sonar_xy, robot.sonar_yaw, math.radians(15.0), 1.0
        )

    online = grid().integrate(poses, ranges)
    want = np.zeros_like(online.logodds)
    w = want.reshape(-1)
    for pose, z in zip(poses, ranges, strict=True):
        if np.all(np.isfinite(pose)):
            flat, value = _inverse_model_numpy(online, pose, z)
            np.add.at(w, flat, value)
            w[flat] = np.clip(w[flat], online.cfg.clamp_min, online.cfg.clamp_max)
    assert np.array_equal(online.logodds, want)
    rebuilt = grid(rebuild="plain").rebuild(poses, ranges)
    assert np.array_equal(rebuilt.logodds, online.logodds)
    assert (online.logodds == online.cfg.clamp_min).any()
    # The attributing rebuild touches only cells the plain one touched.
    attributed = grid().rebuild(poses, ranges)
    assert set(np.flatnonzero(attributed.logodds)) <= set(np.flatnonzero(online.logodds))
