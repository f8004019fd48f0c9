"""The simulated robot node (the paper's computer 1): OWIS stages and kinematics.

It answers START (the episode's start pose, drawn as ``env.reset(seed=config.seed + episode)``
draws it), CMD (absolute joint targets, executed once per ``cmd_id`` in increasing order) and
STOP. It checks every command itself: one outside the joint limits or above the velocity
limit is refused (``REJECTED_LIMITS``) and counted as ``outside_limits``.

The scene it reaches (the fiber pose) goes to the imaging node over a side pipe, the
simulation's stand-in for the physical world: not part of the bench protocol. The side pipe
and the imaging node's frame stamps share a lock, so a B-scan stamped after a move's settle
time shows that move.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from ctr_oct_env.actuators import command_allowed, step_limits
from ctr_oct_env.bridge.node import Key, SimBenchConfig, SimNode
from ctr_oct_env.bridge.protocol import (
    N_JOINTS,
    Ack,
    AckStatus,
    Command,
    MsgType,
    Packet,
    Role,
    State,
)
from ctr_oct_env.bridge.transport import Address, bench_time_us
from ctr_oct_env.joints import JointSet
from ctr_oct_env.kinematics import KinematicsError
from ctr_oct_env.tasks import solver_failure

RENDER_SEED_BOUND = 2**62  # the env draws its render seed from the episode rng here
ROBOT_COUNTS = ("commands", "executed", "holds", "repeated", "stale", "outside_limits")


class RobotNode(SimNode):
    """Stages + kinematics of the :class:`~ctr_oct_env.simulator.Simulator` behind UDP."""

    role = Role.ROBOT

    def __init__(self, config: SimBenchConfig, control: Any, side: Any, lock: Any) -> None:
        super().__init__(config, control, side, lock, config.robot_port, stream=1)
        self.max_step = step_limits(config.env.sim.actuators, self.sim.robot.n_tubes)
        self.joints = JointSet(config.env.joints, self.sim.robot.q_home)  # the env's inputs
        self.half = self.task.input_ranges(self.sim, self.joints)  # its start and target ranges
        self.episode_counts: dict[str, int] = {}
        self.counts.update(dict.fromkeys((*ROBOT_COUNTS, "not_running"), 0))
        self.last_ack: Ack | None = None
        self.t_settled = 0  # bench clock, µs, of the last pose reached

    def handlers(self) -> dict[MsgType, Callable[[Packet, Address], None]]:
        return {MsgType.START: self.on_start, MsgType.STOP: self.on_stop, MsgType.CMD: self.on_cmd}

    # -- START / STOP --
    def on_start(self, packet: Packet, addr: Address) -> None:
        state = self.state_of(packet)
        if state is None:
            if self.running:
                self.finish("restarted")
            body = packet.body
            target = (*body.target_px, body.target_z_m) if self.sim.volume else body.target_px
            self._begin((packet.session, packet.episode), np.asarray(target))
            state = State.RUNNING
        if state is State.RUNNING:
            self._joint_status(addr, packet, state)
        else:
            self.status(addr, packet, state)

    def _begin(self, key: Key, target: np.ndarray) -> None:
        seed = self.config.seed + key[1]
        rng = np.random.default_rng(seed)  # what env.reset(seed=seed) seeds
        sample_rng, surface = None, None
        if self.task.draws_sample_first:  # as the env: the sample first (starts clear its surface)
            sample_rng = copy.deepcopy(rng)
            surface = self.sim.new_episode(rng).sample.surface_px
        q_start, target_drawn = self.task.sample(self.sim, rng, self.joints, self.half, surface)
        rng.integers(RENDER_SEED_BOUND)  # so the imaging side continues the env's stream
        scene = self.sim.reset_stages(q_start, rng)  # the stage scatter seed, as the env draws it
        self.key, self.running, self.fault = key, True, None
        self.seed, self.q_start, self.scenario_target = seed, q_start, target_drawn
        self.target = np.asarray(target, dtype=np.float64)  # the controller's
        self.last_ack, self.episode_counts = None, dict.fromkeys(ROBOT_COUNTS, 0)
        self.t_settled = self._publish("setup", key, scene, rng, sample_rng)
        self.control.send(("started", {"key": key, "seed": seed,
                                       "target_px": target_drawn.tolist()}))

    def _publish(self, kind: str, *payload: Any) -> int:
        """Hand the scene to the imaging side; returns the settle time (bench clock, µs)."""
        with self.lock:
            t = bench_time_us()
            self.side.send((kind, *payload, t))
        return t

    def on_stop(self, packet: Packet, addr: Address) -> None:
        if self.is_current(packet):
            self.finish(f"stop:{packet.body.reason.name.lower()}")
        self.status(addr, packet, State.STOPPED)

    def _joint_status(self, addr: Address, packet: Packet, state: State) -> None:
        act = self.sim.actuators
        self.status(
            addr, packet, state, t_settled_us=self.t_settled,
            q_commanded=act.q_commanded, q_measured=act.q_actual,
        )  # fmt: skip

    # -- CMD --
    def on_cmd(self, packet: Packet, addr: Address) -> None:
        cmd: Command = packet.body
        if not self.is_current(packet):
            self.counts["not_running"] += 1
            ack = self._make_ack(cmd.cmd_id, AckStatus.NOT_RUNNING)
        elif self.last_ack is not None and cmd.cmd_id == self.last_ack.cmd_id:
            self._count("repeated")  # a resend or a duplicate: answered again, not moved again
            ack = self.last_ack
            if ack.status is AckStatus.EXECUTED:
                ack = replace(ack, status=AckStatus.REPEATED)
        elif self.last_ack is not None and cmd.cmd_id < self.last_ack.cmd_id:
            self._count("stale")  # overtaken by a newer command
            ack = self._make_ack(cmd.cmd_id, AckStatus.STALE)
        else:
            self._count("commands")
            ack = self.last_ack = self._execute(cmd)
        self.endpoint.send(ack, addr, packet.session, packet.episode)

    def _execute(self, cmd: Command) -> Ack:
        act = self.sim.actuators
        q_from = act.q_commanded
        q = q_from if cmd.hold else cmd.q_target
        self._count("holds" if cmd.hold else "executed")
        if self.fault is not None:
            return self._make_ack(cmd.cmd_id, AckStatus.FAULT)
        if not command_allowed(self.sim.robot, q_from, q, self.max_step):
            self._count("outside_limits")
            return self._make_ack(cmd.cmd_id, AckStatus.REJECTED_LIMITS)
        try:
            result = self.sim.move_stages(q)
        except KinematicsError as err:  # the simulated world has no pose there
            self.fault = solver_failure(err)
            return self._make_ack(cmd.cmd_id, AckStatus.FAULT)
        assert self.key is not None
        self.t_settled = self._publish("scene", self.key, self.sim.state)
        return self._make_ack(cmd.cmd_id, AckStatus.EXECUTED, tuple(result.limited))

    def _make_ack(
        self, cmd_id: int, status: AckStatus, limited: tuple[bool, ...] = (False,) * N_JOINTS
    ) -> Ack:
        act = self.sim.actuators
        return Ack(cmd_id, status, limited, self.t_settled, act.q_commanded, act.q_actual)

    def _count(self, name: str) -> None:
        self.counts[name] += 1
        self.episode_counts[name] += 1

    def report(self) -> dict[str, Any]:
        """The episode's stage figures and the simulation's truth (not on the protocol)."""
        act = self.sim.actuators
        tip = self.sim.imager.tip_pixel(self.sim.state)  # the true fiber end where it stopped
        error_um = self.task.error_um(tip, self.target)
        return {
            "seed": self.seed,
            "q_start": self.q_start.tolist(),
            "scenario_target_px": self.scenario_target.tolist(),
            "q_commanded": act.q_commanded.tolist(),
            "q_actual": act.q_actual.tolist(),
            "target_px": self.target[:2].tolist(),
            "target": self.target.tolist(),
            "true_tip_px": tip.tolist(),
            "true_error_um": error_um.tolist(),
            "true_error_norm_um": float(np.linalg.norm(error_um)),
            "fault": self.fault,
            **self.episode_counts,
        }
