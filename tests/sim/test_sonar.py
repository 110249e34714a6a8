"""The cone sonar: the closed form for an infinite wall, hidden faces, profiles and noise."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim import geometry as geo
from sim.compiled import SegmentGrid, Segments, compile_scene
from sim.scene import parse_scene
from sim.sonar import SONAR_PROFILES, SonarConfig, SonarModel


def _wall_model(cfg: SonarConfig | None = None) -> SonarModel:
    # The line y = 0 from x = -100 to 100, i.e. an infinite wall for a 1 m cone.
    seg = Segments(
        np.array([[-100.0, 0.0]]),
        np.array([[100.0, 0.0]]),
        np.array([[0.0, -1.0]]),
        np.zeros(1, dtype=int),
    )
    return SonarModel(cfg or SonarConfig(), seg)


def closed_form(d_perp: float, phi: float, cfg: SonarConfig) -> float:
    """The facts file's closed form for an infinite wall (phi: beam vs wall normal)."""
    half = math.radians(cfg.cone_half_angle_deg)
    inc = math.radians(cfg.incidence_max_deg)
    if phi <= half:
        r = d_perp
    elif phi <= half + inc:
        r = d_perp / math.cos(phi - half)
    else:
        return math.inf
    return r if cfg.range_min_m <= r <= cfg.range_max_m else math.inf


@pytest.mark.parametrize("d_perp", [0.03, 0.051, 0.2, 0.5, 0.8, 0.97, 1.0, 1.2])
def test_infinite_wall_matches_closed_form(d_perp):
    cfg = SonarConfig()
    model = _wall_model(cfg)
    phis = np.radians(np.linspace(-89.5, 89.5, 719))
    # The sensor sits at (0.3, -d) below the wall; the beam points at the wall turned by phi.
    yaws = math.pi / 2 + phis
    xy = np.tile([0.3, -d_perp], (len(phis), 1))
    got = model.exact(xy, yaws)
    want = np.array([closed_form(d_perp, abs(p), cfg) for p in phis])
    assert np.array_equal(np.isinf(got), np.isinf(want))
    finite = np.isfinite(want)
    assert np.max(np.abs(got[finite] - want[finite]), initial=0.0) < 1e-9


def test_closed_form_boundaries():
    cfg = SonarConfig()
    model = _wall_model(cfg)
    d = 0.5
    for phi_deg, want in [
        (15.0, d),
        (60.0 - 1e-7, d / math.cos(math.radians(45 - 1e-7))),
        (60.0 + 1e-6, math.inf),
        (90.0, math.inf),
        (180.0, math.inf),
    ]:
        r = model.exact(np.array([[0.0, -d]]), np.array([math.pi / 2 + math.radians(phi_deg)]))
        assert r[0] == pytest.approx(want, abs=1e-9) if math.isfinite(want) else math.isinf(r[0])


def test_both_faces_are_seen():
    model = _wall_model()
    above = model.exact(np.array([[0.0, 0.4]]), np.array([-math.pi / 2]))
    below = model.exact(np.array([[0.0, -0.4]]), np.array([math.pi / 2]))
    assert above[0] == pytest.approx(0.4, abs=1e-12)
    assert below[0] == pytest.approx(0.4, abs=1e-12)


def test_p3dx_profile_reaches_five_metres():
    cfg = SonarConfig(profile="p3dx", sigma_range_m=0.0, sigma_range_frac=0.0, dropout_prob=0.0)
    assert cfg.range_max_m == 5.0
    r = _wall_model(cfg).exact(np.array([[0.0, -3.0]]), np.array([math.pi / 2]))
    assert r[0] == pytest.approx(3.0, abs=1e-12)


def test_profile_fills_unset_fields_only():
    cfg = SonarConfig(profile="p3dx", sigma_range_m=0.05)
    assert cfg.sigma_range_m == 0.05
    assert cfg.sigma_range_frac == SONAR_PROFILES["p3dx"]["sigma_range_frac"]
    with pytest.raises(ValueError):
        SonarConfig(range_min_m=2.0)  # larger than the coppeliasim range of 1 m


def test_hidden_faces_of_abutting_walls_give_no_echo(scene_dict, robot):
    # Two wall pieces meet at x = 5; their shared faces are buried. A sensor looking along the
    # wall at a grazing angle must see nothing (a face buried in the wall would answer).
    walls = [
        {"name": "a", "rect": [0.0, 5.0, 5.0, 5.15]},
        {"name": "b", "rect": [5.0, 9.0, 5.0, 5.15]},
    ]
    scene = compile_scene(parse_scene(scene_dict(walls=walls)), robot)
    xs = np.concatenate([scene.sonar.a[:, 0], scene.sonar.b[:, 0]])
    vertical = np.abs(scene.sonar.n[:, 0]) > 0.5
    assert not np.any(np.isclose(scene.sonar.a[vertical, 0], 5.0))  # x = 5 faces are gone
    assert xs.min() == pytest.approx(0.0) and xs.max() == pytest.approx(9.0)
    model = SonarModel(SonarConfig(), scene.sonar)
    r = model.exact(np.array([[4.6, 4.7]]), np.array([math.radians(20.0)]))  # 70 deg incidence
    assert math.isinf(r[0])


def test_box_corner_reading(scene_dict, robot):
    # A 1 x 1 box at [5, 6] x [5, 6], a sensor at (4.6, 4.5) aimed at the corner (5, 5): the
    # ray meets the south face at 38.7 deg (seen) and the west face at 51.3 deg (not seen), so
    # the reading is the corner, on the south face.
    obstacles = [{"name": "box", "shape": "rect", "rect": [5.0, 6.0, 5.0, 6.0]}]
    scene = compile_scene(parse_scene(scene_dict(walls=[], obstacles=obstacles)), robot)
    model = SonarModel(SonarConfig(), scene.sonar)
    r = model.exact(np.array([[4.6, 4.5]]), np.array([math.atan2(0.5, 0.4)]))
    assert r[0] == pytest.approx(math.hypot(0.4, 0.5), abs=1e-9)
    # Aimed 10 deg further left, the corner leaves the cone's axis but stays inside it.
    r2 = model.exact(np.array([[4.6, 4.5]]), np.array([math.atan2(0.5, 0.4) + 0.17]))
    assert r2[0] == pytest.approx(math.hypot(0.4, 0.5), abs=1e-9)


def test_noise_statistics_match_the_configured_sigmas(rng):
    cfg = SonarConfig(profile="p3dx", sigma_range_m=0.01, sigma_range_frac=0.01, dropout_prob=0.02)
    model = _wall_model(cfg)
    exact = np.full(200_000, 2.0)
    noisy = model.add_noise(exact, rng)
    kept = noisy[np.isfinite(noisy)]
    assert np.mean(np.isinf(noisy)) == pytest.approx(0.02, abs=0.002)
    assert np.std(kept - 2.0) == pytest.approx(0.01 + 0.01 * 2.0, rel=0.02)
    assert abs(np.mean(kept - 2.0)) < 3 * 0.03 / math.sqrt(len(kept)) * 3


def test_no_echo_stays_no_echo(rng):
    cfg = SonarConfig(sigma_range_m=0.01)
    out = _wall_model(cfg).add_noise(np.array([np.inf, 0.5]), rng)
    assert math.isinf(out[0]) and math.isfinite(out[1])


def _sampled_reading(s, yaw, a, b, cfg: SonarConfig, n: int = 20001) -> float:
    """The reading by brute force: sample every segment densely and keep the closest sample
    inside the cone, within range and within the incidence limit; closer than the minimum
    range, it is no echo."""
    half = math.radians(cfg.cone_half_angle_deg)
    cos_inc = math.cos(math.radians(cfg.incidence_max_deg))
    t = np.linspace(0.0, 1.0, n)[None, :, None]
    p = a[:, None, :] + t * (b - a)[:, None, :]  # (K, n, 2)
    v = p - s
    dist = np.hypot(v[..., 0], v[..., 1])
    bearing = np.arctan2(v[..., 1], v[..., 0]) - yaw
    in_cone = np.abs(np.angle(np.exp(1j * bearing))) <= half
    d = b - a
    normal = np.column_stack([-d[:, 1], d[:, 0]]) / np.hypot(d[:, 0], d[:, 1])[:, None]
    cos_ray = np.abs(np.einsum("knj,kj->kn", v, normal)) / np.maximum(dist, 1e-12)
    ok = in_cone & (cos_ray >= cos_inc) & (dist <= cfg.range_max_m)
    r = float(dist[ok].min()) if ok.any() else math.inf
    return r if r >= cfg.range_min_m else math.inf


def test_random_segments_match_a_brute_force_sampling():
    # The compiled kernel against the definition, on random clutter: the kernel's reading is
    # never farther than the closest qualifying sample, and a finite reading is backed by a
    # sample within the sampling step (a reading the samples miss sits on a cone or incidence
    # boundary, where a sliver of the segment qualifies).
    cfg = SonarConfig()
    rng = np.random.default_rng(7)
    checked = finite = 0
    for _ in range(60):
        k = int(rng.integers(1, 8))
        a = rng.uniform(-1.2, 1.2, (k, 2))
        b = a + rng.uniform(-0.8, 0.8, (k, 2))
        d = b - a
        n = np.column_stack([d[:, 1], -d[:, 0]]) / np.hypot(d[:, 0], d[:, 1])[:, None]
        model = SonarModel(cfg, Segments(a, b, n, np.arange(k)))
        yaws = rng.uniform(-math.pi, math.pi, 8)
        got = model.exact(np.zeros((8, 2)), yaws)
        for yaw, r in zip(yaws, got, strict=True):
            want = _sampled_reading(np.zeros(2), yaw, a, b, cfg)
            step = float(np.hypot(d[:, 0], d[:, 1]).max()) / 20000
            assert r <= want + step
            if math.isfinite(r) and math.isfinite(want):
                assert want - r <= 0.01
                finite += want - r <= step + 1e-9
            checked += 1
    assert checked == 480 and finite > 100


def test_mounted_sensors_read_as_the_same_sensors_in_the_world(advrob, robot):
    # The ring given on the robot at a pose reads what the same sensors placed in the world
    # read, with and without the broad phase.
    cfg = SonarConfig()
    reach = cfg.range_max_m + robot.sensing_radius_m
    plain = SonarModel(cfg, advrob.sonar)
    gridded = SonarModel(cfg, advrob.sonar, SegmentGrid.build(advrob.sonar, advrob.bounds, reach))
    rng = np.random.default_rng(3)
    seen = 0
    for _ in range(40):
        x0, x1, y0, y1 = advrob.bounds
        pose = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1), rng.uniform(-3.0, 3.0)])
        c, s = math.cos(pose[2]), math.sin(pose[2])
        world_xy = pose[:2] + robot.sonar_xy @ np.array([[c, s], [-s, c]])
        world = plain.exact(world_xy, pose[2] + robot.sonar_yaw)
        for model in (plain, gridded):
            mounted = model.exact(robot.sonar_xy, robot.sonar_yaw, body_pose=pose)
            assert np.array_equal(np.isinf(world), np.isinf(mounted))
            assert np.allclose(world[np.isfinite(world)], mounted[np.isfinite(mounted)], atol=1e-12)
        seen += int(np.isfinite(world).sum())
    assert seen > 40


def test_many_poses_read_as_each_pose_alone(advrob, robot):
    # exact_many (every segment, no broad phase) equals exact_mounted pose by pose.
    model = SonarModel(SonarConfig(), advrob.sonar)
    rng = np.random.default_rng(4)
    x0, x1, y0, y1 = advrob.bounds
    poses = np.column_stack(
        [rng.uniform(x0, x1, 60), rng.uniform(y0, y1, 60), rng.uniform(-3.0, 3.0, 60)]
    )
    mounts = np.ascontiguousarray(np.column_stack([robot.sonar_xy, robot.sonar_yaw]))
    many = model.exact_many(mounts, poses)
    one = np.array([model.exact_mounted(mounts, p) for p in poses])
    assert many.shape == (60, robot.n_sonars)
    assert np.array_equal(many, one)
    assert np.isfinite(many).sum() > 40


def _costs_by_definition(model, mounts, cands, rel, ranges, sigma=0.02, cap=4.0):
    """The window costs written out with numpy: the capped squared errors over every segment
    of the model, an echo where the model has none (and the reverse) costing the cap."""
    want = []
    for c in cands:
        pred = model.exact_many(mounts, geo.transform_poses(c, rel))
        fp, fm = np.isfinite(pred), np.isfinite(ranges)
        with np.errstate(invalid="ignore"):
            err = np.minimum(((pred - ranges) / sigma) ** 2, cap)
        want.append(np.where(fp & fm, err, np.where(fp != fm, cap, 0.0)).sum())
    return np.array(want)


def test_match_costs_score_a_window_as_its_definition(advrob, robot):
    # The compiled window score equals the capped squared errors written out with numpy,
    # echoes where the model has none (and the reverse) costing the cap.
    model = SonarModel(SonarConfig(), advrob.sonar)
    mounts = np.ascontiguousarray(np.column_stack([robot.sonar_xy, robot.sonar_yaw]))
    rng = np.random.default_rng(5)
    last = np.array([-4.0, -1.0, 1.2])
    rel = np.column_stack([-np.arange(12)[::-1] * 0.02, np.zeros(12), np.zeros(12)])
    ranges = model.add_noise(model.exact_many(mounts, geo.transform_poses(last, rel)), rng)
    ranges[3, 2], ranges[5, 7] = 0.4, np.inf  # an echo the model lacks, one it has
    cands = last + rng.normal(0.0, [0.1, 0.1, 0.1], (25, 3))
    got = model.match_costs(mounts, cands, rel, ranges, 0.02, 4.0)
    assert np.allclose(got, _costs_by_definition(model, mounts, cands, rel, ranges), rtol=1e-12)
    assert got.min() > 0 and np.ptp(got) > 10


def test_match_costs_of_a_wide_search_read_every_segment_in_reach(advrob, robot):
    # The kernel reads each reading against the segments within the ring's reach of its pose
    # only: over a window curving across 1.2 m and candidates up to 0.75 m and 35 deg off
    # (the lost fixes' search), among the main room's furniture, the costs are those of the
    # definition over every segment of the scene.
    model = SonarModel(SonarConfig(), advrob.sonar)
    mounts = np.ascontiguousarray(np.column_stack([robot.sonar_xy, robot.sonar_yaw]))
    rng = np.random.default_rng(7)
    last = np.array([-4.0, -1.0, 1.2])
    s = np.linspace(-1.2, 0.0, 30)
    rel = np.column_stack([s, 0.3 * s**2, 0.5 * s])  # a left turn into the last pose
    truth = model.exact_many(mounts, geo.transform_poses(last, rel))
    ranges = model.add_noise(truth, rng)
    cands = last + rng.uniform(-1.0, 1.0, (300, 3)) * [0.75, 0.75, math.radians(35.0)]
    got = model.match_costs(mounts, cands, rel, ranges, 0.02, 4.0)
    assert np.allclose(got, _costs_by_definition(model, mounts, cands, rel, ranges), rtol=1e-12)
    assert np.isfinite(truth).sum() > 30 and np.ptp(got) > 100


def test_match_costs_with_a_bound_keep_the_minimum_and_its_near_rivals_exact(advrob, robot):
    # Cut short, a cost within bound x the minimum is the full one; every other is inf (the
    # search's decisions cannot change), whatever order the candidates come in. A window in
    # front of the left door, 2 cm of noise, candidates 2 cm and 1 deg around the truth.
    model = SonarModel(SonarConfig(), advrob.sonar)
    mounts = np.ascontiguousarray(np.column_stack([robot.sonar_xy, robot.sonar_yaw]))
    rng = np.random.default_rng(6)
    last = np.array([-10.555, -0.6, math.pi / 2])
    rel = np.column_stack([-np.arange(12)[::-1] * 0.02, np.zeros(12), np.zeros(12)])
    ranges = model.exact_many(mounts, geo.transform_poses(last, rel))
    ranges = ranges + rng.normal(0.0, 0.02, ranges.shape)
    cands = last + rng.normal(0.0, [0.02, 0.02, 0.02], (400, 3))
    full = model.match_costs(mounts, cands, rel, ranges, 0.02, 4.0)
    cut = model.match_costs(mounts, cands, rel, ranges, 0.02, 4.0, bound=1.3)
    near = full <= 1.3 * full.min()
    assert 10 < near.sum() < 100
    np.testing.assert_array_equal(cut[near], full[near])
    assert np.all(np.isinf(cut[~near]))
    flip = model.match_costs(mounts, cands[::-1], rel, ranges, 0.02, 4.0, bound=1.3)
    np.testing.assert_array_equal(flip, cut[::-1])
    for likely in (last, cands[0], last + np.array([1.0, -1.0, 0.5])):  # near the minimum or not
        scale = np.array([0.05, 0.05, 0.03])
        got = model.match_costs(mounts, cands, rel, ranges, 0.02, 4.0, 1.3, (likely, scale))
        np.testing.assert_array_equal(got, cut)
    with pytest.raises(ValueError, match="below 1"):
        model.match_costs(mounts, cands, rel, ranges, 0.02, 4.0, bound=0.9)
