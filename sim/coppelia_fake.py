"""A fake CoppeliaSim: a ZeroMQ REP server on loopback that speaks the remote API's CBOR
protocol and answers the calls ``sim.coppelia.CoppeliaBackend`` makes by driving the built-in
simulator. The tests talk to it through the real client library, so the protocol, object
lookup, stepping, units and the no-detection mapping are exercised end to end; without
CoppeliaSim, ``python -m sim.coppelia_fake`` serves one on port 23000 to try the backend with
(``python -m slam.run --backend coppeliasim``). It is not CoppeliaSim: its robot is ours.

What it models of CoppeliaSim: ``zmqRemoteApi.require`` / ``info`` (the ``sim`` module's
functions and the ``handle_world`` constant), ``sim.getObject`` on alias paths with the
``noError`` option, stepping mode (nothing moves until ``sim.step``), motor target velocities
clipped to +/-12 rad/s like the advRob script, proximity sensors that report
``(state, distance, point, object, normal)`` with state 0 when nothing is detected, cyclic
wheel joints whose positions wrap to (-pi, pi], and the base pose in the world frame.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import zmq

try:  # the client's own choice, so both ends agree
    import cbor2 as cbor
except ModuleNotFoundError:
    import cbor

from sim.simulator import Simulator

FUNCS = (
    "getObject",
    "getSimulationTimeStep",
    "getSimulationTime",
    "setStepping",
    "startSimulation",
    "stopSimulation",
    "step",
    "setJointTargetVelocity",
    "getJointPosition",
    "readProximitySensor",
    "getObjectPosition",
    "getObjectOrientation",
)
HANDLE_WORLD = -1


def legacy_paths(n_sonars: int = 16) -> dict[str, int]:
    """The advRob scene's objects (legacy names under the robot base) -> handles."""
    paths = {
        "/Pioneer_p3dx": 10,
        "/Pioneer_p3dx/Pioneer_p3dx_leftMotor": 11,
        "/Pioneer_p3dx/Pioneer_p3dx_rightMotor": 12,
    }
    for k in range(n_sonars):
        paths[f"/Pioneer_p3dx/Pioneer_p3dx_ultrasonicSensor{k + 1}"] = 20 + k
    return paths


def modern_paths(n_sonars: int = 16) -> dict[str, int]:
    """CoppeliaSim's current PioneerP3DX model naming."""
    paths = {"/PioneerP3DX": 10, "/PioneerP3DX/leftMotor": 11, "/PioneerP3DX/rightMotor": 12}
    for k in range(n_sonars):
        paths[f"/PioneerP3DX/ultrasonicSensor[{k}]"] = 20 + k
    return paths


class FakeCoppelia:
    """Serve on ``tcp://127.0.0.1:<port>`` in a thread until ``close()``.

    ``sim_factory()`` builds the simulator anew at every ``startSimulation``; ``port`` None
    takes a free one. ``requests``
    keeps every decoded request, for tests of the marshalling. ``mute`` makes it stop
    answering (a hung CoppeliaSim).
    """

    def __init__(
        self,
        sim_factory,
        paths: dict[str, int] | None = None,
        dt: float = 0.05,
        port: int | None = None,
    ):
        self.sim_factory = sim_factory
        self.paths = legacy_paths() if paths is None else paths
        self.dt = dt
        self.requests: list[dict] = []
        self.mute = False
        self.sim: Simulator | None = None
        self.frame = None
        self.stepping = False
        self.running = False
        self.steps = 0
        self.target = [0.0, 0.0]
        self._ctx = zmq.Context()
        self._sock = self._ctx.socket(zmq.REP)
        self._sock.setsockopt(zmq.LINGER, 0)
        if port is None:
            self.port = self._sock.bind_to_random_port("tcp://127.0.0.1")
        else:
            self._sock.bind(f"tcp://127.0.0.1:{port}")
            self.port = port
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self._sock.close(linger=0)
        self._ctx.term()

    # ---------------------------------------------------------------------------------------
    def _serve(self) -> None:
        poller = zmq.Poller()
        poller.register(self._sock, zmq.POLLIN)
        while not self._stop.is_set():
            if not poller.poll(50):
                continue
            req = cbor.loads(self._sock.recv())
            self.requests.append(req)
            if self.mute:
                continue  # never answers: the client must time out
            try:
                reply = {"ret": list(self._answer(req["func"], req.get("args") or []))}
            except Exception as e:  # what CoppeliaSim does with a failing call
                reply = {"err": f"{req['func']}: {e}"}
            self._sock.send(cbor.dumps(reply))

    def _answer(self, func: str, args: list) -> tuple:
        if func == "zmqRemoteApi.require":
            return ()
        if func == "zmqRemoteApi.info":
            info = {name: {"func": ""} for name in FUNCS}
            info["handle_world"] = {"const": HANDLE_WORLD}
            return (info,)
        name = func.removeprefix("sim.")
        return getattr(self, f"_{name}")(*args)

    # The sim module ------------------------------------------------------------------------
    def _getObject(self, path, options=None):
        if path in self.paths:
            return (self.paths[path],)
        if options and options.get("noError"):
            return (-1,)
        raise ValueError(f"object does not exist: {path}")

    def _getSimulationTimeStep(self):
        return (self.dt,)

    def _getSimulationTime(self):
        return (self.steps * self.dt,)

    def _setStepping(self, enable):
        self.stepping = bool(enable)
        return (0,)

    def _startSimulation(self):
        self.sim = self.sim_factory()
        self.frame = self.sim.reset()
        self.steps, self.target, self.running = 0, [0.0, 0.0], True
        return (1,)

    def _stopSimulation(self):
        self.running = False
        return (1,)

    def _step(self, wait=True):
        if not (self.running and self.stepping):
            raise RuntimeError("not running in stepping mode")
        self.frame = self.sim.step(np.array(self.target))
        self.steps += 1
        return ()

    def _setJointTargetVelocity(self, handle, velocity):
        if not isinstance(velocity, float):
            raise TypeError(f"velocity must be a float, got {type(velocity).__name__}")
        side = {self.paths_by_role("left"): 0, self.paths_by_role("right"): 1}[handle]
        self.target[side] = max(-12.0, min(12.0, velocity))
        return (1,)

    def _getJointPosition(self, handle):
        side = {self.paths_by_role("left"): 0, self.paths_by_role("right"): 1}[handle]
        return (math.remainder(float(self.sim.wheel_angles[side]), 2.0 * math.pi),)

    def _readProximitySensor(self, handle):
        k = handle - 20
        r = float(self.frame.sonar_ranges[k])
        if not math.isfinite(r):
            return (0, 0.0, [0.0, 0.0, 0.0], -1, [0.0, 0.0, 0.0])
        return (1, r, [0.0, 0.0, r], 99, [0.0, 0.0, -1.0])

    def _getObjectPosition(self, handle, relative_to):
        assert handle == self.paths_by_role("base") and relative_to == HANDLE_WORLD
        x, y, _ = self.sim.pose
        return ([float(x), float(y), 0.1388],)

    def _getObjectOrientation(self, handle, relative_to):
        assert handle == self.paths_by_role("base") and relative_to == HANDLE_WORLD
        return ([0.0, 0.0, float(self.sim.pose[2])],)

    def paths_by_role(self, role: str) -> int:
        return {"base": 10, "left": 11, "right": 12}[role]


def main(argv: list[str] | None = None) -> int:
    """``python -m sim.coppelia_fake [--scene S] [--port P] [--seed N]``: serve until Ctrl-C."""
    from sim.cli import OneLineParser, fail
    from sim.scene import SceneError
    from slam import pipeline
    from slam.config import parse_config

    p = OneLineParser(
        prog="python -m sim.coppelia_fake",
        description="Serve a fake CoppeliaSim (the built-in simulator behind the ZeroMQ remote "
        "API protocol) on 127.0.0.1, for trying the CoppeliaSim backend without CoppeliaSim.",
    )
    p.add_argument("--scene", default="advrob", help="scene whose robot it simulates")
    p.add_argument("--port", type=int, default=23000, help="port to listen on (default 23000)")
    p.add_argument("--seed", type=int, default=0, help="seed of its simulator (default 0)")
    args = p.parse_args(argv)
    try:
        cfg = parse_config({"scene": args.scene, "seed": args.seed}, "command line")
        prepared = pipeline.prepare(cfg)
        server = FakeCoppelia(lambda: pipeline.make_backend(cfg, prepared), port=args.port)
    except (SceneError, zmq.ZMQError) as e:
        return fail(f"--port {args.port}: {e}" if isinstance(e, zmq.ZMQError) else str(e))
    print(f"fake CoppeliaSim ({cfg.scene} scene) on tcp://127.0.0.1:{server.port}; Ctrl-C ends it")
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        server.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
