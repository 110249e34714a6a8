"""Sweep files: the runs of a Monte Carlo study, as a product of configuration variations.

    # sweep.yaml
    seeds: 5                  # runs per combination (seeds spawned from root_seed)
    root_seed: 0
    config: base.yaml         # optional; relative to this file; default: the built-in defaults
    set:                      # optional: applied to every run
      duration_s: 400
    grid:                     # every combination of these values, in this order
      sim.sonar.profile: [coppeliasim, p3dx]
      navigation.avoider: [dwa, braitenberg]

Keys are dotted paths into the run configuration (``python -m slam.run``'s ``config.yaml``).
Every combination starts from the full base configuration; setting a ``profile`` (the sonar's)
resets the values that profile supplies, unless the same combination sets them too. Each
combination is validated before anything runs; a bad key or value names the file and the
field.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sim.scene import read_yaml
from slam.config import ConfigError, RunConfig, apply_dotted, load_config, parse_config

_KEYS = {"seeds", "root_seed", "config", "set", "grid"}


@dataclass(frozen=True)
class Job:
    """One run of the sweep: its configuration, its combination and its folder name."""

    cfg: RunConfig
    combination: dict[str, Any]
    name: str


def sweep_seeds(n: int, root: int) -> list[int]:
    """``n`` run seeds spawned from ``root`` (each a 32-bit integer the run config records)."""
    return [int(c.generate_state(1)[0]) for c in np.random.SeedSequence(root).spawn(n)]


def label(value: Any) -> str:
    """A grid value as it appears in tables: ``k=v,k=v`` for mappings."""
    if isinstance(value, dict):
        return ",".join(f"{k}={label(v)}" for k, v in value.items())
    return str(value)


def load_sweep(path: Path, overrides: dict[str, Any] | None = None) -> list[Job]:
    """The runs of a sweep file, validated; ``overrides`` (scene, duration, pose source)
    apply to all."""
    spec = read_yaml(path, "sweep file")
    unknown = sorted(set(spec) - _KEYS)
    if unknown:
        raise ConfigError(
            f"{path}: {unknown[0]}: unknown key (expected {', '.join(sorted(_KEYS))})"
        )
    seeds = spec.get("seeds", 1)
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise ConfigError(f"{path}: seeds: expected a positive integer, got {seeds!r}")
    root = spec.get("root_seed", 0)
    if isinstance(root, bool) or not isinstance(root, int) or root < 0:
        raise ConfigError(f"{path}: root_seed: expected a non-negative integer, got {root!r}")
    base_path = spec.get("config")
    if base_path is not None and not isinstance(base_path, str):
        raise ConfigError(f"{path}: config: expected a file name")
    cfg_file = None if base_path is None else (path.parent / base_path)
    try:
        base = load_config(cfg_file, overrides).model_dump(mode="json")
    except ConfigError as e:
        raise ConfigError(f"{path}: config: {e}") from None
    fixed = spec.get("set") or {}
    grid = spec.get("grid") or {}
    for name, section in (("set", fixed), ("grid", grid)):
        if not isinstance(section, dict):
            raise ConfigError(f"{path}: {name}: expected a mapping of dotted keys")
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise ConfigError(f"{path}: grid.{key}: expected a non-empty list of values")
    keys = list(grid)
    combos = [dict(zip(keys, vals, strict=True)) for vals in itertools.product(*grid.values())]
    seed_list = sweep_seeds(seeds, root)
    jobs = []
    for c, combo in enumerate(combos):
        where = f"{path}: " + (", ".join(f"{k}={label(v)}" for k, v in combo.items()) or "set")
        data = apply_dotted(base, {**fixed, **combo}, str(path))
        cfg = parse_config(data, where)
        for i, seed in enumerate(seed_list):
            name = f"c{c:02d}_seed_{i:03d}" if keys else f"seed_{i:03d}"
            jobs.append(Job(cfg.model_copy(update={"seed": seed}), combo, name))
    return jobs


def seed_jobs(base: RunConfig, n: int, root: int) -> list[Job]:
    """A plain sweep: ``n`` seeds of ``base``."""
    return [
        Job(base.model_copy(update={"seed": s}), {}, f"seed_{i:03d}")
        for i, s in enumerate(sweep_seeds(n, root))
    ]
