"""The controller node: any SB3-style policy against a bench, over the protocol.

One iteration is the env's step seen from the bench: a fresh measurement (TIP, and the B-scan
for an image policy) → the env's observation of it (the env class's
``observe_tracker``, what its own steps observe, :mod:`ctr_oct_env.envs.base`) →
``policy.predict`` → the env's action scaling → the stage limits → one CMD, resent until its
ACK. The episode ends by the task's rules
(:meth:`~ctr_oct_env.tasks.PositioningTask.tracked_end_reason`: ``"reached"`` and ``"lost"``),
after ``max_iterations`` commands, or on a fault, always with a reason (:data:`END_REASONS`),
and then sends STOP.

The rules that make it safe on UDP:

- a measurement is used once and only if it is **fresh**: newer (frame number) than every one
  seen before (duplicates and reordered ones are dropped), acquired after the last commanded
  move settled (``t_frame ≥ t_settled`` of the last ACK, the bench clock), and not older than
  ``max_age_ms`` on arrival;
- with no fresh measurement ``measurement_timeout_ms`` after a move, it **holds still** (a CMD
  with the HOLD flag: zero action) and again every ``measurement_timeout_ms``; after
  ``max_silence_ms`` it ends with ``"measurement_timeout"``;
- every command is computed from the last *acknowledged* joints and passes
  :func:`~ctr_oct_env.actuators.limit_command` (velocity, then joint limits) before it is sent;
  :func:`~ctr_oct_env.actuators.command_allowed` checks it once more;
- a command is absolute and carries a ``cmd_id``, so a resend or a duplicate moves nothing twice.
"""

from __future__ import annotations

import secrets
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np
from pydantic import Field

from ctr_oct_env.actuators import command_allowed, limit_command, step_limits
from ctr_oct_env.bridge.episode import END_REASONS, BridgeEpisode, IterationRecord, Measurement
from ctr_oct_env.bridge.faults import FaultConfig
from ctr_oct_env.bridge.frames import FrameAssembler
from ctr_oct_env.bridge.protocol import (
    Ack,
    AckStatus,
    Command,
    MsgType,
    Packet,
    Role,
    Start,
    State,
    Status,
    Stop,
    Tip,
)
from ctr_oct_env.bridge.transport import DEFAULT_HOST, Address, Endpoint, bench_time_us, udp_url
from ctr_oct_env.config import StrictModel
from ctr_oct_env.envs import EnvConfig
from ctr_oct_env.envs.base import (  # noqa: F401 (joint_target, paper_joints re-exported)
    joint_target,
    paper_joints,
    scaled_joints,
)
from ctr_oct_env.registration import MAX_EPISODE_STEPS, PLANE_IDS, VOLUME_IDS, env_class
from ctr_oct_env.tasks import PositioningTask, is_failure


def bench_ids() -> list[str]:
    """The ids whose observations the bridge builds (their env class has ``observe_tracker``)."""
    return [i for i in PLANE_IDS + VOLUME_IDS if hasattr(env_class(i), "observe_tracker")]


class ControllerConfig(StrictModel):
    """Timeouts and limits of the controller node (ms)."""

    measurement_timeout_ms: float = Field(150.0, gt=0, description="then hold still, ms")
    max_silence_ms: float = Field(2000.0, gt=0, description="then end the episode, ms")
    max_age_ms: float = Field(500.0, ge=0, description="older measurements are stale; 0: off")
    ack_timeout_ms: float = Field(100.0, gt=0, description="resend an unacknowledged CMD, ms")
    max_resends: int = Field(10, ge=0, description="of one CMD, then robot_timeout")
    retry_ms: float = Field(100.0, gt=0, description="START / STOP resend period, ms")
    start_timeout_ms: float = Field(5000.0, gt=0, description="then bench_unavailable, ms")
    stop_timeout_ms: float = Field(1000.0, gt=0, description="STOP resent until then, ms")
    max_iterations: int = Field(MAX_EPISODE_STEPS, ge=1, description="commands per episode")


class Controller:
    """Runs episodes of ``policy`` on the bench at ``robot`` and ``imaging`` (UDP addresses).

    ``env_id`` says which env's observations the policy reads; ``config`` is the env config the
    bench matches (image geometry, task, action scaling, robot and stage limits).
    """

    def __init__(
        self,
        policy: Any,
        env_id: str,
        config: EnvConfig,
        robot: Address,
        imaging: Address,
        settings: ControllerConfig | None = None,
        faults: FaultConfig | None = None,
        host: str = DEFAULT_HOST,
        on_record: Callable[[IterationRecord], None] | None = None,
    ) -> None:
        known = bench_ids()
        if env_id not in known:
            raise ValueError(f"the bridge builds observations of {known}, not {env_id!r}")
        self.policy = policy
        self.env_class = env_class(env_id)
        self.config = config
        self.settings = settings or ControllerConfig()
        self.task = PositioningTask(config.task, config.sim.imaging)
        self.volume = self.task.volume  # a C-scan bench: targets and tips have z (m)
        self.joints = scaled_joints(config, self.task)
        self.max_step = step_limits(config.sim.actuators, config.sim.robot.n_tubes)
        self.nodes = {Role.ROBOT: robot, Role.IMAGING: imaging}
        self.endpoint = Endpoint(host, 0, faults)
        self.session = secrets.randbelow(2**32 - 1) + 1
        self.on_record = on_record
        self._episodes: set[int] = set()

    def run_episode(self, episode: int, target_px: Any) -> BridgeEpisode:
        """One episode toward ``target_px`` (x, y px; a volume's x, y px and z m);
        ``episode`` is new in this session."""
        target = np.asarray(target_px, dtype=np.float64).reshape(-1)
        n, what = (3, "(x, y px, z m)") if self.volume else (2, "(x, y) px")
        if target.shape != (n,) or not np.all(np.isfinite(target)):
            raise ValueError(f"target must be {n} finite numbers {what}, got {target_px!r}")
        if not 0 <= episode < 2**32 or episode in self._episodes:
            raise ValueError(f"episode {episode} is used or not in 0..2**32-1")
        self._episodes.add(episode)
        return _Run(self, episode, target).execute()

    def stats(self) -> dict[str, int]:
        """The controller socket's datagram counts since it was made (all episodes)."""
        return self.endpoint.stats()

    def close(self) -> None:
        self.endpoint.close()


class _Run:
    """The state of one episode (see the module docstring for the rules)."""

    def __init__(self, ctl: Controller, episode: int, target: np.ndarray) -> None:
        self.ctl, self.s = ctl, ctl.settings
        self.key = (ctl.session, episode)
        self.target = target
        self.counts: Counter[str] = Counter()
        self.status: dict[Role, Status] = {}
        shape = None if ctl.volume else ctl.config.sim.imaging.shape  # a volume's: per SCAN
        self.frames = FrameAssembler(shape) if ctl.env_class.observes_image else None
        self.candidate: Measurement | None = None
        self.newest_frame = 0
        self.cmd_id = 0
        self.moves = 0  # commands computed from a measurement (the env's steps)
        self.pending: int | None = None  # cmd_id awaiting its ACK
        self.ack: Ack | None = None
        self.records: list[IterationRecord] = []
        self.error: str | None = None

    # -- datagrams --
    def send(self, body: Any, role: Role) -> None:
        self.ctl.endpoint.send(body, self.ctl.nodes[role], *self.key)

    def pump(self, timeout_s: float) -> None:
        """Wait up to ``timeout_s`` for datagrams; dispatch all that came."""
        self.ctl.endpoint.wait(timeout_s)
        for packet, _ in self.ctl.endpoint.drain():
            self.dispatch(packet)

    def dispatch(self, packet: Packet) -> None:
        if (packet.session, packet.episode) != self.key:
            self.counts["foreign"] += 1  # another session or episode: not ours
            return
        body = packet.body
        if packet.type is MsgType.STATUS:
            self.status[body.role] = body
        elif packet.type is MsgType.TIP:
            self.on_tip(body)
        elif packet.type is MsgType.FRAME and self.frames is not None:
            if not self.frames.add(body, self.newest_frame):
                self.counts["frame_rows_dropped"] += 1
        elif packet.type is MsgType.SCAN and self.frames is not None:
            if not self.frames.add_scan(body, self.newest_frame):
                self.counts["scans_dropped"] += 1
        elif packet.type is MsgType.ACK:
            if body.cmd_id == self.pending:
                self.ack = body
            else:
                self.counts["acks_other"] += 1  # a duplicate, a hold's, a resend's second
        else:
            self.counts["unexpected"] += 1

    def on_tip(self, tip: Tip) -> None:
        if tip.frame <= self.newest_frame:
            dup = tip.frame == self.newest_frame
            self.counts["tips_duplicate" if dup else "tips_reordered"] += 1
            return
        self.newest_frame = tip.frame
        if self.candidate is not None:
            self.counts["tips_superseded"] += 1
        self.candidate = Measurement(
            tip.frame, tip.t_frame_us, bench_time_us(), np.array([tip.x_px, tip.y_px]),
            tip.score, tip.lost, tracked_z_m=tip.z_m,
        )  # fmt: skip

    # -- the episode --
    def execute(self) -> BridgeEpisode:
        t0 = time.monotonic()
        try:
            reason = self.start() or self.loop()
        except KeyboardInterrupt:
            reason = "interrupted"
        except Exception as err:  # whatever failed here, the bench is stopped and told why
            self.error, reason = f"{type(err).__name__}: {err}", "controller_error"
        stopped = self.stop(reason)
        last = self.records[-1].tracked_error_um if self.records else float("nan")
        counts = dict(self.counts)
        return BridgeEpisode(
            self.key[0], self.key[1], tuple(self.target), reason, self.moves, last,
            self.records, counts, time.monotonic() - t0, stopped, self.error,
        )  # fmt: skip

    def not_in(self, state: State) -> list[Role]:
        """The nodes whose last STATUS is not ``state``."""
        return [r for r in Role if getattr(self.status.get(r), "state", None) is not state]

    def start(self) -> str | None:
        """START both nodes; None once both run (the start pose known), else the end reason."""
        z = float(self.target[2]) if self.ctl.volume else 0.0
        body = Start(tuple(self.target[:2]), images=self.frames is not None, target_z_m=z)
        if not self.handshake(body, State.RUNNING, self.s.start_timeout_ms):
            silent = [f"the {r.name.lower()} node at {udp_url(self.ctl.nodes[r])}"
                      for r in self.not_in(State.RUNNING)]  # fmt: skip
            self.error = (f"no answer to START from {' and '.join(silent)} within "
                          f"{1e-3 * self.s.start_timeout_ms:g} s")  # fmt: skip
            return "bench_unavailable"
        robot = self.status[Role.ROBOT]
        self.q_ref, self.t_ref = robot.q_commanded, robot.t_settled_us
        return None

    def handshake(self, body: Start | Stop, state: State, timeout_ms: float) -> bool:
        """Send ``body`` every ``retry_ms`` to the nodes not in ``state`` until none is left
        (True) or ``timeout_ms`` has passed (False)."""
        now = time.monotonic()
        deadline, next_send = now + 1e-3 * timeout_ms, now
        while True:
            waiting = self.not_in(state)
            now = time.monotonic()
            if not waiting or now >= deadline:
                return not waiting
            if now >= next_send:
                for role in waiting:
                    self.send(body, role)
                next_send = now + 1e-3 * self.s.retry_ms
            self.pump(min(next_send, deadline) - now)

    def loop(self) -> str:
        ctl, s = self.ctl, self.s
        while True:
            iteration = self.moves
            m, holds = self.await_measurement()
            if m is None:
                return "measurement_timeout"
            err_um = ctl.task.error_um(self.tracked(m), self.target)
            norm = float(np.linalg.norm(err_um))
            first = iteration == 0
            reason = None if first else ctl.task.tracked_end_reason(m.lost, norm)
            if reason is None and iteration >= s.max_iterations:
                reason = "max_iterations"
            reward = None if first else float(ctl.task.reward(norm, is_failure(reason)))
            rec = IterationRecord(
                iteration, m.frame, m.t_frame_us, self.t_ref,
                1e-3 * (m.received_us - m.t_frame_us), *m.tracked_px, m.score, m.lost, norm,
                reward, reason, holds=holds, tracked_z_m=m.tracked_z_m,
            )  # fmt: skip
            self.records.append(rec)
            if reason is None:
                reason = self.act(m, err_um, first, rec)
            if ctl.on_record is not None:
                ctl.on_record(rec)
            if reason is not None:
                return reason

    def act(
        self, m: Measurement, err_um: np.ndarray, first: bool, rec: IterationRecord
    ) -> str | None:
        """Observation → policy → limited command → ACK; the end reason if it fails."""
        ctl = self.ctl
        try:
            action, _ = ctl.policy.predict(
                self.observation(m, err_um), episode_start=np.array([first]), deterministic=True
            )
            q_target = ctl.joints.q(ctl.joints.command(ctl.joints.u(self.q_ref), action))
        except Exception as err:  # the policy's fault, reported: the stages stay where they are
            self.error = f"{type(err).__name__}: {err}"
            return "policy_error"
        q_cmd, limited = limit_command(ctl.config.sim.robot, self.q_ref, q_target, ctl.max_step)
        if not command_allowed(ctl.config.sim.robot, self.q_ref, q_cmd, ctl.max_step):
            raise RuntimeError(f"refused to send a command outside the limits: {q_cmd.tolist()}")
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(-1), -1.0, 1.0)
        inputs = ctl.joints.u(q_cmd)
        rec.action, rec.inputs = tuple(map(float, a)), tuple(map(float, inputs))
        if not ctl.volume:  # the plane's two inputs by name, (α3, ρ)
            rec.action_alpha3, rec.action_rho = rec.action
            rec.alpha3_rad, rec.rho_m = rec.inputs
        rec.limited = bool(np.any(limited))
        self.counts["commands_limited"] += int(rec.limited)
        self.moves += 1
        return self.command(Command(self.next_id(), q_cmd), rec)

    def tracked(self, m: Measurement) -> np.ndarray:
        """The tracked tip as the task reads it: (x, y) px, in a volume [x_px, y_px, z_m]."""
        return m.tracked if self.ctl.volume else m.tracked_px

    def observation(self, m: Measurement, err_um: np.ndarray) -> Any:
        ctl = self.ctl
        return ctl.env_class.observe_tracker(ctl.task, ctl.config, self.tracked(m), self.target,
                                             err_um, m.score, m.image)

    def next_id(self) -> int:
        self.cmd_id += 1
        return self.cmd_id

    def command(self, cmd: Command, rec: IterationRecord) -> str | None:
        """Send ``cmd`` until its ACK (resends keep its ``cmd_id``); the end reason if none."""
        self.pending, self.ack = cmd.cmd_id, None
        for attempt in range(self.s.max_resends + 1):
            self.send(cmd, Role.ROBOT)
            self.counts["commands_sent"] += 1
            deadline = time.monotonic() + 1e-3 * self.s.ack_timeout_ms
            while self.ack is None and time.monotonic() < deadline:
                self.pump(deadline - time.monotonic())
            if self.ack is not None:
                break
            rec.resends = attempt + 1
            self.counts["resends"] += 1
        ack, self.pending = self.ack, None
        if ack is None:
            return "robot_timeout"
        if ack.status not in (AckStatus.EXECUTED, AckStatus.REPEATED):
            self.counts[f"ack_{ack.status.name.lower()}"] += 1
            return "robot_fault" if ack.status is AckStatus.FAULT else "robot_refused"
        self.q_ref, self.t_ref = ack.q_commanded, ack.t_settled_us
        return None

    def await_measurement(self) -> tuple[Measurement | None, int]:
        """The next fresh measurement, holding still while none comes; (None, holds) if silent."""
        s = self.s
        t0 = time.monotonic()
        last_hold, holds = t0, 0
        while True:
            m = self.take_fresh()
            if m is not None:
                return m, holds
            now = time.monotonic()
            if now - t0 >= 1e-3 * s.max_silence_ms:
                return None, holds
            if now - last_hold >= 1e-3 * s.measurement_timeout_ms:
                self.send(Command(self.next_id(), self.q_ref, hold=True), Role.ROBOT)
                self.counts["holds"] += 1
                last_hold, holds = now, holds + 1
            wake = min(t0 + 1e-3 * s.max_silence_ms, last_hold + 1e-3 * s.measurement_timeout_ms)
            self.pump(wake - now)

    def take_fresh(self) -> Measurement | None:
        """The newest unused measurement if it is fresh (stale ones are dropped, counted)."""
        m = self.candidate
        if m is None:
            return None
        too_old = self.s.max_age_ms and m.received_us - m.t_frame_us > 1e3 * self.s.max_age_ms
        if m.t_frame_us < self.t_ref or too_old:
            self.counts["tips_stale"] += 1
            self.candidate = None
            return None
        if self.frames is not None:
            image = self.frames.complete(m.frame)
            if image is None:
                return None  # its rows may still come; a newer TIP replaces it
            m = replace(m, image=image)
        self.candidate = None
        self.counts["tips_used"] += 1
        return m

    def stop(self, reason: str) -> bool:
        """STOP both nodes (resent until each confirms or ``stop_timeout_ms``); True if both did."""
        for role in Role:
            self.status.pop(role, None)
        return self.handshake(Stop(END_REASONS[reason]), State.STOPPED, self.s.stop_timeout_ms)
