"""The room frame F0 from two orthogonal walls that meet in a corner (the practical, 2.4).

F0's origin is the corner (the intersection of the two lines); its axes run along the two
walls, away from the corner, ordered so that the frame is right-handed. Seen from inside the
room both walls extend away from the corner, so the room lies in F0's positive quadrant. For
the advRob scene this gives x0 along the partition towards the west and y0 along the east wall
towards the south, as the handout defines it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim import geometry as geo
from slam.lines import Line


@dataclass(frozen=True)
class Corner:
    """F0 found in the base frame: ``pose`` of F0 in the base frame, the robot's pose in F0,
    its covariance (3 x 3), and the two lines (x-axis wall first)."""

    f0_in_base: np.ndarray
    robot_in_f0: np.ndarray
    cov: np.ndarray
    x_wall: Line
    y_wall: Line


def intersect(a: tuple[float, float], b: tuple[float, float]) -> np.ndarray:
    """Intersection of the lines (alpha, r) a and b."""
    A = np.array([[math.cos(a[0]), math.sin(a[0])], [math.cos(b[0]), math.sin(b[0])]])
    return np.linalg.solve(A, np.array([a[1], b[1]]))


def _frame(a: Line, b: Line) -> np.ndarray | None:
    """Pose in the base frame of the corner frame of walls a and b, or None if they do not
    form a right-handed corner with both walls extending away from it."""
    q = intersect((a.alpha, a.r), (b.alpha, b.r))
    axes = []
    for line in (a, b):
        ends = line.endpoints()
        far = ends[np.argmax(np.hypot(*(ends - q).T))]
        d = far - q
        axes.append(d / np.linalg.norm(d))
    x, y = axes
    if x[0] * y[1] - x[1] * y[0] < 0:
        return None
    return np.array([q[0], q[1], math.atan2(x[1], x[0])])


def _corner_pose(
    a: tuple[float, float],
    b: tuple[float, float],
    sign_x: np.ndarray,
) -> np.ndarray:
    """Robot pose in F0 from the two line parameters (used for the Jacobian)."""
    q = intersect(a, b)
    # The x axis lies along line a, on the side given by ``sign_x`` (a unit vector).
    t = np.array([-math.sin(a[0]), math.cos(a[0])])
    x = t if t @ sign_x > 0 else -t
    f0 = np.array([q[0], q[1], math.atan2(x[1], x[0])])
    return geo.inverse(f0)


def orthogonalise(a: Line, b: Line, keep: Line | None = None) -> tuple[Line, Line]:
    """Make two nearly orthogonal walls exactly orthogonal: the wall with the smaller angle
    variance (or ``keep``, if given) keeps its direction; the other is turned to 90 deg from
    it about its end next to the corner.

    The better-known direction usually belongs to the wall seen most recently: the other's
    points were registered over a longer stretch of odometry, which bends them, least so near
    the corner, where the robot saw them last.
    """
    if keep is None:
        keep = a if a.cov[0, 0] <= b.cov[0, 0] else b
    good, bad = (a, b) if keep is a else (b, a)
    turns = [good.alpha + math.pi / 2, good.alpha - math.pi / 2]
    alpha = min(turns, key=lambda t: abs(geo.wrap_angle(t - bad.alpha)))
    q = intersect((a.alpha, a.r), (b.alpha, b.r))
    ends = bad.endpoints()
    mid = ends[np.argmin(np.hypot(*(ends - q).T))]
    n = np.array([math.cos(alpha), math.sin(alpha)])
    r = float(mid @ n)
    if r < 0:
        alpha, r = alpha + math.pi, -r
    alpha = geo.wrap_angle(alpha)
    cov = np.diag([good.cov[0, 0], bad.cov[1, 1]])
    along = np.array([-math.sin(alpha), math.cos(alpha)])
    t = sorted(float(p @ along) for p in bad.endpoints())
    turned = Line(alpha, r, cov, bad.n_points, t[0], t[1])
    return (good, turned) if good is a else (turned, good)


def find_corner(
    lines: list[Line],
    angle_tol_deg: float = 5.0,
    meet_m: float = 0.3,
    recency: list[float] | None = None,
) -> Corner | None:
    """The best orthogonal pair of ``lines`` (base frame) that meets in a corner.

    A pair qualifies when the angle between the lines is within ``angle_tol_deg`` of 90 deg
    and each segment ends within ``meet_m`` of their intersection. Among qualifying pairs the
    one with the most supporting points wins. With ``recency`` (one number per line, larger =
    seen more recently), the more recent wall of the pair keeps its direction when the pair
    is made orthogonal; otherwise the one with the smaller angle variance does.
    """
    best: tuple[int, Corner] | None = None
    tol = math.radians(angle_tol_deg)
    for i, a in enumerate(lines):
        for jb, b in enumerate(lines[i + 1 :], start=i + 1):
            if abs(abs(geo.wrap_angle(a.alpha - b.alpha)) - math.pi / 2) > tol:
                continue
            q = intersect((a.alpha, a.r), (b.alpha, b.r))
            if any(np.min(np.hypot(*(line.endpoints() - q).T)) > meet_m for line in (a, b)):
                continue
            keep = None if recency is None else (a if recency[i] >= recency[jb] else b)
            corner = corner_of(a, b, keep)
            score = a.n_points + b.n_points
            if corner is not None and (best is None or score > best[0]):
                best = (score, corner)
    return None if best is None else best[1]


def corner_of(a: Line, b: Line, keep: Line | None = None) -> Corner | None:
    """The corner frame of two nearly orthogonal walls (``orthogonalise``d, ``keep`` keeping
    its direction), or None if they do not form a right-handed corner with both walls
    extending away from it in either order."""
    a, b = orthogonalise(a, b, keep)
    for x_wall, y_wall in ((a, b), (b, a)):
        f0 = _frame(x_wall, y_wall)
        if f0 is not None:
            return _make_corner(x_wall, y_wall, f0)
    return None


def _make_corner(x_wall: Line, y_wall: Line, f0: np.ndarray) -> Corner:
    sign_x = np.array([math.cos(f0[2]), math.sin(f0[2])])
    a = (x_wall.alpha, x_wall.r)
    b = (y_wall.alpha, y_wall.r)
    pose = _corner_pose(a, b, sign_x)
    # First-order covariance through a numerical Jacobian of the 4 line parameters.
    params = np.array([*a, *b])
    J = np.zeros((3, 4))
    eps = 1e-7
    for k in range(4):
        d = np.zeros(4)
        d[k] = eps
        p1 = _corner_pose(tuple(params[:2] + d[:2]), tuple(params[2:] + d[2:]), sign_x)
        p0 = _corner_pose(tuple(params[:2] - d[:2]), tuple(params[2:] - d[2:]), sign_x)
        diff = p1 - p0
        diff[2] = geo.wrap_angle(float(diff[2]))
        J[:, k] = diff / (2 * eps)
    C = np.zeros((4, 4))
    C[:2, :2], C[2:, 2:] = x_wall.cov, y_wall.cov
    return Corner(f0, pose, J @ C @ J.T, x_wall, y_wall)
