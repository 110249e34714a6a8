"""Sweep files: the product of the grid, profiles, seeds, and one-line errors."""

from __future__ import annotations

import pytest

from slam.config import ConfigError
from slam.sweep import load_sweep, sweep_seeds


def _write(tmp_path, text: str):
    p = tmp_path / "sweep.yaml"
    p.write_text(text)
    return p


def test_the_grid_is_a_product_and_every_run_has_its_seed(tmp_path):
    path = _write(
        tmp_path,
        "seeds: 3\nroot_seed: 4\nset: {scene: small_room, duration_s: 30}\n"
        "grid:\n  navigation.avoider: [dwa, braitenberg]\n"
        "  controller.gains.k_rho: [2.0, 3.0, 4.0]\n",
    )
    jobs = load_sweep(path)
    assert len(jobs) == 2 * 3 * 3
    assert [j.cfg.seed for j in jobs[:3]] == sweep_seeds(3, 4)
    assert {
        (j.combination["navigation.avoider"], j.combination["controller.gains.k_rho"]) for j in jobs
    } == {(a, k) for a in ("dwa", "braitenberg") for k in (2.0, 3.0, 4.0)}
    for j in jobs:
        assert j.cfg.scene == "small_room" and j.cfg.duration_s == 30
        assert j.cfg.navigation.avoider == j.combination["navigation.avoider"]
        assert j.cfg.controller.gains.k_rho == j.combination["controller.gains.k_rho"]
        assert j.cfg.controller.gains.k_alpha == 8.0  # the rest stays the base's
    assert len({j.name for j in jobs}) == len(jobs)


def test_a_sonar_profile_brings_its_own_values_unless_set(tmp_path):
    path = _write(
        tmp_path,
        "grid:\n  sim.sonar.profile: [coppeliasim, p3dx]\n",
    )
    cop, p3 = load_sweep(path)
    assert cop.cfg.sim.sonar.range_max_m == 1.0 and p3.cfg.sim.sonar.range_max_m == 5.0
    assert p3.cfg.sim.sonar.dropout_prob == 0.02
    assert cop.cfg.sim.drive.slip_sigma_m_per_sqrt_m == 0.005  # the rest of the base stays
    path = _write(
        tmp_path, "set: {sim.sonar.sigma_range_m: 0.03}\ngrid:\n  sim.sonar.profile: [p3dx]\n"
    )
    (only,) = load_sweep(path)
    assert only.cfg.sim.sonar.sigma_range_m == 0.03 and only.cfg.sim.sonar.range_max_m == 5.0


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("seeds: 0\n", "seeds: expected a positive integer"),
        ("seeds: 2\nrepeat: 3\n", "repeat: unknown key"),
        ("grid:\n  navigation.avoidr: [dwa]\n", "navigation.avoidr: unknown key"),
        ("grid:\n  navigation.avoider: []\n", "grid.navigation.avoider: expected a non-empty list"),
        ("grid:\n  navigation.avoider: [dwa, wings]\n", "navigation.avoider=wings"),
        ("grid:\n  controller.gains.k_rho: [.nan]\n", "finite number"),
        ("grid:\n  seed.x: [1]\n", "seed is not a section"),
        ("config: missing.yaml\n", "missing.yaml"),
        ("grid: [1, 2]\n", "grid: expected a mapping"),
    ],
)
def test_bad_sweep_files_name_the_file_and_the_field(tmp_path, text, message):
    path = _write(tmp_path, text)
    with pytest.raises(ConfigError) as e:
        load_sweep(path)
    msg = str(e.value)
    assert str(path) in msg and message in msg and "\n" not in msg
