"""Occupancy maps as ROS map_server / nav2 files, and the loader that reads them back.

Written after a run (``save_map``):

* ``map.pgm`` + ``map.yaml``: trinary, 254 free / 0 occupied / 205 unknown, with
  ``occupied_thresh: 0.65`` and ``free_thresh: 0.196`` in the YAML. (With nav2's saving default
  of 0.25, grey 205, i.e. occupancy 50/255 = 0.196, would reload as free: every unknown cell
  would come back free.)
* ``map_scale.png`` + ``map_scale.yaml``: ``mode: scale``, grey (100 - v)/100 with unknown cells
  transparent, for consumers that want the gradient;
* ``logodds.npy`` (float32, row 0 = smallest y), lossless; images cannot carry log-odds.

``load_map`` follows nav2's ``loadMapFromFile``: shade = mean of the colour channels (plus
1 - alpha in trinary mode), occ = 1 - shade unless ``negate``; then the mode's thresholds.
Image row 0 is the top of the map, so rows are flipped into OccupancyGrid order (row 0 at the
origin). Values: 100 occupied, 0 free, -1 unknown (0..100 in between in scale mode).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import yaml

from sim.scene import SceneError
from slam.files import atomic_write_bytes, atomic_write_npy, atomic_write_text

_KEYS = ("image", "mode", "resolution", "origin", "negate", "occupied_thresh", "free_thresh")


class MapFileError(SceneError):
    """A map file that cannot be read (one line naming the file and the problem)."""


@dataclass(frozen=True)
class MapData:
    """A loaded map: ``data[row, col]`` int8 with row 0 at ``origin`` (OccupancyGrid order)."""

    data: np.ndarray
    resolution: float
    origin: tuple[float, float, float]
    mode: str


def _yaml_text(image: str, mode: str, resolution: float, origin, occ: float, free: float) -> str:
    # nav2 map_saver's key order and 3-digit precision (resolution kept exact).
    return (
        f"image: {image}\n"
        f"mode: {mode}\n"
        f"resolution: {resolution!r}\n"
        f"origin: [{origin[0]:.3f}, {origin[1]:.3f}, 0.000]\n"
        "negate: 0\n"
        f"occupied_thresh: {occ:.3f}\n"
        f"free_thresh: {free:.3f}\n"
    )


def _encode(ext: str, img: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(ext, img)
    if not ok:  # pragma: no cover - opencv failure
        raise OSError(f"could not encode a {ext} image")
    return buf.tobytes()


def save_map(
    out_dir: str | Path,
    logodds: np.ndarray,
    resolution: float,
    origin: np.ndarray,
    occupied_thresh: float = 0.65,
    free_thresh: float = 0.196,
) -> None:
    """Write map.pgm/map.yaml (trinary), map_scale.png/map_scale.yaml and logodds.npy."""
    out = Path(out_dir)
    lo = np.asarray(logodds, dtype=np.float32)
    p = 1.0 - 1.0 / (1.0 + np.exp(lo.astype(np.float64)))
    observed = lo != 0.0
    # Trinary: the cell classes with our thresholds, written as 254 / 0 / 205.
    img = np.full(lo.shape, 205, dtype=np.uint8)
    img[p < free_thresh] = 254
    img[p > occupied_thresh] = 0
    atomic_write_bytes(out / "map.pgm", _encode(".pgm", img[::-1]))
    atomic_write_text(
        out / "map.yaml",
        _yaml_text("map.pgm", "trinary", resolution, origin, occupied_thresh, free_thresh),
    )
    # Scale: v = rint(100 p); grey (100 - v) / 100; unknown transparent.
    v = np.rint(100.0 * p)
    grey = np.rint((100.0 - v) / 100.0 * 255.0).astype(np.uint8)
    alpha = np.where(observed, 255, 0).astype(np.uint8)
    bgra = np.dstack([grey, grey, grey, alpha])[::-1]
    atomic_write_bytes(out / "map_scale.png", _encode(".png", bgra))
    atomic_write_text(
        out / "map_scale.yaml",
        _yaml_text("map_scale.png", "scale", resolution, origin, occupied_thresh, free_thresh),
    )
    atomic_write_npy(out / "logodds.npy", lo)


def _number(meta: dict, key: str, path: Path) -> float:
    v = meta.get(key)
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise MapFileError(f"{path}: {key}: expected a finite number, got {v!r}")
    return float(v)


def _imread_quietly(path: Path) -> np.ndarray | None:
    """cv2.imread without OpenCV's own log line on stderr for an unreadable file (the
    caller reports it in one line)."""
    from cv2.utils import logging as cv_log

    level = cv_log.getLogLevel()
    cv_log.setLogLevel(cv_log.LOG_LEVEL_SILENT)
    try:
        return cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    finally:
        cv_log.setLogLevel(level)


def load_map(yaml_path: str | Path) -> MapData:
    """Read a map_server YAML and its image following nav2's rules."""
    path = Path(yaml_path)
    try:
        meta = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as e:
        raise MapFileError(f"{path}: cannot read: {e.strerror or e}") from None
    except yaml.YAMLError as e:
        raise MapFileError(f"{path}: not valid YAML ({type(e).__name__})") from None
    if not isinstance(meta, dict):
        raise MapFileError(f"{path}: expected a mapping of map_server keys")
    unknown = sorted(set(meta) - set(_KEYS))
    if unknown:
        raise MapFileError(f"{path}: {unknown[0]}: unknown key")
    for key in ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh"):
        if key not in meta:
            raise MapFileError(f"{path}: {key}: missing")
    image = meta["image"]
    if not isinstance(image, str) or not image:
        raise MapFileError(f"{path}: image: expected a file name")
    mode = meta.get("mode", "trinary")
    if mode not in ("trinary", "scale", "raw"):
        raise MapFileError(f"{path}: mode: expected trinary, scale or raw, got {mode!r}")
    res = _number(meta, "resolution", path)
    if res <= 0:
        raise MapFileError(f"{path}: resolution: must be positive")
    origin = meta["origin"]
    if not isinstance(origin, list) or len(origin) != 3:
        raise MapFileError(f"{path}: origin: expected [x, y, yaw]")
    origin_t = tuple(_number({"origin": o}, "origin", path) for o in origin)
    negate = meta["negate"]
    if negate not in (0, 1, True, False):
        raise MapFileError(f"{path}: negate: expected 0 or 1")
    occ_th = _number(meta, "occupied_thresh", path)
    free_th = _number(meta, "free_thresh", path)
    img_path = Path(image) if image.startswith("/") else path.parent / image
    img = _imread_quietly(img_path)
    if img is None:
        raise MapFileError(f"{path}: image: cannot read {img_path}")
    if img.dtype != np.uint8:
        raise MapFileError(f"{path}: image: expected 8-bit pixels, got {img.dtype}")
    img = img.astype(np.float64)
    if img.ndim == 2:
        colour, alpha = img[..., None], None
    elif img.shape[2] in (2, 4):
        colour, alpha = img[..., :-1], img[..., -1]
    else:
        colour, alpha = img, None
    if mode == "trinary" and alpha is not None:
        # nav2 averages the opacity in as one more channel.
        shade = (colour.sum(axis=2) + alpha) / (colour.shape[2] + 1) / 255.0
    else:
        shade = colour.mean(axis=2) / 255.0
    occ = shade if negate else 1.0 - shade
    out = np.full(shade.shape, -1, dtype=np.int8)
    if mode == "raw":
        v = np.rint(shade * 255.0)
        keep = (v >= 0) & (v <= 100)
        out[keep] = v[keep].astype(np.int8)
    else:
        out[occ > occ_th] = 100
        out[occ < free_th] = 0
        if mode == "scale":
            mid = (occ >= free_th) & (occ <= occ_th)
            out[mid] = np.rint((occ[mid] - free_th) / (occ_th - free_th) * 100.0).astype(np.int8)
            if alpha is not None:
                out[alpha == 0] = -1
    return MapData(out[::-1].copy(), res, origin_t, mode)
