"""Scene files: the YAML format, its pydantic models, loading and validation.

A scene is plain data describing a floor at sonar height. The format (all lengths in metres,
angles in degrees in keys ending in ``_deg``; every coordinate in the scene's ``world`` frame
unless the key says ``_f0``) is documented in ``sim/scenes/FORMAT.md``. Every model forbids
unknown keys and non-finite numbers, so a typo is an error that names the file and the field.
"""

from __future__ import annotations

import itertools
import math
from importlib import resources
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
import yaml
from pydantic import (
    AfterValidator,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from sim import geometry as geo
from sim.mission import DoorStep, GoalStep, Mission, ViaStep
from sim.strict import StrictModel


class SceneError(ValueError):
    """A scene file that cannot be used; the message is one line naming the file and field."""


Point = tuple[float, float]
PositiveFloat = Annotated[float, Field(gt=0)]


def _check_rect(v: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    xmin, xmax, ymin, ymax = v
    if xmax <= xmin or ymax <= ymin:
        raise ValueError(
            f"rect [xmin, xmax, ymin, ymax] must have xmax > xmin and ymax > ymin, got {list(v)}"
        )
    return v


def _check_polygon(v: list[Point]) -> list[Point]:
    if len(v) < 3:
        raise ValueError(f"a polygon needs at least 3 vertices, got {len(v)}")
    poly = np.asarray(v, dtype=float)
    if not geo.is_simple(poly):
        raise ValueError("polygon is self-intersecting")
    if abs(geo.signed_area(poly)) < 1e-9:
        raise ValueError("polygon has zero area")
    return v


Rect = Annotated[tuple[float, float, float, float], AfterValidator(_check_rect)]
"""Axis-aligned rectangle ``[xmin, xmax, ymin, ymax]``."""
PolygonPoints = Annotated[list[Point], AfterValidator(_check_polygon)]


class _Body(StrictModel):
    """Fields shared by everything that occupies space."""

    name: str
    sonar_visible: bool = True
    blocks_robot: bool = True
    z: tuple[float, float] | None = Field(None, description="[zmin, zmax] above the floor, info")


class RectShape(_Body):
    shape: Literal["rect"] = "rect"
    rect: Rect

    def polygons(self, circle_sides: int) -> list[np.ndarray]:
        return [geo.rect_polygon(*self.rect)]


class CircleShape(_Body):
    shape: Literal["circle"]
    center: Point
    radius: PositiveFloat

    def polygons(self, circle_sides: int) -> list[np.ndarray]:
        return [geo.circle_polygon(self.center, self.radius, circle_sides)]


class PolygonShape(_Body):
    shape: Literal["polygon"]
    polygon: PolygonPoints

    def polygons(self, circle_sides: int) -> list[np.ndarray]:
        poly = np.asarray(self.polygon, dtype=float)
        return [poly if geo.signed_area(poly) > 0 else poly[::-1].copy()]


class SquaresShape(_Body):
    """A set of equal axis-aligned squares, e.g. the legs of a table."""

    shape: Literal["squares"]
    side: PositiveFloat
    centers: list[Point] = Field(min_length=1)

    def polygons(self, circle_sides: int) -> list[np.ndarray]:
        h = 0.5 * self.side
        return [geo.rect_polygon(x - h, x + h, y - h, y + h) for x, y in self.centers]


Obstacle = Annotated[
    RectShape | CircleShape | PolygonShape | SquaresShape, Field(discriminator="shape")
]


class Wall(StrictModel):
    """A wall: an axis-aligned rectangle, or a polyline with a thickness."""

    name: str
    rect: Rect | None = None
    polyline: list[Point] | None = None
    thickness: PositiveFloat | None = None
    sonar_visible: bool = True
    blocks_robot: bool = True

    @model_validator(mode="after")
    def _one_geometry(self) -> Wall:
        if (self.rect is None) == (self.polyline is None):
            raise ValueError("give exactly one of 'rect' or 'polyline'")
        if self.rect is not None:
            if self.thickness is not None:
                raise ValueError("'thickness' only applies to a polyline wall")
        else:
            if len(self.polyline) < 2:
                raise ValueError("a polyline needs at least 2 points")
            if self.thickness is None:
                raise ValueError("a polyline wall needs a 'thickness' > 0")
            pts = np.asarray(self.polyline, dtype=float)
            if np.any(np.hypot(*np.diff(pts, axis=0).T) < 1e-9):
                raise ValueError("polyline has repeated consecutive points")
        return self

    def polygons(self, circle_sides: int) -> list[np.ndarray]:
        if self.rect is not None:
            return [geo.rect_polygon(*self.rect)]
        pts = np.asarray(self.polyline, dtype=float)
        # Extend each piece by half the thickness so that the corners of a polyline close.
        out = []
        for p0, p1 in itertools.pairwise(pts):
            d = (p1 - p0) / np.linalg.norm(p1 - p0) * (0.5 * self.thickness)
            out.append(geo.oriented_rect_polygon(p0 - d, p1 + d, self.thickness))
        return out


class Doorway(StrictModel):
    """An opening in a wall. ``opening`` is the clear span across the wall line (two points);
    ``depth`` is the wall's thickness there. A closed doorway is filled with a solid panel."""

    name: str
    opening: tuple[Point, Point]
    depth: PositiveFloat
    state: Literal["open", "closed"] = "open"
    connects: tuple[str, str] | None = None

    @field_validator("opening")
    @classmethod
    def _distinct(cls, v: tuple[Point, Point]) -> tuple[Point, Point]:
        if math.dist(v[0], v[1]) < 1e-6:
            raise ValueError("the two opening points coincide")
        return v

    @property
    def width(self) -> float:
        return math.dist(*self.opening)

    @property
    def center(self) -> np.ndarray:
        return 0.5 * (np.asarray(self.opening[0]) + np.asarray(self.opening[1]))

    def polygons(self, circle_sides: int) -> list[np.ndarray]:
        if self.state == "open":
            return []
        return [geo.oriented_rect_polygon(self.opening[0], self.opening[1], self.depth)]


class DoorLeaf(_Body):
    """A door leaf at its current angle: a rectangle or a polygon."""

    rect: Rect | None = None
    polygon: PolygonPoints | None = None

    @model_validator(mode="after")
    def _one_geometry(self) -> DoorLeaf:
        if (self.rect is None) == (self.polygon is None):
            raise ValueError("give exactly one of 'rect' or 'polygon'")
        return self

    def polygons(self, circle_sides: int) -> list[np.ndarray]:
        if self.rect is not None:
            return [geo.rect_polygon(*self.rect)]
        poly = np.asarray(self.polygon, dtype=float)
        return [poly if geo.signed_area(poly) > 0 else poly[::-1].copy()]


class FrameF0(StrictModel):
    """The room frame F0 in the world frame: origin and unit axes."""

    origin: Point
    x_axis: Point
    y_axis: Point

    @model_validator(mode="after")
    def _orthonormal(self) -> FrameF0:
        x, y = np.asarray(self.x_axis), np.asarray(self.y_axis)
        if abs(np.linalg.norm(x) - 1) > 1e-6 or abs(np.linalg.norm(y) - 1) > 1e-6:
            raise ValueError("F0 axes must be unit vectors")
        if abs(float(x @ y)) > 1e-6:
            raise ValueError("F0 axes must be orthogonal")
        if x[0] * y[1] - x[1] * y[0] < 0:
            raise ValueError("F0 must be right-handed (y_axis = x_axis rotated by +90 deg)")
        return self

    @property
    def pose_world(self) -> np.ndarray:
        """Pose of F0 in the world frame, [x, y, theta]."""
        return np.array([*self.origin, math.atan2(self.x_axis[1], self.x_axis[0])])


class Pose(StrictModel):
    x: float
    y: float
    yaw_deg: float

    def as_array(self) -> np.ndarray:
        return np.array([self.x, self.y, geo.wrap_angle(math.radians(self.yaw_deg))])


class Goal(Pose):
    """A named goal posture, given in F0."""

    name: str


class Room(StrictModel):
    """A named free area (used to draw random goals and to describe the floor)."""

    name: str
    rect: Rect


class Scene(StrictModel):
    """A whole scene file."""

    name: str
    description: str = ""
    bounds: Rect = Field(description="floor extent [xmin, xmax, ymin, ymax], world frame")
    circle_sides: int = Field(32, ge=8, le=256, description="polygon sides used for circles")
    f0_world: FrameF0
    start_world: Pose
    goals_f0: list[Goal] = Field(default_factory=list)
    waypoints_f0: list[Goal] = Field(
        default_factory=list,
        description="named poses in F0 that missions pass through (via steps), the heading "
        "being the way through; not goals",
    )
    missions: list[Mission] = Field(default_factory=list)
    rooms: list[Room] = Field(default_factory=list)
    walls: list[Wall] = Field(default_factory=list)
    doorways: list[Doorway] = Field(default_factory=list)
    door_leaves: list[DoorLeaf] = Field(default_factory=list)
    obstacles: list[Obstacle] = Field(default_factory=list)

    @model_validator(mode="after")
    def _unique_names(self) -> Scene:
        seen: set[str] = set()
        groups = (
            self.walls,
            self.doorways,
            self.door_leaves,
            self.obstacles,
            self.goals_f0,
            self.waypoints_f0,
        )
        for group in (*groups, self.rooms):
            for item in group:
                if item.name in seen:
                    raise ValueError(f"duplicate name '{item.name}'")
                seen.add(item.name)
        goal_names = {g.name for g in self.goals_f0}
        waypoint_names = {w.name for w in self.waypoints_f0}
        door_names = {d.name for d in self.doorways}
        for i, m in enumerate(self.missions):
            for j, step in enumerate(m.normalised_steps()):
                if isinstance(step, GoalStep) and step.goal not in goal_names:
                    raise ValueError(
                        f"missions[{i}].steps[{j}]: '{step.goal}' is not one of the goals_f0 names"
                    )
                if isinstance(step, ViaStep) and step.via not in waypoint_names:
                    raise ValueError(
                        f"missions[{i}].steps[{j}]: '{step.via}' is not one of the "
                        "waypoints_f0 names"
                    )
                if isinstance(step, DoorStep) and step.door not in door_names:
                    raise ValueError(
                        f"missions[{i}].steps[{j}]: '{step.door}' is not one of the doorways"
                    )
        return self

    def bodies(self):
        """Every space-occupying item as (name, polygons, sonar_visible, blocks_robot)."""
        n = self.circle_sides
        for w in self.walls:
            yield w.name, w.polygons(n), w.sonar_visible, w.blocks_robot
        for d in self.doorways:
            if d.state == "closed":
                yield d.name, d.polygons(n), True, True
        for leaf in self.door_leaves:
            yield leaf.name, leaf.polygons(n), leaf.sonar_visible, leaf.blocks_robot
        for o in self.obstacles:
            yield o.name, o.polygons(n), o.sonar_visible, o.blocks_robot

    def mission(self, name: str | None) -> Mission:
        """The named mission, or the first one when ``name`` is None."""
        if not self.missions:
            raise KeyError(f"scene '{self.name}' defines no mission")
        if name is None:
            return self.missions[0]
        for m in self.missions:
            if m.name == name:
                return m
        names = ", ".join(m.name for m in self.missions)
        raise KeyError(f"scene '{self.name}' has no mission '{name}' (missions: {names})")

    def doorway(self, name: str) -> Doorway:
        for d in self.doorways:
            if d.name == name:
                return d
        raise KeyError(f"scene '{self.name}' has no doorway '{name}'")

    def leaves_of(self, doorway: Doorway, hinge_m: float = 0.15) -> list[np.ndarray]:
        """The polygons (world frame) of the door leaves hinged at ``doorway``: those with a
        corner within ``hinge_m`` of an end of its opening."""
        ends = np.asarray(doorway.opening, dtype=float)
        out = []
        for leaf in self.door_leaves:
            for poly in leaf.polygons(self.circle_sides):
                d = np.hypot(*(poly[:, None, :] - ends[None, :, :]).transpose(2, 0, 1))
                if d.min() <= hinge_m:
                    out.append(poly)
        return out

    def goal(self, name: str) -> Goal:
        return self._named(self.goals_f0, name, "goal")

    def waypoint(self, name: str) -> Goal:
        return self._named(self.waypoints_f0, name, "waypoint")

    def _named(self, poses: list[Goal], name: str, what: str) -> Goal:
        for p in poses:
            if p.name == name:
                return p
        names = ", ".join(p.name for p in poses) or "none"
        raise KeyError(f"scene '{self.name}' has no {what} '{name}' ({what}s: {names})")


# --------------------------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------------------------


_SHAPE_TAGS = ("rect", "circle", "polygon", "squares")


def _loc_str(loc: tuple) -> str:
    out = ""
    for i, part in enumerate(loc):
        if isinstance(part, int):
            out += f"[{part}]"
        elif i == 2 and loc[0] == "obstacles" and part in _SHAPE_TAGS:
            # pydantic puts the discriminator tag in the location; it is not a key of the file.
            continue
        else:
            out += f".{part}" if out else str(part)
    return out or "<top level>"


def format_validation_error(source: str, err: ValidationError) -> str:
    """One line naming the file, the field path and the problem of the first error."""
    e = err.errors()[0]
    loc = _loc_str(tuple(e["loc"]))
    kind = e["type"]
    if kind == "extra_forbidden":
        msg = "unknown key"
    elif kind == "missing":
        msg = "required key is missing"
    elif kind == "finite_number":
        msg = "must be a finite number (NaN and inf are not allowed)"
    else:
        msg = e["msg"].removeprefix("Value error, ")
    more = len(err.errors()) - 1
    tail = f" (and {more} more problem{'s' * (more > 1)})" if more else ""
    return f"{source}: {loc}: {msg}{tail}"


def builtin_scenes() -> list[str]:
    """Names of the scenes shipped with the package."""
    folder = resources.files("sim") / "scenes"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))


def resolve_scene_path(name_or_path: str | Path) -> Path:
    """A built-in scene name (``advrob``) or a path to a YAML file."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.exists() or len(p.parts) > 1:
        return p
    candidate = Path(str(resources.files("sim") / "scenes" / f"{name_or_path}.yaml"))
    if candidate.exists():
        return candidate
    raise SceneError(
        f"{name_or_path}: no such scene file or built-in scene "
        f"(built-in: {', '.join(builtin_scenes())})"
    )


def read_yaml(path: Path, what: str = "file") -> dict:
    """Read a YAML mapping with ``safe_load``; errors become one-line SceneErrors."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SceneError(f"{path}: {what} not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise SceneError(f"{path}: cannot read {what}: {e}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"line {mark.line + 1}: " if mark is not None else ""
        problem = getattr(e, "problem", None) or str(e).splitlines()[0]
        raise SceneError(f"{path}: {where}invalid YAML: {problem}") from None
    if not isinstance(data, dict):
        raise SceneError(f"{path}: <top level>: expected a mapping of keys")
    return data


def parse_scene(data: dict, source: str = "<scene>") -> Scene:
    """Validate a scene mapping; raise SceneError with one line on any problem."""
    try:
        return Scene.model_validate(data)
    except ValidationError as e:
        raise SceneError(format_validation_error(source, e)) from None


def load_scene(name_or_path: str | Path) -> Scene:
    """Load and validate a scene (built-in name or path); see also ``compile_scene``."""
    path = resolve_scene_path(name_or_path)
    return parse_scene(read_yaml(path, "scene file"), str(path))
