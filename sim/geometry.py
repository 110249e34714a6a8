"""Pure 2D geometry kernels: SE(2) helpers, polygons and segment queries.

Everything here is free of scene or robot knowledge so that it can be tested and reused on its
own. Angles are radians, wrapped to (-pi, pi]; poses are ``[x, y, theta]``; points are (N, 2).
"""

from __future__ import annotations

import math

import numpy as np

TWO_PI = 2.0 * math.pi


def wrap_angle(a):
    """Wrap an angle (scalar or array) to (-pi, pi]."""
    if isinstance(a, float | int):
        w = math.fmod(a + math.pi, TWO_PI)
        if w <= 0.0:
            w += TWO_PI
        return w - math.pi
    a = np.asarray(a, dtype=float)
    w = np.mod(a + np.pi, TWO_PI)
    w = np.where(w <= 0.0, w + TWO_PI, w)
    return w - np.pi


def rot2(theta: float) -> np.ndarray:
    """2 x 2 rotation matrix of angle ``theta``."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """SE(2) composition a ⊕ b: pose b, given in frame a, expressed in a's parent frame."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array(
        [a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], wrap_angle(float(a[2] + b[2]))]
    )


def inverse(a: np.ndarray) -> np.ndarray:
    """SE(2) inverse ⊖a."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([-c * a[0] - s * a[1], s * a[0] - c * a[1], wrap_angle(float(-a[2]))])


def between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Relative pose ⊖a ⊕ b (b expressed in frame a)."""
    return compose(inverse(a), b)


def transform_points(pose: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Map points (N, 2) given in frame ``pose`` into its parent frame."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    pts = np.asarray(pts, dtype=float)
    out = np.empty_like(pts)
    out[..., 0] = pose[0] + c * pts[..., 0] - s * pts[..., 1]
    out[..., 1] = pose[1] + s * pts[..., 0] + c * pts[..., 1]
    return out


def segments_near(a: np.ndarray, b: np.ndarray, centre: np.ndarray, radius: float) -> np.ndarray:
    """Which segments a-b (K, 2 each) come within ``radius`` of the point ``centre``."""
    d = b - a
    t = np.clip(((centre - a) * d).sum(axis=1) / np.maximum((d * d).sum(axis=1), 1e-12), 0, 1)
    return np.hypot(*(a + t[:, None] * d - centre).T) < radius


def transform_faces(pose: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Faces (K, 3, 2: ends a, b and a unit normal) given in the frame ``pose`` (its pose in
    the parent), expressed in the parent frame: the ends moved, the normal only turned."""
    faces = np.asarray(faces, dtype=float).reshape(-1, 3, 2)
    return np.stack(
        [
            transform_points(pose, faces[:, 0]),
            transform_points(pose, faces[:, 1]),
            faces[:, 2] @ rot2(float(pose[2])).T,
        ],
        axis=1,
    )


def transform_poses(pose: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Map poses (N, 3) given in frame ``pose`` into its parent frame."""
    poses = np.atleast_2d(np.asarray(poses, dtype=float))
    out = np.empty_like(poses)
    out[:, :2] = transform_points(pose, poses[:, :2])
    out[:, 2] = wrap_angle(poses[:, 2] + pose[2])
    return out


def compose_many(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a_i ⊕ b_i for poses (N, 3)."""
    a, b = np.atleast_2d(a), np.atleast_2d(b)
    c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
    return np.column_stack(
        [
            a[:, 0] + c * b[:, 0] - s * b[:, 1],
            a[:, 1] + s * b[:, 0] + c * b[:, 1],
            wrap_angle(a[:, 2] + b[:, 2]),
        ]
    )


def between_many(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise ⊖a_i ⊕ b_i for poses (N, 3): b_i expressed in frame a_i."""
    a, b = np.atleast_2d(a), np.atleast_2d(b)
    c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
    dx, dy = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
    return np.column_stack([c * dx + s * dy, -s * dx + c * dy, wrap_angle(b[:, 2] - a[:, 2])])


# --------------------------------------------------------------------------------------------
# Polygons
# --------------------------------------------------------------------------------------------


def rect_polygon(xmin: float, xmax: float, ymin: float, ymax: float) -> np.ndarray:
    """Axis-aligned rectangle as a counter-clockwise polygon (4, 2)."""
    return np.array([[xmin, ymin], [xmax, ymin], [xmax, ymax], [xmin, ymax]], dtype=float)


def oriented_rect_polygon(p0, p1, thickness: float) -> np.ndarray:
    """Rectangle of ``thickness`` centred on the segment p0-p1, counter-clockwise (4, 2)."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    d = p1 - p0
    n = np.array([-d[1], d[0]]) / np.linalg.norm(d) * (0.5 * thickness)
    return np.array([p0 - n, p1 - n, p1 + n, p0 + n])


def circle_polygon(center, radius: float, n_sides: int) -> np.ndarray:
    """Regular polygon with its vertices on the circle, counter-clockwise (n_sides, 2)."""
    a = np.linspace(0.0, TWO_PI, n_sides, endpoint=False)
    return np.column_stack([center[0] + radius * np.cos(a), center[1] + radius * np.sin(a)])


def signed_area(poly: np.ndarray) -> float:
    """Shoelace signed area; positive for counter-clockwise polygons."""
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _segments_cross(p1, p2, q1, q2) -> bool:
    """Proper or touching intersection of two closed segments."""

    def orient(a, b, c):
        v = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
        return 0 if abs(v) < 1e-14 else (1 if v > 0 else -1)

    def on_seg(a, b, c):
        return (
            min(a[0], b[0]) - 1e-14 <= c[0] <= max(a[0], b[0]) + 1e-14
            and min(a[1], b[1]) - 1e-14 <= c[1] <= max(a[1], b[1]) + 1e-14
        )

    o1, o2, o3, o4 = orient(p1, p2, q1), orient(p1, p2, q2), orient(q1, q2, p1), orient(q1, q2, p2)
    if o1 != o2 and o3 != o4:
        return True
    return (
        (o1 == 0 and on_seg(p1, p2, q1))
        or (o2 == 0 and on_seg(p1, p2, q2))
        or (o3 == 0 and on_seg(q1, q2, p1))
        or (o4 == 0 and on_seg(q1, q2, p2))
    )


def is_simple(poly: np.ndarray) -> bool:
    """True if no two non-adjacent edges of the closed polygon intersect."""
    n = len(poly)
    for i in range(n):
        a1, a2 = poly[i], poly[(i + 1) % n]
        for j in range(i + 1, n):
            if j == i or (j + 1) % n == i or j == (i + 1) % n:
                continue
            if _segments_cross(a1, a2, poly[j], poly[(j + 1) % n]):
                return False
    return True


def polygon_edges(poly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Edges (start, end) of a closed polygon, each (N, 2)."""
    return poly, np.roll(poly, -1, axis=0)


def points_in_polygon(pts: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd test of points (N, 2) against a simple polygon (boundary points: either)."""
    pts = np.atleast_2d(np.asarray(pts, dtype=float))
    a, b = polygon_edges(poly)
    px, py = pts[:, None, 0], pts[:, None, 1]
    ax, ay, bx, by = a[None, :, 0], a[None, :, 1], b[None, :, 0], b[None, :, 1]
    straddle = (ay > py) != (by > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = ax + (py - ay) * (bx - ax) / (by - ay)
    crossings = np.sum(straddle & (px < x_cross), axis=1)
    return (crossings % 2) == 1


def segment_intervals_inside(p0, p1, poly: np.ndarray) -> list[tuple[float, float]]:
    """Parameter intervals of the segment p0 + t (p1 - p0), t in [0, 1], inside a simple polygon.

    Exact for convex and concave polygons: split the segment at every crossing with the
    polygon's edges and test the middle of each piece.
    """
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    d = p1 - p0
    a, b = polygon_edges(poly)
    e = b - a
    den = d[0] * e[:, 1] - d[1] * e[:, 0]
    rel = a - p0
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (rel[:, 0] * e[:, 1] - rel[:, 1] * e[:, 0]) / den
        u = (rel[:, 0] * d[1] - rel[:, 1] * d[0]) / den
    hit = (np.abs(den) > 1e-15) & (u >= -1e-12) & (u <= 1 + 1e-12) & (t > 0.0) & (t < 1.0)
    cuts = np.unique(np.concatenate([[0.0, 1.0], t[hit]]))
    mids = 0.5 * (cuts[:-1] + cuts[1:])
    inside = points_in_polygon(p0 + mids[:, None] * d, poly)
    out: list[tuple[float, float]] = []
    for lo, hi, ins in zip(cuts[:-1], cuts[1:], inside, strict=True):
        if not ins or hi - lo < 1e-12:
            continue
        if out and abs(out[-1][1] - lo) < 1e-12:
            out[-1] = (out[-1][0], hi)
        else:
            out.append((float(lo), float(hi)))
    return out


def subtract_intervals(
    keep: list[tuple[float, float]], cut: tuple[float, float]
) -> list[tuple[float, float]]:
    """Remove interval ``cut`` from a list of disjoint intervals."""
    out = []
    c0, c1 = cut
    for k0, k1 in keep:
        if c1 <= k0 or c0 >= k1:
            out.append((k0, k1))
            continue
        if c0 > k0:
            out.append((k0, c0))
        if c1 < k1:
            out.append((c1, k1))
    return out


def segments_hit_box(
    a: np.ndarray, b: np.ndarray, half_x: tuple[float, float], half_y: float
) -> np.ndarray:
    """Which segments a-b (N, 2) touch the box [x_lo, x_hi] x [-half_y, half_y] (Liang-Barsky).

    ``half_x`` is ``(x_lo, x_hi)``; the box is given in the same frame as the segments.
    """
    x_lo, x_hi = half_x
    d = b - a
    t0 = np.zeros(len(a))
    t1 = np.ones(len(a))
    ok = np.ones(len(a), dtype=bool)
    for p, q in (
        (-d[:, 0], a[:, 0] - x_lo),
        (d[:, 0], x_hi - a[:, 0]),
        (-d[:, 1], a[:, 1] + half_y),
        (d[:, 1], half_y - a[:, 1]),
    ):
        par = np.abs(p) < 1e-15
        ok &= ~(par & (q < 0.0))
        with np.errstate(divide="ignore", invalid="ignore"):
            r = q / p
        t0 = np.where(~par & (p < 0.0), np.maximum(t0, r), t0)
        t1 = np.where(~par & (p > 0.0), np.minimum(t1, r), t1)
    return ok & (t0 <= t1)
