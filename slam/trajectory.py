"""Trajectory files in the TUM format: ``t x y z qx qy qz qw`` per line, z = 0, yaw-only
quaternion (qz = sin(theta/2), qw = cos(theta/2)). Lines starting with ``#`` are comments, as
``evo`` expects."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from slam.files import atomic_write_text


def tum_lines(t: np.ndarray, poses: np.ndarray) -> list[str]:
    """TUM lines for times (N,) [s] and poses (N, 3) ``[x, y, theta]``."""
    half = 0.5 * poses[:, 2]
    qz, qw = np.sin(half), np.cos(half)
    return [
        f"{ti:.4f} {p[0]:.6f} {p[1]:.6f} 0 0 0 {z:.9f} {w:.9f}"
        for ti, p, z, w in zip(t, poses, qz, qw, strict=True)
    ]


def write_tum(path: str | Path, t: np.ndarray, poses: np.ndarray, frame: str = "F0") -> None:
    """Write a planar trajectory as a TUM file (atomically)."""
    t = np.asarray(t, dtype=float)
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    if len(t) != len(poses):
        raise ValueError(f"{len(t)} times for {len(poses)} poses")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(poses))):
        raise ValueError(f"{path}: refusing to write non-finite poses")
    header = f"# timestamp x y z qx qy qz qw  (frame {frame}, metres, planar)"
    atomic_write_text(path, "\n".join([header, *tum_lines(t, poses)]) + "\n")


def read_tum(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a TUM file into times (N,) and planar poses (N, 3); yaw from the quaternion."""
    rows = []
    for i, line in enumerate(Path(path).read_text(encoding="utf-8").splitlines(), start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.split()
        if len(parts) != 8:
            raise ValueError(f"{path}: line {i}: expected 8 numbers, got {len(parts)}")
        try:
            rows.append([float(v) for v in parts])
        except ValueError:
            raise ValueError(f"{path}: line {i}: not a number") from None
    if not rows:
        return np.zeros(0), np.zeros((0, 3))
    a = np.array(rows)
    yaw = 2.0 * np.arctan2(a[:, 6], a[:, 7])
    yaw = (yaw + math.pi) % (2 * math.pi) - math.pi
    return a[:, 0], np.column_stack([a[:, 1], a[:, 2], yaw])
