"""What one episode over the bridge leaves: its end reason, a record per iteration, counts."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ctr_oct_env.bridge.protocol import StopReason

END_REASONS: dict[str, StopReason] = {
    "reached": StopReason.REACHED,  # the task's: tracked error within ξ
    "lost": StopReason.LOST,  # the task's: the tracker lost the tip
    "max_iterations": StopReason.MAX_ITERATIONS,  # the env's time limit
    "measurement_timeout": StopReason.MEASUREMENT_TIMEOUT,
    "robot_timeout": StopReason.ROBOT_TIMEOUT,  # a command never acknowledged
    "robot_fault": StopReason.ROBOT_FAULT,
    "robot_refused": StopReason.ROBOT_REFUSED,  # an ACK other than executed / repeated
    "policy_error": StopReason.POLICY_ERROR,  # predict raised or gave a non-finite action
    "interrupted": StopReason.INTERRUPTED,
    "bench_unavailable": StopReason.BENCH_UNAVAILABLE,  # a node never answered START
    "controller_error": StopReason.CONTROLLER_ERROR,  # this side failed (reported in error)
}


@dataclass(frozen=True)
class Measurement:
    """A TIP the controller acts on (px, bench clock µs), with its B-scan for image policies;
    ``tracked_z_m`` the out-of-plane offset a volume bench tracks (0 on a B-scan bench)."""

    frame: int
    t_frame_us: int
    received_us: int
    tracked_px: np.ndarray
    score: float
    lost: bool
    image: np.ndarray | None = None
    tracked_z_m: float = 0.0

    @property
    def tracked(self) -> np.ndarray:
        """The tracked tip [x_px, y_px, z_m]."""
        return np.append(self.tracked_px, self.tracked_z_m)


@dataclass
class IterationRecord:
    """One measurement acted on (a row of the per-iteration log)."""

    iteration: int  # commands sent before it
    frame: int
    t_frame_us: int  # acquisition, bench clock
    t_settled_us: int  # the last commanded move settled (fresh: t_frame_us ≥ this)
    age_ms: float  # arrival − acquisition
    tracked_x_px: float
    tracked_y_px: float
    score: float
    lost: bool
    tracked_error_um: float
    reward: float | None  # the task's reward of the step that led here (None at the start)
    reason: str | None = None
    action_alpha3: float | None = None  # the policy's action, in [-1, 1] after clipping
    action_rho: float | None = None
    alpha3_rad: float | None = None  # the command sent
    rho_m: float | None = None
    limited: bool = False  # the limits cut the command
    holds: int = 0  # zero commands sent while waiting for this measurement
    resends: int = 0  # of the command sent after it
    tracked_z_m: float = 0.0  # a volume bench's out-of-plane offset (0 on a B-scan bench)
    # every id's: the policy's action (k, clipped to [-1, 1]) and the command sent as the env's
    # inputs (k, rad or m); the alpha3 / rho fields above are the plane's two of them
    action: tuple[float, ...] = ()
    inputs: tuple[float, ...] = ()


@dataclass
class BridgeEpisode:
    """One episode over the bridge: its end, iterations, records and what was dropped."""

    session: int
    episode: int
    target_px: tuple[float, ...]  # (x, y) px; a volume's (x, y) px and z m
    reason: str
    iterations: int  # moves commanded from a measurement (the env's steps)
    final_tracked_error_um: float
    records: list[IterationRecord]
    counts: dict[str, int]  # this episode's: measurements used and dropped, holds, resends
    wall_s: float
    stopped: bool  # both nodes confirmed the STOP
    error: str | None = None  # what a policy_error raised, the nodes a bench_unavailable missed
