"""Run configuration: one pydantic model per concern, YAML in and out, defaults in one place.

A run folder's ``config.yaml`` is the effective configuration; loading it alone reproduces the
run. Unknown keys and non-finite numbers are refused at every level, with one line naming the
file and the field.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import Field, ValidationError, model_validator

from navigation.navigator import NavigationConfig
from navigation.posture import PostureConfig, PostureGains
from sim.coppelia import CoppeliaConfig
from sim.robot import RobotSpec
from sim.scene import SceneError, format_validation_error, read_yaml
from sim.simulator import DriveConfig, SimConfig
from sim.sonar import SonarConfig
from sim.strict import StrictModel
from slam.grid import GridConfig
from slam.localizer import LocalizerConfig
from slam.posegraph import GraphConfig


class ConfigError(SceneError):
    """A run configuration that cannot be used (one line naming the file and the field)."""


class LogConfig(StrictModel):
    """What the run records."""

    rrd: bool = Field(True, description="write run.rrd (Rerun recording)")
    path_every_steps: int = Field(10, ge=1, description="re-log the path line every N steps")


def _default_sim() -> SimConfig:
    # The default run: CoppeliaSim's sonar geometry plus 5 mm of range noise, and a drive with
    # one step of latency, mild wheel slip and small systematic errors (so odometry drifts).
    return SimConfig(
        dt_s=0.05,
        drive=DriveConfig(
            latency_steps=1,
            slip_sigma_m_per_sqrt_m=0.005,
            wheel_radius_error_left=0.001,
            wheel_radius_error_right=-0.001,
            track_error=0.005,
        ),
        sonar=SonarConfig(profile="coppeliasim", sigma_range_m=0.005),
    )


def _default_controller() -> PostureConfig:
    return PostureConfig(
        gains=PostureGains(k_rho=3.0, k_alpha=8.0, k_beta=-1.5),
        v_max_m_s=0.5,
        omega_max_rad_s=1.5,
        tol_rho_m=0.02,
        tol_theta_deg=2.0,
        reverse_max_m=1.0,
    )


class RunConfig(StrictModel):
    """Everything ``python -m slam.run`` needs."""

    scene: str = Field("advrob", description="built-in scene name or path to a scene YAML")
    seed: int = Field(0, ge=0, description="root seed of every random draw of the run")
    duration_s: float = Field(600.0, gt=0, description="longest simulated time [s]")
    mission: str | None = Field(None, description="mission of the scene (default: its first)")
    backend: Literal["builtin", "coppeliasim"] = Field(
        "builtin",
        description="the robot: the built-in simulator on the scene file, or a running "
        "CoppeliaSim with the practical's scene (ZeroMQ remote API, see coppelia)",
    )
    coppelia: CoppeliaConfig = CoppeliaConfig()
    sonar_filter: Literal["none", "confirmed"] = Field(
        "none",
        description="report only echoes that another of the sonar's last 4 readings confirms "
        "within 10 cm, before the localiser, navigator and grid see them (against false "
        "echoes and lost echoes; see slam/sonarfilter.py)",
    )
    robot: RobotSpec = RobotSpec()
    sim: SimConfig = Field(default_factory=_default_sim)
    controller: PostureConfig = Field(default_factory=_default_controller)
    navigation: NavigationConfig = NavigationConfig()
    localisation: LocalizerConfig = LocalizerConfig()
    grid: GridConfig = GridConfig()
    graph: GraphConfig = GraphConfig()
    log: LogConfig = LogConfig()

    @model_validator(mode="after")
    def _rings_need_adopt(self) -> RunConfig:
        if self.navigation.lost_fix_rings and not self.localisation.lost_fix_adopt:
            raise ValueError(
                "navigation.lost_fix_rings needs localisation.lost_fix_adopt "
                "(without it, set navigation.lost_fix_rings: 0)"
            )
        return self


def parse_config(data: dict[str, Any], source: str) -> RunConfig:
    try:
        return RunConfig.model_validate(data)
    except ValidationError as e:
        raise ConfigError(format_validation_error(source, e)) from None


def _set(data: dict, schema: dict, dotted: str, value: Any, source: str) -> None:
    """Set ``dotted`` in ``data``; the key must exist in ``schema`` (the full base config)."""
    keys = dotted.split(".")
    node, ref = data, schema
    for k in keys[:-1]:
        if not isinstance(ref.get(k), dict):
            raise ConfigError(f"{source}: {dotted}: {k} is not a section of the configuration")
        ref = ref[k]
        node = node.setdefault(k, {})
    if keys[-1] not in ref:
        raise ConfigError(f"{source}: {dotted}: unknown key")
    if keys[-1] == "profile":  # the profile supplies the other values unless they are set
        node.clear()
    node[keys[-1]] = value


def apply_dotted(base: dict, overrides: dict[str, Any], source: str) -> dict:
    """``base`` (a full configuration as plain data) with ``overrides`` (dotted keys) set.
    Setting a sonar ``profile`` resets the values that profile supplies, unless the same
    overrides set them too."""
    data = copy.deepcopy(base)
    # Profiles first, so that values set next to them win over the profile's.
    for dotted in sorted(overrides, key=lambda k: not k.endswith(".profile")):
        _set(data, base, dotted, overrides[dotted], source)
    return data


def _dotted(data: dict, schema: dict, prefix: str = "") -> dict[str, Any]:
    """Nested mappings as dotted keys, down to the leaves of ``schema`` (a section of the
    schema whose value in ``data`` is not a mapping stays one key, and fails validation)."""
    out: dict[str, Any] = {}
    for k, v in data.items():
        key = f"{prefix}{k}"
        sub = schema.get(k) if isinstance(schema, dict) else None
        if isinstance(v, dict) and isinstance(sub, dict) and sub:
            out.update(_dotted(v, sub, key + "."))
        else:
            out[key] = v
    return out


_CALIBRATION_KEYS = ("radius_scale_left", "radius_scale_right", "track_scale")


def load_config(path: str | Path | None, overrides: dict[str, Any] | None = None) -> RunConfig:
    """Defaults, then the YAML file (if any), then ``overrides`` (e.g. from the command line).

    The file may give only what it changes, at any depth (``sim: {faults: ...}`` keeps the
    rest of the default ``sim``); a run folder's ``config.yaml`` gives everything."""
    data: dict[str, Any] = {}
    source = "<defaults>"
    if path is not None:
        try:
            data = read_yaml(Path(path), "config file")
        except SceneError as e:
            raise ConfigError(str(e)) from None
        source = str(path)
    data.update({k: v for k, v in (overrides or {}).items() if v is not None})
    base = RunConfig().model_dump(mode="json")
    given = _dotted(data, base)
    merged = apply_dotted(base, given, source)
    if merged.get("backend") == "coppeliasim":
        # The default odometry calibration is the built-in simulator's drive; another robot
        # starts from its nominal wheels and track unless the file calibrates it.
        odometry = merged["localisation"]["odometry"]
        for key in _CALIBRATION_KEYS:
            if f"localisation.odometry.{key}" not in given:
                odometry[key] = 1.0
    return parse_config(merged, source)


def dump_config(cfg: RunConfig) -> str:
    """The effective configuration as YAML (every field, defaults included)."""
    return yaml.safe_dump(cfg.model_dump(mode="json"), sort_keys=False, allow_unicode=True)
