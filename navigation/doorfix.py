"""Where the robot is across a doorway, from the sonar ring alone, before it enters.

The door pass's own fix (``DoorPass.fix``) needs the robot between the posts, too late to
steer by. On the approach the front sonars see the wall face on both sides of the opening and
the posts' corners, the side sonars an open leaf; which of them echo, and at what range,
depends on where the robot is. The model is the doorway as the scene describes it (opening,
wall depth, and the leaves of an open door at their angle: a leaf swung into the room is the
strongest echo on the approach) in the door frame (u along the normal through the door, w to
its left), read by the simulator's own cone model (``sim.sonar``). The fix is the pose that
best explains the last readings, taken along a stretch whose shape dead reckoning knows well.

Each reading is scored against the model's by a capped squared error (sigma ``sigma_m``, cap
``cap``: a reading the model does not explain, such as a chair, costs the same whatever the
pose). A fix is refused when its best pose lies on the edge of the search, when one
``ambiguous_m`` or more across explains the readings about as well, or when too few echoes
were read or explained (``DoorModel.locate``).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import minimum_filter

from sim import geometry as geo
from sim.compiled import Segments
from sim.sonar import SonarConfig, SonarModel


@dataclass(frozen=True)
class DoorLocation:
    """The last reading's pose in the door frame: ``u`` [m] along the normal through the
    door (negative before it), ``w`` [m] left of the centre line, heading ``psi`` [rad] from
    the normal."""

    u: float
    w: float
    psi: float


class DoorModel:
    """The approach side of a doorway for the sonar ring: the wall face on both sides of the
    opening (``wall_m`` of it), the posts' inner faces and any open leaf, in the door
    frame. With ``all_around``, a place instead (a goal's surroundings): the scene's faces
    on every side, read by every sonar."""

    def __init__(
        self,
        width: float,
        depth: float,
        sonar: SonarConfig,
        mounts: np.ndarray,
        wall_m: float = 2.0,
        leaves: tuple[np.ndarray, ...] = (),
        sigma_m: float = 0.02,
        faces: np.ndarray | None = None,
        all_around: bool = False,
    ):
        """``leaves``: the door's open leaves, polygons (N, 2) in the door frame;
        ``sigma_m``: the spread of a reading about the model's (noise and modelling);
        ``faces``: (K, 3, 2) segments a, b and their outward normals in the door frame, the
        scene's own faces around the doorway, used instead of the doorway alone (of them only
        those an approaching robot can see: in front of the opening's far side, facing it)."""
        self.sigma_m = sigma_m
        self.all_around = all_around
        h, w = 0.5 * depth, 0.5 * width
        keep = None
        if faces is not None:
            faces = np.asarray(faces, dtype=float).reshape(-1, 3, 2)
            front = np.minimum(faces[:, 0, 0], faces[:, 1, 0]) < h
            keep = front & (faces[:, 2, 0] < 0.5)  # not the far side's faces (normal +x)
            keep |= all_around
        if keep is not None and keep.any():
            a, b, n = faces[keep, 0], faces[keep, 1], faces[keep, 2]
        else:  # the doorway alone (also when the scene has nothing on this side)
            a = np.array([[-h, w], [-h, -w], [-h, w], [-h, -w]])
            b = np.array([[-h, w + wall_m], [-h, -w - wall_m], [h, w], [h, -w]])
            for poly in leaves:
                poly = np.asarray(poly, dtype=float)
                a, b = np.vstack([a, poly]), np.vstack([b, np.roll(poly, -1, axis=0)])
            d = b - a
            n = np.column_stack([d[:, 1], -d[:, 0]]) / np.linalg.norm(d, axis=1)[:, None]
        self._model = SonarModel(
            sonar.model_copy(update={"sigma_range_m": 0.0, "dropout_prob": 0.0}),
            Segments(a, b, n, np.zeros(len(a), dtype=int)),
        )
        mounts = np.asarray(mounts, dtype=float)
        # Only the sonars that face the door from its approach side (|yaw| <= 90 deg) can see
        # the model; the others would read inf at every candidate.
        facing = np.cos(mounts[:, 2]) > -1e-9
        self.sonars = np.arange(len(mounts)) if all_around else np.nonzero(facing)[0]
        self._mounts = np.ascontiguousarray(mounts[self.sonars])

    @classmethod
    def around(
        cls,
        faces: np.ndarray,
        centre: np.ndarray,
        radius_m: float,
        sonar: SonarConfig,
        mounts: np.ndarray,
        cache: dict[bytes, DoorModel] | None = None,
    ) -> DoorModel | None:
        """A place model (``all_around``) of the ``faces`` (K, 3, 2) within ``radius_m`` of
        the point ``centre``, in their frame; None when there are none. With ``cache`` (the
        same ``faces``, sonar and mounts each time) a model of the same faces is built once
        (the oldest of 256 given way)."""
        near = geo.segments_near(faces[:, 0], faces[:, 1], centre, radius_m)
        if not near.any():
            return None
        key = np.packbits(near).tobytes()
        model = None if cache is None else cache.get(key)
        if model is None:
            model = cls(0.0, 0.0, sonar, mounts, faces=faces[near], all_around=True)
            if cache is not None:
                if len(cache) >= 256:
                    cache.pop(next(iter(cache)))
                cache[key] = model
        return model

    def predict(self, poses: np.ndarray) -> np.ndarray:
        """Noise-free readings (P, len(sonars)) of the forward-facing ``sonars`` at base
        poses (P, 3) in the door frame."""
        return self._model.exact_many(self._mounts, poses)

    def costs(
        self,
        cands: np.ndarray,
        rel: np.ndarray,
        ranges: np.ndarray,
        cap: float = 4.0,
        bound: float = 0.0,
        likely: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> np.ndarray:
        """Cost (C,) of each candidate last pose (C, 3) in the door frame: the readings
        ``ranges`` (K, S) of the ring, taken at ``rel`` (K, 3) in the last one's frame,
        against the model's from there; with ``bound``, only those within ``bound`` times the
        lowest, the others ``inf``, found sooner the nearer the minimum is to the pose of
        ``likely`` (pose, scale) (``SonarModel.match_costs``)."""
        ranges = ranges[:, self.sonars]
        return self._model.match_costs(
            self._mounts, cands, rel, ranges, self.sigma_m, cap, bound, likely
        )

    def explained(self, pose: np.ndarray, rel: np.ndarray, ranges: np.ndarray) -> tuple[int, int]:
        """(echoes the model puts within 3 sigma of the reading, echoes read) by the
        forward-facing sonars, the last reading at ``pose``."""
        pred = self.predict(geo.transform_poses(pose, rel))
        meas = ranges[:, self.sonars]
        read = np.isfinite(meas)
        with np.errstate(invalid="ignore"):
            ok = read & (np.abs(pred - meas) <= 3.0 * self.sigma_m)
        return int(ok.sum()), int(read.sum())

    def _refine(self, centre, step, rel, ranges) -> tuple[np.ndarray, np.ndarray]:
        """The grid of a third of ``step`` within one ``step`` of ``centre``: its costs
        (exact only near the lowest) and candidates."""
        axes = [c + np.arange(-d, d + 1e-9, d / 3) for c, d in zip(centre, step, strict=True)]
        fine = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        return self.costs(fine, rel, ranges, bound=1.0, likely=(centre, step)), fine

    def locate(
        self,
        rel: np.ndarray,
        ranges: np.ndarray,
        guess: np.ndarray,
        half: tuple[float, float, float] = (1.0, 0.45, math.radians(10.0)),
        step: tuple[float, float, float] | None = None,
        ambiguous_m: float = 0.08,
        ambiguity: float = 0.05,
        min_explained: float = 0.7,
        min_echoes: int = 20,
        edge_steps: float = 0.5,
        minima: int = 1,
        stride: int = 3,
    ) -> DoorLocation | None:
        """The last reading's pose (u, w, psi) in the door frame, searched within ``half``
        of ``guess`` on a grid of ``step`` (default 5 cm along, 3 cm across, 2 deg; a place
        model 5 cm both ways), then on a grid of a third of that around the best.
        ``rel`` (K, 3): each reading's pose in the frame of the last one's; ``ranges``
        (K, S). None when the best coarse pose is on the edge of the search (within
        ``edge_steps`` coarse steps of it), when ambiguous
        (a pose ``ambiguous_m`` or more across, or away in any direction for a place model,
        within ``ambiguity`` of the best cost), when
        fewer than ``min_echoes`` echoes were read, or when the model explains fewer than
        ``min_explained`` of them at the best pose (the doorway is not where the guess says,
        or something stands in it). With ``minima`` > 1 (a wide search, where the coarse
        grid can miss the true pose's narrow basin: a sonar's reading jumps as a face leaves
        its cone) the coarse grid's that many best local minima are each refined, and the
        best refined one is taken and tested as above against the others. The coarse
        search reads every ``stride``-th reading (the last one among them)."""
        if np.isfinite(ranges[:, self.sonars]).sum() < min_echoes:
            return None  # refused below anyway: not worth the search
        if step is None:
            step = (0.05, 0.05 if self.all_around else 0.03, math.radians(2.0))
        guess, half, step = (np.asarray(x, dtype=float) for x in (guess, half, step))
        axes = [g + np.arange(-h, h + 1e-9, d) for g, h, d in zip(guess, half, step, strict=True)]
        cands = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        # The coarse grid on every stride-th reading (the last one among them), the fine one
        # on all. Only the minimum and the costs within (1 + ambiguity) of it decide: the
        # others are cut short (with minima, those beyond 3 times it: no lower local minimum
        # is among them).
        rel3, ranges3 = rel[::-stride][::-1], ranges[::-stride][::-1]
        if minima > 1:
            coarse = self.costs(cands, rel3, ranges3, bound=3.0, likely=(guess, step))
            shape = tuple(len(a) for a in axes)
            grid = coarse.reshape(shape)
            local = np.flatnonzero(grid == minimum_filter(grid, size=3, mode="nearest"))
            local = local[np.isfinite(coarse[local])]  # not those beyond 3 times the lowest
            local = local[np.argsort(coarse[local], kind="stable")[:minima]]
            refined = [self._refine(cands[i], step, rel3, ranges3) for i in local]
            best_each = [int(np.argmin(c)) for c, _ in refined]
            # The tests below compare the refined minima.
            coarse = np.array([c[k] for (c, _), k in zip(refined, best_each, strict=True)])
            cands = np.array([f[k] for (_, f), k in zip(refined, best_each, strict=True)])
        else:
            coarse = self.costs(cands, rel3, ranges3, bound=1.0 + ambiguity, likely=(guess, step))
        best = cands[int(np.argmin(coarse))]
        if np.any(np.abs(best - guess) > half - edge_steps * step):
            return None  # on the edge of the search: the minimum may lie beyond it
        if self.all_around:
            far = np.hypot(*(cands[:, :2] - best[:2]).T) >= ambiguous_m
        else:
            far = np.abs(cands[:, 1] - best[1]) >= ambiguous_m
        near_best = coarse[~far].min()
        if far.any() and coarse[far].min() <= near_best * (1.0 + ambiguity):
            return None
        cost, fine = self._refine(best, step, rel, ranges)
        k = int(np.argmin(cost))
        ok, read = self.explained(fine[k], rel, ranges)
        if read < min_echoes or ok < min_explained * read:
            return None
        return DoorLocation(*(float(x) for x in fine[k]))


# The approach fix's 1-sigma: along the door's normal, across it, heading.
FIX_SIGMA = (0.05, 0.025, math.radians(1.5))


def pose_fix(
    model: DoorModel,
    door_pose: np.ndarray,
    frames: np.ndarray,
    ranges: np.ndarray,
    pose: np.ndarray,
    half: tuple[float, float, float] = (1.0, 0.45, math.radians(10.0)),
    edge_steps: float = 0.5,
    sigma: tuple[float, float, float] = FIX_SIGMA,
    minima: int = 1,
    stride: int = 3,
    min_echoes: int = 20,
    ambiguity: float = 0.05,
) -> tuple[np.ndarray, np.ndarray] | None:
    """The approach fix from a window of readings: ``frames`` (K, 3) the poses they were
    taken at by dead reckoning (only their shape counts), ``ranges`` (K, S), ``pose`` the
    estimate at the last one (the search's centre), ``door_pose`` the frame of ``model``,
    ``half``, ``edge_steps``, ``minima``, ``stride``, ``min_echoes`` and ``ambiguity`` as in
    ``DoorModel.locate``. Returns the last reading's pose and its covariance (``sigma``
    along the door's normal, across it and in heading) in the frame of ``pose``, or None
    (``DoorModel.locate`` refused)."""
    rel = geo.transform_poses(geo.inverse(frames[-1]), frames)
    guess = geo.compose(geo.inverse(door_pose), pose)
    loc = model.locate(
        rel, ranges, guess, half, edge_steps=edge_steps, minima=minima, stride=stride,
        min_echoes=min_echoes, ambiguity=ambiguity,
    )  # fmt: skip
    if loc is None:
        return None
    fixed = geo.compose(door_pose, np.array([loc.u, loc.w, loc.psi]))
    c, s = math.cos(door_pose[2]), math.sin(door_pose[2])
    J = np.eye(3)
    J[:2, :2] = [[c, -s], [s, c]]  # columns: the normal, its left
    return fixed, J @ np.diag(np.square(sigma)) @ J.T


class SceneCheck:
    """Whether the estimate still explains what the sonars read, against the scene's faces:
    a kidnapped or slipping robot's lines may fit no wall for a long while (or fit the wrong
    one) before the innovations say so, but its echoes stop coming where the scene puts
    them at once. Every ``every`` readings the last ``window`` (their shape by dead
    reckoning) are read, by the cone model, from the estimate against the faces within
    ``radius_m`` of it (``DoorModel.explained``); when fewer than ``max_explained`` of the
    echoes lie within 3 sigma of the model's on ``times`` checks in a row, the check says
    the estimate is lost; while it is lost (whoever said so), when at least
    ``min_explained`` of them do on ``times`` checks in a row, that it is found. Checks of
    fewer than ``min_echoes`` echoes neither count nor break a row.

    At the true pose the model explains 96-100 % of the echoes (the median of each of four
    nominal and four kidnapped EKF-driven tours; 5th percentiles 81-96 %); at estimates more
    than 25 cm or 10 deg off, 0-50 % (medians of the six tours that had such)."""

    def __init__(
        self,
        faces: np.ndarray,
        sonar: SonarConfig,
        mounts: np.ndarray,
        max_explained: float = 0.3,
        min_explained: float = 0.7,
        times: int = 3,
        every: int = 10,
        window: int = 30,
        min_echoes: int = 60,
        radius_m: float = 2.0,
        models: dict[bytes, DoorModel] | None = None,
    ):
        """``faces`` (K, 3, 2): ends and outward normal in the estimate's frame;
        ``min_explained`` 0 (or above 1): never found; ``models``: the cache of place models
        of these faces (``DoorModel.around``) to share, default its own."""
        self.faces = np.asarray(faces, dtype=float).reshape(-1, 3, 2)
        self.sonar, self.mounts = sonar, mounts
        self.max_explained, self.min_explained = max_explained, min_explained
        self.times, self.every = times, every
        self.min_echoes, self.radius_m = min_echoes, radius_m
        self._hist: deque[tuple[np.ndarray, np.ndarray]] = deque(maxlen=window)
        self._since = 0  # readings since the last check
        self._row = 0  # checks in a row that say the other state
        self._lost = False
        self._models = {} if models is None else models  # by the faces in reach

    def explained(self, pose: np.ndarray) -> tuple[int, int]:
        """(echoes explained, echoes read) of the window, its last reading at ``pose``."""
        frames = np.array([h[0] for h in self._hist])
        ranges = np.array([h[1] for h in self._hist])
        model = DoorModel.around(
            self.faces, pose[:2], self.radius_m, self.sonar, self.mounts, self._models
        )
        if model is None:
            return 0, int(np.isfinite(ranges).sum())
        rel = geo.transform_poses(geo.inverse(frames[-1]), frames)
        return model.explained(pose, rel, ranges)

    def update(
        self, odom_pose: np.ndarray, ranges: np.ndarray, pose: np.ndarray, lost: bool
    ) -> tuple[str, str] | None:
        """Add one reading (``odom_pose``: dead reckoning, any frame; ``pose``: the estimate
        in the faces' frame; ``lost``: what the localiser says now). Returns ("lost", text)
        or ("found", text) when the check says otherwise than ``lost``, else None."""
        self._hist.append((odom_pose.copy(), ranges.copy()))
        self._since += 1
        if lost != self._lost:
            self._lost, self._row = lost, 0
        if lost and not 0 < self.min_explained <= 1:
            return None
        if self._since < self.every or len(self._hist) < self._hist.maxlen:
            return None
        self._since = 0
        ok, read = self.explained(pose)
        if read < self.min_echoes:
            return None
        if lost:
            other, bound, side = ok >= self.min_explained * read, self.min_explained, "at least"
        else:
            other, bound, side = ok < self.max_explained * read, self.max_explained, "below"
        self._row = self._row + 1 if other else 0
        if self._row < self.times:
            return None
        self._row = 0
        kind = "found" if lost else "lost"
        return kind, (
            f"scene check: the estimate explains {ok} of {read} echoes of the last "
            f"{len(self._hist)} readings against the scene ({self.times} checks in a row "
            f"{side} {bound:.0%}): {kind}"
        )
