"""The simulated imaging node (the paper's computer 2): OCT B-scans and the NCC tracker.

After a START, once the robot's start pose has come over the side pipe, it takes the tracker's
template at the start tip (as the operator does), then images and tracks: at
``frame_rate_hz`` (the device's 25 frames/s), or with ``frame_rate_hz = 0`` right after every
stage move (as fast as the loop goes). Each B-scan gives one TIP datagram (frame number,
acquisition time, tracked tip, NCC score, lost flag) and, if the START asked for images, its
rows in FRAME datagrams (a C-scan on a volume bench: first a SCAN with its window and slice
offsets, then its slices' rows stacked). The B-scans continue the env's random stream, so with
a frame after every move and no faults an episode equals ``env.reset(seed)`` and its steps bit
for bit.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from ctr_oct_env.bridge.node import Key, SimBenchConfig, SimNode
from ctr_oct_env.bridge.protocol import Frame, MsgType, Packet, Role, Scan, State, Tip
from ctr_oct_env.bridge.transport import Address, bench_time_us
from ctr_oct_env.oct import SceneState


class ImagingNode(SimNode):
    """Imager + tracker of the :class:`~ctr_oct_env.simulator.Simulator` behind UDP."""

    role = Role.IMAGING

    def __init__(self, config: SimBenchConfig, control: Any, side: Any, lock: Any) -> None:
        super().__init__(config, control, side, lock, config.imaging_port, stream=2)
        rate = config.frame_rate_hz
        self.period_s = 1.0 / rate if rate > 0 else 0.0
        self.pending: tuple[Key, Address, bool, Packet] | None = None  # a START to begin
        self.setup: tuple[Key, SceneState, np.random.Generator, Any] | None = None
        self.scene: SceneState | None = None
        self.moved = False
        self.next_frame_s = math.inf

    def handlers(self) -> dict[MsgType, Callable[[Packet, Address], None]]:
        return {MsgType.START: self.on_start, MsgType.STOP: self.on_stop}

    def pipes(self) -> list[Any]:
        return [self.side]

    def timeout_s(self) -> float:
        if self.running and self.period_s:
            return max(0.0, self.next_frame_s - time.monotonic())
        return 0.5

    # -- START / STOP --
    def on_start(self, packet: Packet, addr: Address) -> None:
        state = self.state_of(packet)
        if state is None:
            if self.running:
                self.finish("restarted")
            key = (packet.session, packet.episode)
            self.pending = (key, addr, packet.body.images, packet)
            self._drain_side()
            if self._begin():
                return  # _begin answered RUNNING
            state = State.WAITING
        self.status(addr, packet, state)

    def on_stop(self, packet: Packet, addr: Address) -> None:
        if self.is_current(packet):
            self.finish(f"stop:{packet.body.reason.name.lower()}")
        if self.pending and self.pending[0] == (packet.session, packet.episode):
            self.pending = None
        self.status(addr, packet, State.STOPPED)

    def _begin(self) -> bool:
        """Start the pending episode if its start pose is here; True if it started."""
        if self.pending is None or self.setup is None or self.setup[0] != self.pending[0]:
            return False
        key, self.addr, self.images, start = self.pending
        _, self.scene, self.rng, sample_rng = self.setup
        self.pending = self.setup = None
        # a volume's sample was drawn before the start (it must clear its surface): the same
        # draw from the robot's copy of the stream at that point; the plane's comes next
        episode = None if sample_rng is None else self.sim.new_episode(sample_rng)
        self.sim.reset_imaging(self.scene, self.rng, episode)  # template at the start tip
        self.key, self.running, self.frame = key, True, 0
        self.figures = {"frames": 0, "lost_frames": 0, "out_of_field_frames": 0}
        self.status(self.addr, start, State.RUNNING)
        self._acquire()  # the first measurement, as env.reset() returns it
        self.next_frame_s = time.monotonic() + self.period_s
        return True

    # -- the side pipe: start poses and scenes from the robot --
    def _drain_side(self) -> None:
        while self.side.poll():
            kind, key, scene, *rest = self.side.recv()
            if kind == "setup":
                self.setup = (key, scene, rest[0], rest[1])
            elif self.running and key == self.key:
                self.scene, self.moved = scene, True

    def tick(self, ready: list[Any]) -> None:
        if self.side in ready:
            self._drain_side()
            self._begin()
        if not self.running:
            return
        if self.period_s == 0.0:
            if self.moved:
                self._acquire()
        elif time.monotonic() >= self.next_frame_s:
            self._acquire()
            now = time.monotonic()  # the next slot of the frame clock still ahead
            slots = max(1, math.ceil((now - self.next_frame_s) / self.period_s))
            self.next_frame_s += slots * self.period_s

    # -- one B-scan --
    def _acquire(self) -> None:
        with self.lock:  # every move settled before this stamp is on the pipe: drain it
            t_frame = bench_time_us()
            self._drain_side()
        self.moved = False
        self.sim.state = self.scene
        image, roi, offsets = self.sim.acquire(self.rng, full_frame=self.images)
        track, tip = self.sim.track(image, roi, offsets)
        self.frame += 1
        session, episode = self.key
        body = Tip(self.frame, t_frame, track.x_px, track.y_px, track.score, bool(track.lost),
                   float(getattr(track, "z_m", 0.0)))  # a B-scan's track has no depth
        self.endpoint.send(body, self.addr, session, episode)
        if self.images and offsets is not None:  # a C-scan: its geometry, then its slices' rows
            scan = Scan(self.frame, t_frame, *roi, tuple(float(z) for z in offsets))
            self.endpoint.send(scan, self.addr, session, episode)
            image = image.reshape(-1, image.shape[-1])
        if self.images:
            self._send_image(image, t_frame)
        f = self.figures
        f["frames"] += 1
        f["lost_frames"] += int(track.lost)
        f["out_of_field_frames"] += int(not self.task.in_field(tip))

    def _send_image(self, image: np.ndarray, t_frame: int) -> None:
        height, width = image.shape
        step = self.config.image_rows_per_datagram
        session, episode = self.key
        for row0 in range(0, height, step):
            body = Frame(self.frame, t_frame, width, height, row0, image[row0 : row0 + step])
            self.endpoint.send(body, self.addr, session, episode)

    def report(self) -> dict[str, Any]:
        return dict(self.figures)
