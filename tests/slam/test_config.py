"""Run config files: a file gives only what it changes, at any depth; the example files load."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from slam.config import ConfigError, RunConfig, load_config

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def test_a_partial_section_keeps_the_other_defaults(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("sim:\n  faults:\n    spurious_prob: 0.05\n")
    cfg, default = load_config(path), RunConfig()
    assert cfg.sim.faults.spurious_prob == 0.05
    assert cfg.sim.drive == default.sim.drive and cfg.sim.sonar == default.sim.sonar


def test_a_sonar_profile_brings_its_values_unless_set_beside_it(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("sim:\n  sonar:\n    profile: p3dx\n    dropout_prob: 0.0\n")
    sonar = load_config(path).sim.sonar
    assert sonar.range_max_m == 5.0 and sonar.dropout_prob == 0.0


def test_unknown_nested_keys_are_named(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("sim:\n  faults:\n    kidnap: []\n")
    with pytest.raises(ConfigError, match=r"sim.faults.kidnap: unknown key"):
        load_config(path)


def test_lost_fix_rings_without_taking_the_fixes_are_refused(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("localisation:\n  lost_fix_adopt: false\n")
    with pytest.raises(ConfigError, match=r"lost_fix_rings needs localisation.lost_fix_adopt"):
        load_config(path)
    path.write_text(path.read_text() + "navigation:\n  lost_fix_rings: 0\n")
    assert load_config(path).navigation.lost_fix_rings == 0
    assert load_config(None).navigation.lost_fix_rings == 3  # the default takes them


@pytest.mark.parametrize("path", sorted(CONFIGS.rglob("*.yaml")), ids=lambda p: p.stem)
def test_the_shipped_configs_load(path):
    cfg = load_config(path)
    if path.stem == "cautious":  # the default before: each of its changes undone
        loc, nav = cfg.localisation, cfg.navigation
        assert loc.odometry.k_r_m == loc.odometry.k_l_m == 5e-5
        assert loc.update_min_new_points == 0 and not loc.lost_fix_adopt
        assert nav.dwa.navfn_free_robot and not nav.stuck_place_fix and nav.lost_fix_rings == 0
        assert nav.lost_fix_search_deg == 35.0
    elif path.stem == "wall_states":  # an option of the filter, nothing else
        assert cfg.localisation.wall_states and not load_config(None).localisation.wall_states
        assert cfg.model_copy(update={"localisation": load_config(None).localisation}) == (
            load_config(None)
        )
    elif path.stem == "long_buffer":  # the default before: the buffer and the walls' drift
        loc, default = cfg.localisation, load_config(None).localisation
        assert loc.line_drift == "mean" and default.line_drift == "walk"
        assert (loc.scan.track_length_m, loc.scan.track_turn_rad) == (None, None)
        assert (default.scan.track_length_m, default.scan.track_turn_rad) == (1.5, math.pi / 2)
        assert cfg.model_copy(update={"localisation": default}) == load_config(None)
        assert loc.model_copy(update={"line_drift": "walk", "scan": default.scan}) == default
    else:  # the faulty-sonar settings, alone or with a fault
        assert cfg.sonar_filter == "confirmed" and cfg.navigation.confirm_steps == 10


def test_a_dumped_config_loads_back_the_same(tmp_path):
    from slam.config import dump_config

    cfg = load_config(CONFIGS / "faults" / "kidnap.yaml")
    path = tmp_path / "dump.yaml"
    path.write_text(dump_config(cfg))
    assert load_config(path) == cfg


def test_the_odometry_calibration_is_the_builtin_drives_unless_another_robot_runs(tmp_path):
    default = load_config(None).localisation.odometry
    assert (default.radius_scale_left, default.radius_scale_right, default.track_scale) == (
        1.000501,
        0.998391,
        1.004826,
    )
    odo = load_config(None, {"backend": "coppeliasim"}).localisation.odometry
    assert (odo.radius_scale_left, odo.radius_scale_right, odo.track_scale) == (1.0, 1.0, 1.0)
    assert odo.k_r_m == default.k_r_m  # only the calibration is the robot's own
    path = tmp_path / "coppelia.yaml"
    path.write_text("backend: coppeliasim\nlocalisation: {odometry: {track_scale: 1.002}}\n")
    odo = load_config(path).localisation.odometry
    assert (odo.radius_scale_left, odo.track_scale) == (1.0, 1.002)
