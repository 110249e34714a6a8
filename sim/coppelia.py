"""The CoppeliaSim backend: the practical's real simulator and scene behind ``sim.backend``.

It speaks CoppeliaSim's ZeroMQ remote API through the ``coppeliasim-zmqremoteapi-client``
package (the optional extra ``coppelia``), in stepping mode: each control period sets the two
motor target velocities, advances the simulation by one ``sim.step()`` and reads the robot
back. What it reads, and how it maps to a ``SensorFrame``:

* the 16 ultrasonic proximity sensors, ``sim.readProximitySensor``: the detected distance
  [m] from the sensor, or ``inf`` when nothing is detected;
* the wheel joints, ``sim.getJointPosition``: a cyclic joint reports its angle wrapped to
  (-pi, pi], so the increments are unwrapped and summed into encoder angles that start at 0,
  the convention of the practical's ``Pioneer_p3dx_encoders`` signal;
* the robot base, ``sim.getObjectPosition`` / ``sim.getObjectOrientation`` in the world frame
  (the base is the reference point, 4.45 cm behind the axle; for planar motion the third Euler
  angle is the yaw), used only for evaluation; the scene YAML's F0 maps it into F0;
* contacts: CoppeliaSim's physics stops the robot by itself; the backend reports a contact
  when the footprint at the true pose touches a blocking body of the scene file (the same
  geometry as the built-in simulator uses), so runs on both count collisions alike.

Every request carries plain Python floats and lists (the client's default CBOR encoder
refuses numpy values). Each call waits at most ``timeout_s``: a CoppeliaSim that does not
answer ends the run with one line naming the address, never a hang.
"""

from __future__ import annotations

import contextlib
import math
from typing import Any

import numpy as np
from pydantic import Field

from sim.backend import SensorFrame
from sim.compiled import CompiledScene
from sim.robot import RobotSpec
from sim.strict import StrictModel

# Alias paths tried in turn for each object: the advRob scene's legacy names first (its objects
# are Pioneer_p3dx, Pioneer_p3dx_leftMotor, Pioneer_p3dx_ultrasonicSensor1..16), then the
# current CoppeliaSim model's (PioneerP3DX, leftMotor, ultrasonicSensor[0..15]).
_BASE = ["/Pioneer_p3dx", "/PioneerP3DX"]
_LEFT = [
    "/Pioneer_p3dx/Pioneer_p3dx_leftMotor",
    "/Pioneer_p3dx_leftMotor",
    "/PioneerP3DX/leftMotor",
]
_RIGHT = [
    "/Pioneer_p3dx/Pioneer_p3dx_rightMotor",
    "/Pioneer_p3dx_rightMotor",
    "/PioneerP3DX/rightMotor",
]
_SONAR = [
    "/Pioneer_p3dx/Pioneer_p3dx_ultrasonicSensor{n}",
    "/Pioneer_p3dx_ultrasonicSensor{n}",
    "/PioneerP3DX/ultrasonicSensor[{i}]",
]


class CoppeliaError(RuntimeError):
    """CoppeliaSim cannot be used (unreachable, objects missing, wrong settings): one line."""


class CoppeliaConfig(StrictModel):
    """Where CoppeliaSim listens and what the Pioneer's objects are called in its scene."""

    host: str = Field("127.0.0.1", min_length=1, description="ZeroMQ remote API host")
    port: int = Field(23000, ge=1, le=65535, description="ZeroMQ remote API port")
    timeout_s: float = Field(10.0, gt=0, description="longest wait for one answer [s]")
    base: list[str] = Field(default_factory=lambda: list(_BASE), min_length=1)
    left_motor: list[str] = Field(default_factory=lambda: list(_LEFT), min_length=1)
    right_motor: list[str] = Field(default_factory=lambda: list(_RIGHT), min_length=1)
    sonar: list[str] = Field(
        default_factory=lambda: list(_SONAR),
        min_length=1,
        description="paths of sonar k: {n} is k = 1..16 (US1..US16), {i} is k - 1",
    )
    stop_at_end: bool = Field(True, description="stop the CoppeliaSim simulation at the end")

    @property
    def address(self) -> str:
        return f"tcp://{self.host}:{self.port}"


def _wrap(a: float) -> float:
    return math.remainder(a, 2.0 * math.pi)


class CoppeliaBackend:
    """Implements ``sim.backend.Backend`` on a running CoppeliaSim (see the module docstring).

    ``connect()`` may be called early to fail before anything is written; ``reset()`` connects
    if needed, starts the simulation in stepping mode and returns the frame at t = 0.
    """

    def __init__(self, cfg: CoppeliaConfig, robot: RobotSpec, scene: CompiledScene, dt: float):
        self.cfg = cfg
        self.robot = robot
        self.scene = scene
        self.dt = dt
        self.collisions = 0  # contact events, as the built-in simulator counts them
        self.fault_events: list[tuple[float, str]] = []  # none: CoppeliaSim injects no faults
        self._zmq: Any = None
        self._sim: Any = None
        self._client: Any = None
        self._handles: dict[str, Any] = {}
        self._started = False
        self._in_contact = False

    # ---------------------------------------------------------------------------------------
    def connect(self) -> None:
        """Reach CoppeliaSim, check its time step and find the Pioneer's objects."""
        if self._sim is not None:
            return
        try:
            import zmq
            from coppeliasim_zmqremoteapi_client import RemoteAPIClient
        except ImportError:
            raise CoppeliaError(
                "the CoppeliaSim backend needs the 'coppelia' extra: "
                "pip install -e '.[coppelia]' (coppeliasim-zmqremoteapi-client)"
            ) from None
        self._zmq = zmq
        client = RemoteAPIClient(host=self.cfg.host, port=self.cfg.port)
        ms = max(1, round(1000 * self.cfg.timeout_s))
        for opt, value in ((zmq.RCVTIMEO, ms), (zmq.SNDTIMEO, ms), (zmq.LINGER, 0)):
            client.socket.setsockopt(opt, value)
        self._client = client
        sim = self._call(lambda: client.require("sim"), "connect")
        self._sim = sim
        step = float(self._call(sim.getSimulationTimeStep, "read the time step"))
        if abs(step - self.dt) > 1e-6:
            raise CoppeliaError(
                f"CoppeliaSim at {self.cfg.address} steps at {step:g} s but the run's control "
                f"period is {self.dt:g} s: set sim.dt_s to {step:g} (or the scene's time step)"
            )
        n = self.robot.n_sonars
        self._handles = {
            "base": self._find("robot base", self.cfg.base),
            "left": self._find("left motor", self.cfg.left_motor),
            "right": self._find("right motor", self.cfg.right_motor),
            "sonar": [
                self._find(
                    f"ultrasonic sensor {k + 1}", [p.format(n=k + 1, i=k) for p in self.cfg.sonar]
                )
                for k in range(n)
            ],
        }

    def _call(self, fn, what: str):
        """Run one remote call; a timeout or a refused request becomes a CoppeliaError."""
        zmq = self._zmq
        try:
            return fn()
        except zmq.Again:
            raise CoppeliaError(
                f"no answer from CoppeliaSim at {self.cfg.address} within "
                f"{self.cfg.timeout_s:g} s ({what}): start CoppeliaSim, open advRob.ttt and "
                "check that the ZeroMQ remote API add-on listens on that port"
            ) from None
        except zmq.ZMQError as e:
            raise CoppeliaError(f"CoppeliaSim at {self.cfg.address}: {what} failed: {e}") from None

    def _find(self, what: str, paths: list[str]) -> int:
        sim = self._sim
        for path in paths:
            handle = self._call(lambda p=path: sim.getObject(p, {"noError": True}), f"find {path}")
            if handle is not None and int(handle) >= 0:
                return int(handle)
        raise CoppeliaError(
            f"CoppeliaSim at {self.cfg.address} has no {what}: tried {', '.join(paths)} "
            "(is advRob.ttt open? the object paths are set under coppelia: in the run config)"
        )

    # ---------------------------------------------------------------------------------------
    def reset(self) -> SensorFrame:
        self.connect()
        sim = self._sim
        if self._started:
            self._call(sim.stopSimulation, "stop the simulation")
        self._call(lambda: sim.setStepping(True), "set stepping mode")
        self._call(sim.startSimulation, "start the simulation")
        self._started = True
        # One step standing still, so that the sensors have been computed once.
        h = self._handles
        for side in ("left", "right"):
            self._call(lambda m=h[side]: sim.setJointTargetVelocity(m, 0.0), "stop the motors")
        self._call(sim.step, "step")
        self._t0 = float(self._call(sim.getSimulationTime, "read the time"))
        self._last_joint = self._joint_positions()
        self._angles = np.zeros(2)
        self.collisions, self._in_contact = 0, False
        return self._frame()

    def step(self, wheel_cmd: np.ndarray) -> SensorFrame:
        cmd = np.asarray(wheel_cmd, dtype=float)
        if cmd.shape != (2,) or not np.all(np.isfinite(cmd)):
            raise ValueError(f"wheel command must be 2 finite numbers, got {wheel_cmd!r}")
        limit = self.robot.max_wheel_speed_rad_s
        left, right = (float(v) for v in np.clip(cmd, -limit, limit))
        sim, h = self._sim, self._handles
        self._call(lambda: sim.setJointTargetVelocity(h["left"], left), "set the left motor")
        self._call(lambda: sim.setJointTargetVelocity(h["right"], right), "set the right motor")
        self._call(sim.step, "step")
        joints = self._joint_positions()
        self._angles = self._angles + [
            _wrap(j - k) for j, k in zip(joints, self._last_joint, strict=True)
        ]
        self._last_joint = joints
        return self._frame()

    def close(self) -> None:
        """Stop the simulation (if ``stop_at_end``) and release the socket."""
        if self._started and self.cfg.stop_at_end and self._sim is not None:
            with contextlib.suppress(CoppeliaError):  # already gone: nothing to stop
                self._call(self._sim.stopSimulation, "stop the simulation")
        self._started = False
        if self._client is not None:
            self._client.socket.close(linger=0)
            self._client = self._sim = None

    # ---------------------------------------------------------------------------------------
    def _joint_positions(self) -> list[float]:
        sim, h = self._sim, self._handles
        return [
            float(self._call(lambda k=k: sim.getJointPosition(h[k]), f"read the {k} wheel"))
            for k in ("left", "right")
        ]

    def _frame(self) -> SensorFrame:
        sim, h = self._sim, self._handles
        ranges = np.full(len(h["sonar"]), np.inf)
        for k, handle in enumerate(h["sonar"]):
            res = self._call(lambda s=handle: sim.readProximitySensor(s), f"read sonar {k + 1}")
            if int(res[0]) > 0:  # detection state; distance next (no detection -> inf)
                ranges[k] = float(res[1])
        world = sim.handle_world
        pos = self._call(lambda: sim.getObjectPosition(h["base"], world), "read the pose")
        rot = self._call(lambda: sim.getObjectOrientation(h["base"], world), "read the pose")
        pose = np.array([float(pos[0]), float(pos[1]), _wrap(float(rot[2]))])
        contacts = tuple(self.scene.footprint_contacts(pose, self.robot, inside_check=False))
        if contacts and not self._in_contact:
            self.collisions += 1
        self._in_contact = bool(contacts)
        t = float(self._call(sim.getSimulationTime, "read the time")) - self._t0
        return SensorFrame(
            t=t,
            wheel_angles=self._angles.copy(),
            sonar_ranges=ranges,
            true_pose=pose,
            collided=bool(contacts),
            contacts=contacts,
        )
