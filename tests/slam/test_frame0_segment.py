"""Segmentation of sonar-like points and F0 from a synthetic corner with a known pose."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from sim import geometry as geo
from slam.frame0 import find_corner
from slam.segment import SegmentConfig, _split, ransac, split_and_merge


def _wall_points(rng, a, b, n, sigma=0.005):
    t = np.sort(rng.uniform(0, 1, n))
    p = np.asarray(a) + t[:, None] * (np.asarray(b) - np.asarray(a))
    return p + sigma * rng.standard_normal(p.shape)


def _corner_scene(rng, robot_in_f0):
    """Points of the two F0 walls (the advRob NE corner: y0 = 0 for x0 >= 0 and x0 = 0 for
    y0 >= 0) expressed in the base frame of a robot at ``robot_in_f0``."""
    wall_x = _wall_points(rng, [0.0, 0.0], [2.5, 0.0], 60)
    wall_y = _wall_points(rng, [0.0, 0.0], [0.0, 2.0], 50)
    inv = geo.inverse(robot_in_f0)
    return geo.transform_points(inv, np.vstack([wall_x, wall_y]))


def test_ransac_finds_both_walls_and_the_corner_gives_f0():
    rng = np.random.default_rng(4)
    truth = np.array([1.2, 0.9, math.radians(-45.0)])
    pts = _corner_scene(rng, truth)
    cov = np.broadcast_to(np.eye(2) * 0.005**2, (len(pts), 2, 2))
    segs = ransac(pts, cov, SegmentConfig(), rng)
    assert len(segs) == 2
    corner = find_corner([s.line for s in segs])
    assert corner is not None
    err = corner.robot_in_f0 - truth
    err[2] = geo.wrap_angle(float(err[2]))
    assert np.abs(err[:2]).max() < 0.01 and abs(err[2]) < math.radians(0.5)
    # The x0 wall is the longer one along +x0 here: x axis along the first wall found
    # with a right-handed frame. In F0 the robot's covariance is small and positive.
    assert np.all(np.linalg.eigvalsh(corner.cov) > 0)
    assert math.sqrt(corner.cov[0, 0]) < 0.01


def test_no_corner_from_parallel_walls():
    rng = np.random.default_rng(5)
    pts = np.vstack(
        [_wall_points(rng, [0, 1], [3, 1], 40), _wall_points(rng, [0, -1], [3, -1], 40)]
    )
    segs = ransac(pts, None, SegmentConfig(), rng)
    assert len(segs) == 2
    assert find_corner([s.line for s in segs]) is None


def test_split_and_merge_on_an_ordered_polyline():
    rng = np.random.default_rng(6)
    # An L seen in order: along one wall, then the other.
    pts = np.vstack([_wall_points(rng, [2, -1], [2, 1], 40), _wall_points(rng, [2, 1], [0, 1], 40)])
    segs = split_and_merge(pts, None, SegmentConfig())
    assert len(segs) == 2
    alphas = sorted(round(math.degrees(s.line.alpha)) for s in segs)
    assert alphas == [0, 90]
    rs = sorted(s.line.r for s in segs)
    assert rs == pytest.approx([1.0, 2.0], abs=0.01)


def _split_reference(pts, split_m, max_gap_m):
    """The split step written plainly: recurse on the farther half first, as a stack would."""
    pieces = []

    def split(lo, hi):
        if hi - lo < 2:
            return
        run = pts[lo:hi]
        d = run[-1] - run[0]
        norm = math.hypot(*d)
        if norm < 1e-9:
            dist = np.hypot(*(run - run[0]).T)
        else:
            dist = np.abs((run[:, 0] - run[0, 0]) * -d[1] + (run[:, 1] - run[0, 1]) * d[0]) / norm
        k = int(np.argmax(dist))
        gaps = np.hypot(*np.diff(run, axis=0).T)
        if dist[k] > split_m and 0 < k < hi - lo - 1:
            split(lo + k, hi)
            split(lo, lo + k + 1)
        elif len(gaps) and gaps.max() > max_gap_m:
            cut = lo + int(np.argmax(gaps)) + 1
            split(cut, hi)
            split(lo, cut)
        else:
            pieces.append((lo, hi))

    split(0, len(pts))
    return pieces


@pytest.mark.parametrize("seed", range(6))
def test_the_compiled_split_is_the_plain_recursion(seed):
    # Random polylines with corners, gaps and repeated points: the same pieces, in order.
    rng = np.random.default_rng(seed)
    corners = np.cumsum(rng.uniform(-1.0, 1.0, (rng.integers(2, 7), 2)), axis=0)
    pts = np.vstack(
        [np.linspace(a, b, rng.integers(1, 40)) for a, b in itertools.pairwise(corners)]
    )
    pts = pts + rng.normal(0.0, 0.01, pts.shape)
    pts[rng.integers(0, len(pts), 3)] = pts[0]  # a chord of length zero, sometimes
    got = _split(np.ascontiguousarray(pts), 0.05, 0.3)
    want = _split_reference(pts, 0.05, 0.3)
    assert [tuple(p) for p in got.tolist()] == want
    assert len(want) >= 2


def test_short_or_sparse_segments_are_dropped():
    rng = np.random.default_rng(7)
    pts = _wall_points(rng, [0, 1], [0.2, 1], 30)  # 20 cm long
    assert ransac(pts, None, SegmentConfig(min_length_m=0.4), rng) == []
