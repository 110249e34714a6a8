"""Scene files: the shipped scenes load and match the facts; bad scenes are refused in one line."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
import yaml

from sim import geometry as geo
from sim.compiled import compile_scene
from sim.scene import SceneError, builtin_scenes, load_scene, parse_scene


def test_builtin_scenes():
    assert {"advrob", "small_room"} <= set(builtin_scenes())


def test_advrob_frames_and_start(advrob):
    # F0 = world rotated by 180 deg about z, origin (0.75, 0.20) (facts, section 4.5).
    assert np.allclose(advrob.f0_pose, [0.75, 0.20, math.pi])
    start_f0 = advrob.world_to_f0(advrob.start_pose)
    assert np.allclose(start_f0, [4.275, 3.425, math.radians(-45.0)], atol=1e-9)
    ghost = advrob.goal_world("ghost_default")
    assert np.allclose(ghost[:2], [-8.0, -0.6], atol=1e-9)
    assert math.isclose(abs(ghost[2]), 0.0, abs_tol=1e-9)
    # Round trip of the frame change.
    p = np.array([1.2, -3.4, 0.5])
    assert np.allclose(advrob.f0_to_world(advrob.world_to_f0(p)), p)


def test_advrob_geometry_facts(advrob):
    scene = advrob.scene
    doors = {d.name: d for d in scene.doorways}
    assert doors["left_door"].width == pytest.approx(0.77, abs=1e-9)
    assert doors["right_door"].width == pytest.approx(0.77, abs=1e-9)
    assert doors["south_sliding_door"].state == "closed"
    rooms = {r.name: r.rect for r in scene.rooms}
    xmin, xmax, ymin, ymax = rooms["main_room"]
    assert (xmax - xmin, ymax - ymin) == pytest.approx((12.204, 7.863), abs=1e-9)
    names = {b.name for b in advrob.bodies}
    for expected in [
        "cupboard_main",
        "plant0_pot",
        "plant0_foliage",
        "conference_table_legs",
        "conference_chair_a",
        "bill_seated_person_and_chair",
        "left_door_leaf_open",
        "east_office_side_table_legs",
        "west_office_desk_legs",
        "south_sliding_door",
    ]:
        assert expected in names
    # The table tops are above the sonar cones and the robot: drawn, not sensed, not solid.
    top = next(b for b in advrob.bodies if b.name == "conference_table_top")
    assert not top.sonar_visible and not top.blocks_robot


def test_advrob_inner_faces_are_sonar_segments(advrob):
    # The two walls that define F0 are exposed to the main room along their whole length.
    seg = advrob.sonar
    east = (np.abs(seg.a[:, 0] - 0.753) < 1e-9) & (np.abs(seg.b[:, 0] - 0.753) < 1e-9)
    span = np.abs(seg.a[east, 1] - seg.b[east, 1]).sum()
    assert span > 7.8  # the main room's east face (7.86 m) plus the offices' part


def _write(tmp_path, data, name="bad.yaml"):
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data) if not isinstance(data, str) else data)
    return p


BAD_SCENES = {
    "unknown top-level key": (lambda d: d.update(wals=[]), "wals: unknown key"),
    "unknown nested key": (
        lambda d: d["walls"][0].update(thick=0.1),
        "walls[0].thick: unknown key",
    ),
    "NaN coordinate": (
        lambda d: d["walls"][0].update(rect=[0.0, float("nan"), 0.0, 1.0]),
        "walls[0].rect",
    ),
    "inf coordinate": (
        lambda d: d.update(start_world={"x": float("inf"), "y": 1.0, "yaw_deg": 0.0}),
        "start_world.x: must be a finite number",
    ),
    "empty polygon": (
        lambda d: d.update(obstacles=[{"name": "p", "shape": "polygon", "polygon": []}]),
        "obstacles[0].polygon: a polygon needs at least 3 vertices",
    ),
    "self-intersecting polygon": (
        lambda d: d.update(
            obstacles=[
                {"name": "p", "shape": "polygon", "polygon": [[5, 5], [6, 6], [6, 5], [5, 6]]}
            ]
        ),
        "obstacles[0].polygon: polygon is self-intersecting",
    ),
    "negative radius": (
        lambda d: d.update(
            obstacles=[{"name": "c", "shape": "circle", "center": [5, 5], "radius": -0.2}]
        ),
        "obstacles[0].radius: Input should be greater than 0",
    ),
    "inverted rect": (
        lambda d: d["walls"][0].update(rect=[1.0, 0.0, 0.0, 1.0]),
        "walls[0].rect: rect [xmin, xmax, ymin, ymax] must have xmax > xmin",
    ),
    "zero square side": (
        lambda d: d.update(
            obstacles=[{"name": "legs", "shape": "squares", "side": 0, "centers": [[5, 5]]}]
        ),
        "obstacles[0].side: Input should be greater than 0",
    ),
    "start inside an obstacle": (
        lambda d: d.update(
            obstacles=[{"name": "crate", "shape": "rect", "rect": [1.8, 2.2, 1.8, 2.2]}]
        ),
        "start_world: the robot footprint at (2.000, 2.000, 0.0 deg) (world) overlaps 'crate'",
    ),
    "goal inside a wall": (
        lambda d: d.update(goals_f0=[{"name": "g", "x": 10.0, "y": 5.0, "yaw_deg": 0}]),
        "goals_f0[0] 'g': the robot footprint",
    ),
    "waypoint inside a wall": (
        lambda d: d.update(waypoints_f0=[{"name": "via", "x": 10.0, "y": 5.0, "yaw_deg": 0}]),
        "waypoints_f0[0] 'via': the robot footprint",
    ),
    "goal outside the scene": (
        lambda d: d.update(goals_f0=[{"name": "far", "x": 50.0, "y": 5.0, "yaw_deg": 0}]),
        "goals_f0[0] 'far': pose (50.000, 5.000, 0.0 deg) lies outside the scene bounds",
    ),
    "F0 axes not orthogonal": (
        lambda d: d.update(f0_world={"origin": [0, 0], "x_axis": [1, 0], "y_axis": [0.6, 0.8]}),
        "f0_world: F0 axes must be orthogonal",
    ),
    "F0 axes not unit": (
        lambda d: d.update(f0_world={"origin": [0, 0], "x_axis": [2, 0], "y_axis": [0, 1]}),
        "f0_world: F0 axes must be unit vectors",
    ),
    "F0 left-handed": (
        lambda d: d.update(f0_world={"origin": [0, 0], "x_axis": [1, 0], "y_axis": [0, -1]}),
        "f0_world: F0 must be right-handed",
    ),
    "polyline wall without thickness": (
        lambda d: d["walls"].append({"name": "pl", "polyline": [[1, 1], [2, 2]]}),
        "walls[4]: a polyline wall needs a 'thickness' > 0",
    ),
    "duplicate names": (
        lambda d: d["walls"].append({"name": "s", "rect": [3, 4, 3, 4]}),
        "duplicate name 's'",
    ),
    "mission with an unknown goal": (
        lambda d: d.update(missions=[{"name": "m", "steps": ["nowhere"]}]),
        "missions[0].steps[0]: 'nowhere' is not one of the goals_f0 names",
    ),
    "mission through an unknown waypoint": (
        lambda d: d.update(missions=[{"name": "m", "steps": [{"via": "nowhere"}]}]),
        "missions[0].steps[0]: 'nowhere' is not one of the waypoints_f0 names",
    ),
    "mission with an unknown door": (
        lambda d: d.update(missions=[{"name": "m", "steps": [{"door": "gate"}]}]),
        "missions[0].steps[0]: 'gate' is not one of the doorways",
    ),
    "wrong type": (lambda d: d.update(circle_sides="many"), "circle_sides: Input should be"),
}


@pytest.mark.parametrize("case", sorted(BAD_SCENES))
def test_bad_scene_is_refused_with_one_line(case, scene_dict, robot, tmp_path):
    mutate, expected = BAD_SCENES[case]
    data = scene_dict()
    mutate(data)
    path = _write(tmp_path, data)
    with pytest.raises(SceneError) as err:
        compile_scene(load_scene(path), robot, str(path))
    msg = str(err.value)
    assert "\n" not in msg
    assert msg.startswith(str(path))
    assert expected in msg, msg


def test_bad_yaml_and_missing_file(tmp_path):
    p = _write(tmp_path, "walls: [unclosed\n")
    with pytest.raises(SceneError, match=r"bad.yaml: line \d+: invalid YAML"):
        load_scene(p)
    with pytest.raises(SceneError, match="scene file not found"):
        load_scene(tmp_path / "missing.yaml")
    with pytest.raises(SceneError, match="no such scene file or built-in scene"):
        load_scene("no_such_scene")


def test_valid_polyline_wall_and_cw_polygon(scene_dict, robot):
    data = scene_dict()
    data["walls"].append({"name": "pl", "polyline": [[3, 3], [6, 3], [6, 6]], "thickness": 0.1})
    data["obstacles"] = [
        {"name": "cw", "shape": "polygon", "polygon": [[8, 8], [8, 9], [9, 9], [9, 8]]}
    ]  # clockwise: accepted
    scene = compile_scene(parse_scene(data), robot)
    cw = next(b for b in scene.bodies if b.name == "cw").polygons[0]
    x, y = cw[:, 0], cw[:, 1]
    assert 0.5 * (np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y)) > 0  # stored CCW


@pytest.mark.parametrize("cli", [["-m", "sim", "check"], ["-m", "slam.run", "--no-rrd", "--scene"]])
def test_cli_refuses_bad_scene_with_exit_2(cli, scene_dict, tmp_path):
    data = scene_dict()
    data["walls"][0]["colour"] = "red"
    path = _write(tmp_path, data)
    out = tmp_path / "run"
    extra = ["--out", str(out)] if "slam.run" in cli else []
    proc = subprocess.run([sys.executable, *cli, str(path), *extra], capture_output=True, text=True)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr
    assert "walls[0].colour: unknown key" in lines[0]
    assert not out.exists()  # nothing was created for a refused input


def test_faces_near_a_doorway_are_the_scenes_faces_in_the_frame_asked(advrob):
    """``faces_near`` in a door frame: the ends moved into it and the normals only turned
    (back in the world they are the scene's own segments, with unit outward normals)."""
    d = advrob.scene.doorway("left_door")
    centre = np.asarray(d.opening, dtype=float).mean(axis=0)
    frame = np.array([*centre, math.pi / 2])
    faces = advrob.faces_near(centre, 2.0, frame)
    assert 20 < len(faces) < len(advrob.sonar.a)
    world = geo.transform_faces(frame, faces)
    seg = advrob.sonar
    k = [int(np.argmin(np.hypot(*(seg.a - a).T))) for a in world[:, 0]]
    np.testing.assert_allclose(world[:, 0], seg.a[k], atol=1e-12)
    np.testing.assert_allclose(world[:, 1], seg.b[k], atol=1e-12)
    np.testing.assert_allclose(world[:, 2], seg.n[k], atol=1e-12)
    assert np.all(np.hypot(*(faces[:, 0] - faces[:, 1]).T) > 0)
