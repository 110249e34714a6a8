"""Shared fixtures: scenes built in code, the P3-DX, seeded generators."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import settings

from sim.compiled import compile_scene
from sim.robot import p3dx
from sim.scene import load_scene, parse_scene

# Property tests draw the same examples on every run, so CI and laptops agree.
settings.register_profile("repeatable", derandomize=True, deadline=None)
settings.load_profile("repeatable")


def _scene_dict(**extra) -> dict:
    """A minimal valid scene (10 x 10 m empty room, F0 = world) to derive test cases from."""
    base = {
        "name": "test",
        "bounds": [-1.0, 11.0, -1.0, 11.0],
        "f0_world": {"origin": [0.0, 0.0], "x_axis": [1.0, 0.0], "y_axis": [0.0, 1.0]},
        "start_world": {"x": 2.0, "y": 2.0, "yaw_deg": 0.0},
        "walls": [
            {"name": "s", "rect": [-0.15, 10.15, -0.15, 0.0]},
            {"name": "n", "rect": [-0.15, 10.15, 10.0, 10.15]},
            {"name": "w", "rect": [-0.15, 0.0, 0.0, 10.0]},
            {"name": "e", "rect": [10.0, 10.15, 0.0, 10.0]},
        ],
    }
    base.update(extra)
    return base


@pytest.fixture(scope="session")
def robot():
    return p3dx()


@pytest.fixture(scope="session")
def advrob(robot):
    return compile_scene(load_scene("advrob"), robot, "advrob")


@pytest.fixture(scope="session")
def small_room(robot):
    return compile_scene(load_scene("small_room"), robot, "small_room")


@pytest.fixture(scope="session")
def empty_room(robot):
    return compile_scene(parse_scene(_scene_dict()), robot, "empty_room")


@pytest.fixture(scope="session")
def scene_dict():
    """Factory of minimal valid scene mappings: ``scene_dict(walls=[...])``."""
    return _scene_dict


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
