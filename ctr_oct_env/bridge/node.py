"""What the two simulated bench nodes share: a socket, episodes by key, a control pipe.

A node serves one UDP endpoint. Its parent process talks to it over a ``control`` pipe (not
the bench protocol): the node says ``("ready", role, address)`` once bound, ``("ended",
report)`` at each episode end, and answers ``("end", key)`` (end that episode, reply
``("report", key, report)``), ``("stats",)`` (reply ``("stats", role, counts)``) and
``("quit",)``. Episodes are keyed by ``(session, episode)`` from the datagram header.
"""

from __future__ import annotations

import signal
import time
import traceback
from collections import Counter, OrderedDict
from collections.abc import Callable
from typing import Any, ClassVar

from pydantic import Field, model_validator

from ctr_oct_env.bridge.faults import FaultConfig
from ctr_oct_env.bridge.protocol import N_JOINTS, MsgType, Packet, Role, State, Status
from ctr_oct_env.bridge.transport import DEFAULT_HOST, Address, Endpoint
from ctr_oct_env.config import StrictModel
from ctr_oct_env.envs.config import EnvConfig
from ctr_oct_env.simulator import Simulator
from ctr_oct_env.tasks import PositioningTask

Key = tuple[int, int]  # (session, episode)
KEPT_REPORTS = 256  # ended episodes a node remembers (to answer a late START or STOP)


class SimBenchConfig(StrictModel):
    """The simulated bench: the simulator and task of an env config, frame rate, ports, faults."""

    env: EnvConfig = Field(default_factory=EnvConfig)
    frame_rate_hz: float = Field(
        25.0, ge=0, le=1000, description="B-scans per second (the device's: 25); 0: one B-scan "
        "right after every stage move, as fast as the loop goes"
    )  # fmt: skip
    seed: int = Field(0, ge=0, description="episode e starts as env.reset(seed=seed + e) does")
    host: str = DEFAULT_HOST
    robot_port: int = Field(0, ge=0, le=65535, description="0: any free port")
    imaging_port: int = Field(0, ge=0, le=65535, description="0: any free port")
    faults: FaultConfig = Field(default_factory=FaultConfig)
    image_rows_per_datagram: int = Field(100, ge=1, le=120, description="B-scan rows per FRAME")

    @model_validator(mode="after")
    def _nominal_three_tubes(self) -> SimBenchConfig:
        if self.env.randomization.enabled:
            raise ValueError("the simulated bench runs the nominal simulator: set "
                             "randomization.enabled to false")  # fmt: skip
        n = self.env.sim.robot.n_tubes
        if 2 * n != N_JOINTS:
            raise ValueError(f"protocol v2 carries {N_JOINTS} joints (3 tubes); robot has {n}")
        return self


class SimNode:
    """Base of the simulated robot and imaging nodes (see the module docstring)."""

    role: ClassVar[Role]

    def __init__(
        self, config: SimBenchConfig, control: Any, side: Any, lock: Any, port: int, stream: int
    ) -> None:
        self.config = config
        self.control = control
        self.side = side  # the robot → imaging pipe of scenes (the simulated physical world)
        self.lock = lock  # held while a scene is sent, and while a B-scan is stamped
        self.sim = Simulator(config.env.sim)
        self.task = PositioningTask(config.env.task, config.env.sim.imaging)
        faults = config.faults.replace(seed=config.faults.seed + stream)  # a stream per node
        self.endpoint = Endpoint(config.host, port, faults)
        self.key: Key | None = None
        self.running = False
        self.reports: OrderedDict[Key, dict[str, Any]] = OrderedDict()
        self.counts: Counter[str] = Counter(unexpected=0)

    # -- what subclasses define --
    def handlers(self) -> dict[MsgType, Callable[[Packet, Address], None]]:
        raise NotImplementedError

    def pipes(self) -> list[Any]:
        """Other pipes the loop waits on."""
        return []

    def timeout_s(self) -> float:
        """How long the loop may wait for input."""
        return 0.5

    def tick(self, ready: list[Any]) -> None:
        """Work after each wait (``ready``: the readable pipes)."""

    def report(self) -> dict[str, Any]:
        """The running episode's figures, kept when it ends."""
        return {}

    # -- the loop --
    def serve(self) -> None:
        """Run until the parent says quit or goes away."""
        self.control.send(("ready", self.role.name.lower(), self.endpoint.address))
        try:
            while True:
                ready = self.endpoint.wait(self.timeout_s(), [self.control, *self.pipes()])
                for packet, addr in self.endpoint.drain():
                    self._dispatch(packet, addr)
                if self.control in ready and self._control():
                    break
                self.tick(ready)
        finally:
            self.endpoint.close()

    def _dispatch(self, packet: Packet, addr: Address) -> None:
        handler = self.handlers().get(packet.type)
        if handler is None:
            self.counts["unexpected"] += 1
            return
        self.counts[f"rx_{packet.type.name.lower()}"] += 1
        handler(packet, addr)

    def _control(self) -> bool:
        try:
            msg = self.control.recv()
        except (EOFError, OSError):  # the parent is gone
            return True
        if msg[0] == "quit":
            return True
        if msg[0] == "end":
            key = tuple(msg[1])
            if self.running and key == self.key:
                self.finish("operator")
            self.control.send(("report", key, self.reports.get(key)))
        elif msg[0] == "stats":
            self.control.send(("stats", self.role.name.lower(), self.stats()))
        return False

    # -- episodes --
    def is_current(self, packet: Packet) -> bool:
        return self.running and (packet.session, packet.episode) == self.key

    def finish(self, why: str) -> None:
        """End the running episode; keep and announce its report."""
        assert self.key is not None
        report = {"key": self.key, "why": why, **self.report()}
        self.running = False
        self.reports[self.key] = report
        while len(self.reports) > KEPT_REPORTS:
            self.reports.popitem(last=False)
        self.control.send(("ended", report))

    def status(self, addr: Address, packet: Packet, state: State, **fields: Any) -> None:
        body = Status(self.role, state, packet.seq, **fields)
        self.endpoint.send(body, addr, packet.session, packet.episode)

    def state_of(self, packet: Packet) -> State | None:
        """RUNNING or STOPPED for a known episode key, None for a new one."""
        key = (packet.session, packet.episode)
        if self.running and key == self.key:
            return State.RUNNING
        return State.STOPPED if key in self.reports else None

    def stats(self) -> dict[str, int]:
        return {**self.endpoint.stats(), **self.counts}


def run_node(cls: type[SimNode], *args: Any) -> None:
    """Process entry point: build and serve a node; a crash is reported to the parent."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and says quit
    control = args[1]
    try:
        node = cls(*args)
    except ValueError as err:  # a port in use, an address that is not ours: bad input
        control.send(("failed", str(err)))
        return
    try:
        node.serve()
    except Exception:
        control.send(("crashed", traceback.format_exc()))
        time.sleep(0.1)
        raise
