"""The bench bridge without processes: protocol, fault layer, sockets, the controller's rules.

The controller runs against a scripted bench that replaces its socket (no UDP, no simulator),
so each rule (stale, reordered, duplicate, silent, lost, limits, resends) is exercised alone.
The loop of real processes is ``tests/test_bridge_loop.py``.
"""

from __future__ import annotations

import re
import socket
import time
import zlib
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import ctr_oct_env  # noqa: F401
from ctr_oct_env.actuators import command_allowed, step_limits
from ctr_oct_env.bridge import Controller, ControllerConfig, FaultConfig, joint_target
from ctr_oct_env.bridge import protocol as P
from ctr_oct_env.bridge.faults import FaultyLink
from ctr_oct_env.bridge.frames import FrameAssembler
from ctr_oct_env.bridge.transport import Endpoint, bench_time_us, parse_udp_url
from ctr_oct_env.envs import EnvConfig
from ctr_oct_env.envs.image3d import CScan
from ctr_oct_env.joints import paper_joint_set

ROOT = Path(__file__).resolve().parents[1]
ROBOT, IMAGING = ("127.0.0.1", 1), ("127.0.0.1", 2)


def q6(*values: float) -> np.ndarray:
    return np.array(values, dtype=np.float64)


BODIES = [
    P.Start((250.5, 120.25), images=True),
    P.Start((250.5, 120.25), target_z_m=6e-5),
    P.Stop(P.StopReason.LOST),
    P.Status(P.Role.ROBOT, P.State.RUNNING, 17, 123456789, q6(0, 0, 0, 1e-3, 0.2, 1e-3),
             q6(0, 0, 0, 1.016e-3, 0.19, 1.016e-3)),
    P.Tip(42, 987654321, 301.25, 99.5, 0.93, lost=True),
    P.Tip(43, 987694321, 302.5, 98.25, 0.91, z_m=-4.5e-5),
    P.Frame(7, 5, 500, 350, 100, np.arange(3 * 500, dtype=np.uint8).reshape(3, 500)),
    P.Scan(8, 6, 190, 140, 303, 205, (-2.5e-5, 0.0, 2.5e-5)),
    P.Command(9, q6(0, 0, 0, -2e-4, -0.1, -2e-4), hold=True),
    P.Ack(9, P.AckStatus.REPEATED, (False, True, False, True, False, True), 55,
          q6(0, 0, 0, 1, 2, 1), q6(0, 0, 0, 1.5, 2.5, 1.5)),
]


# the doc's example: frame 42 tracked at (301.25, 99.5) px, score 0.5, session 0xC0FFEE
EXAMPLE = P.encode(P.Tip(42, 2_000_000, 301.25, 99.5, 0.5), seq=7, session=0xC0FFEE, episode=3,
                   t_send_us=2_000_150)  # fmt: skip


def fields_equal(a: object, b: object) -> bool:
    return type(a) is type(b) and all(
        np.array_equal(getattr(a, k), getattr(b, k)) for k in a.__dataclass_fields__
    )


# -- protocol --
@pytest.mark.parametrize("body", BODIES, ids=lambda b: type(b).__name__)
def test_every_message_round_trips_bit_for_bit(body: P.Body) -> None:
    data = P.encode(body, seq=2**32 + 5, session=77, episode=3, t_send_us=2**40)
    packet = P.decode(data)
    assert (packet.seq, packet.session, packet.episode, packet.t_send_us) == (5, 77, 3, 2**40)
    assert fields_equal(packet.body, body)
    assert len(data) == P.HEADER.size + len(body.pack()[1]) + P.CRC.size
    assert P.encode(packet.body, 5, 77, 3, 2**40) == data


def _resign(data: bytes) -> bytes:
    """``data`` with its CRC recomputed (to reach the checks behind the checksum)."""
    return data[: -P.CRC.size] + P.CRC.pack(zlib.crc32(data[: -P.CRC.size]))


def _tip_bytes() -> bytes:
    return P.encode(P.Tip(1, 2, 3.0, 4.0, 0.5), 1, 1, 0, 9)


@pytest.mark.parametrize(
    ("make", "kind"),
    [
        (lambda d: d[:10], "short"),
        (lambda d: b"XXXX" + d[4:], "magic"),
        (lambda d: b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nAccept: */*\r\n\r\n", "magic"),
        (lambda d: _resign(d[:4] + bytes([P.VERSION - 1]) + d[5:]), "version"),  # an old one
        (lambda d: _resign(d[:4] + bytes([P.VERSION + 1]) + d[5:]), "version"),  # a newer one
        (lambda d: d[:-1] + bytes([d[-1] ^ 1]), "crc"),
        (lambda d: d[:30] + bytes([d[30] ^ 4]) + d[31:], "crc"),
        (lambda d: _resign(d[:5] + bytes([99]) + d[6:]), "type"),
        (lambda d: _resign(d[:-P.CRC.size] + b"\0" + d[-P.CRC.size:]), "length"),
        (lambda d: _resign(P.encode(P.Tip(1, 2, float("nan"), 4.0, 0.5), 1, 1, 0, 9)), "value"),
        (lambda d: P.encode(P.Command(1, q6(0, 0, 0, 0, np.inf, 0)), 1, 1, 0, 9), "value"),
        (lambda d: _resign(P.encode(P.Stop(P.StopReason.LOST), 1, 1, 0, 9)[:28] + b"\xee\0\0\0"
                           + b"\0" * 4), "value"),
        (lambda d: P.encode(P.Frame(1, 2, 500, 350, 300, np.zeros((60, 500), np.uint8)),
                            1, 1, 0, 9), "value"),  # rows past the image
        (lambda d: P.encode(P.Scan(1, 2, 5, 5, 5, 9, (0.0,)), 1, 1, 0, 9), "value"),  # no width
        (lambda d: _resign(P.encode(P.Scan(1, 2, 0, 0, 5, 9, (0.0, 1e-5)), 1, 1, 0, 9)[:-12]
                           + bytes(4)), "length"),  # two offsets announced, one sent
        (lambda d: P.encode(P.Scan(1, 2, 0, 0, 5, 9, (np.nan,)), 1, 1, 0, 9), "value"),
    ],
)
def test_malformed_foreign_and_other_versions_are_rejected_by_kind(
    make: Callable[[bytes], bytes], kind: str
) -> None:
    with pytest.raises(P.ProtocolError) as err:
        P.decode(make(_tip_bytes()))
    assert err.value.kind == kind


def test_random_bytes_never_raise_anything_but_protocol_errors() -> None:
    rng = np.random.default_rng(0)
    good = [P.encode(b, 1, 2, 3, 4) for b in BODIES]
    for _ in range(3000):
        data = bytearray(good[rng.integers(len(good))])
        for _ in range(rng.integers(1, 4)):
            data[rng.integers(len(data))] = rng.integers(256)
        data = bytes(data[: rng.integers(len(data) + 1)])
        try:
            P.decode(data)
        except P.ProtocolError as err:
            assert err.kind in P.ProtocolError.KINDS


def test_the_document_gives_every_layout_and_a_checkable_example() -> None:
    doc = (ROOT / "docs" / "bridge.md").read_text()
    assert f"`{P.HEADER.format}`" in doc and f"`{P.CRC.format}`" in doc
    for cls in P.MESSAGES.values():
        assert f"`{cls.LAYOUT.format}`" in doc, cls.__name__
        assert f"| {int(cls.TYPE)} | {cls.TYPE.name} |" in doc, cls.TYPE.name
    for enum in (P.AckStatus, P.StopReason, P.Role, P.State):
        for member in enum:
            assert f"{int(member)} `{member.name}`" in doc, (enum.__name__, member.name)
    example = re.search(r"<!-- example datagram -->\n```\n(.*?)```", doc, re.S)
    assert example, "docs/bridge.md has no example datagram"
    assert bytes.fromhex(example.group(1)) == EXAMPLE, EXAMPLE.hex(" ")


# -- fault layer --
def _link(config: FaultConfig) -> tuple[FaultyLink, list[tuple[float, bytes]]]:
    out: list[tuple[float, bytes]] = []
    return FaultyLink(lambda d, a: out.append((time.monotonic(), d)), config), out


def _offer(link: FaultyLink, n: int, wait_s: float = 0.0) -> None:
    for k in range(n):
        link.send(k.to_bytes(4, "big"), ("127.0.0.1", 9))
    link.flush(wait_s + 1.0)


def test_the_fault_layer_is_seeded_and_drops_at_its_rate() -> None:
    cfg = FaultConfig(loss=0.2, duplicate=0.1, seed=3)
    runs = []
    for _ in range(2):
        link, out = _link(cfg)
        _offer(link, 2000)
        runs.append([d for _, d in out])
    assert runs[0] == runs[1]  # the same datagrams, the same decisions
    c = link.counts
    assert c.offered == 2000 and 300 < c.dropped < 500 and 100 < c.duplicated < 250
    assert len(runs[0]) == 2000 - c.dropped + c.duplicated
    other, out = _link(cfg.replace(seed=4))
    _offer(other, 2000)
    assert [d for _, d in out] != runs[0]


def test_delay_jitter_reorder_and_corruption() -> None:
    link, out = _link(FaultConfig(delay_ms=5, jitter_ms=10, seed=1))
    t0 = time.monotonic()
    _offer(link, 50)
    delays = np.array([t for t, _ in out]) - t0
    assert len(out) == 50 and delays.min() >= 0.005 and delays.max() < 0.5
    order = [int.from_bytes(d, "big") for _, d in out]
    assert order != sorted(order)  # jitter reorders
    link, out = _link(FaultConfig(corrupt=1.0, seed=0))
    data = _tip_bytes()
    link.send(data, ("h", 1))
    (_, bad), = out  # fmt: skip
    assert len(bad) == len(data) and sum(a != b for a, b in zip(bad, data, strict=True)) == 1
    with pytest.raises(P.ProtocolError):
        P.decode(bad)


def test_a_held_datagram_leaves_after_the_next_one() -> None:
    cfg = FaultConfig(reorder=0.5, seed=11)
    link, out = _link(cfg)
    _offer(link, 200)
    order = [int.from_bytes(d, "big") for _, d in out]
    assert sorted(order) == list(range(200)) and order != list(range(200))
    assert link.counts.reordered > 50
    swaps = sum(order[k] > order[k + 1] for k in range(199))  # one per run of held datagrams
    assert swaps >= 0.25 * link.counts.reordered


def test_no_faults_is_a_pass_through() -> None:
    link, out = _link(FaultConfig())
    _offer(link, 10)
    assert [int.from_bytes(d, "big") for _, d in out] == list(range(10))


# -- sockets --
def test_an_endpoint_counts_and_drops_what_is_not_protocol() -> None:
    ep = Endpoint()
    assert ep.address[0] == "127.0.0.1"
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        garbage = [b"", b"hello", b"CTRB" + b"\0" * 40, _tip_bytes()[:-1] + b"\0",
                   _resign(_tip_bytes()[:4] + bytes([0]) + _tip_bytes()[5:])]  # fmt: skip
        for g in [*garbage, _tip_bytes()]:
            raw.sendto(g, ep.address)
        got: list = []
        deadline = time.monotonic() + 5
        while not got and time.monotonic() < deadline:
            ep.wait(0.1)
            got += ep.drain()
        assert len(got) == 1 and got[0][0].body == P.decode(_tip_bytes()).body
        stats = ep.stats()
        assert stats["received"] == 6 and stats["malformed"] == 5
        assert stats["malformed_version"] == 2 and stats["malformed_crc"] == 1
        assert stats["malformed_short"] == 2
    finally:
        raw.close()
        ep.close()


@pytest.mark.parametrize("url", ["http://127.0.0.1:5600", "udp://127.0.0.1", "udp://:5600",
                                 "udp://127.0.0.1:0", "udp://127.0.0.1:70000"])  # fmt: skip
def test_bad_bench_addresses_are_named(url: str) -> None:
    with pytest.raises(ValueError, match=re.escape(repr(url))):
        parse_udp_url(url)


def test_frames_are_gathered_by_number_and_geometry() -> None:
    fa = FrameAssembler((4, 3), kept=2)
    rows = np.arange(12, dtype=np.uint8).reshape(4, 3)
    assert fa.add(P.Frame(5, 0, 3, 4, 2, rows[2:]), newest=5)
    assert fa.complete(5) is None
    assert not fa.add(P.Frame(5, 0, 4, 4, 0, np.zeros((2, 4), np.uint8)), newest=5)
    assert not fa.add(P.Frame(3, 0, 3, 4, 0, rows[:2]), newest=5)  # too old
    assert fa.add(P.Frame(5, 0, 3, 4, 0, rows[:2]), newest=5)
    assert np.array_equal(fa.complete(5), rows)
    assert not fa.add_scan(P.Scan(5, 0, 0, 0, 3, 2, (0.0, 1e-5)), newest=5)  # a plane has none


def test_a_volumes_c_scan_is_gathered_from_its_scan_and_rows_in_any_order() -> None:
    fa = FrameAssembler(None, kept=2)
    stack = np.arange(2 * 3 * 4, dtype=np.uint8).reshape(2, 3, 4)  # 2 slices of 3 × 4 px
    rows = stack.reshape(6, 4)
    scan = P.Scan(5, 0, 10, 20, 14, 23, (-1e-5, 1e-5))
    assert fa.add(P.Frame(5, 0, 4, 6, 3, rows[3:]), newest=5)  # rows before the SCAN
    assert fa.add(P.Frame(5, 0, 4, 6, 0, rows[:3]), newest=5)
    assert fa.complete(5) is None  # the geometry is not known yet
    assert fa.add_scan(scan, newest=5)
    got = fa.complete(5)
    assert np.array_equal(got.stack, stack) and got.roi == (10, 20, 14, 23)
    assert np.array_equal(got.offsets_m, [-1e-5, 1e-5])
    assert fa.add_scan(P.Scan(6, 0, 10, 20, 14, 23, (0.0,)), newest=6)  # SCAN first
    assert not fa.add(P.Frame(6, 0, 4, 6, 0, rows), newest=6)  # rows of another geometry
    assert fa.add(P.Frame(6, 0, 4, 3, 0, rows[:3]), newest=6)
    assert np.array_equal(fa.complete(6).stack, stack[:1])
    assert not fa.add_scan(P.Scan(3, 0, 10, 20, 14, 23, (0.0,)), newest=6)  # too old


# -- the controller against a scripted bench --
class Scripted:
    """Stands in for the controller's socket: a bench that answers from a script.

    ``after_move(bench, cmd)`` returns the batches of packets delivered after a command (one
    batch per ``drain``); by default one fresh TIP that moves with ρ.
    """

    def __init__(self, config: EnvConfig, q_start: np.ndarray, answer: bool = True) -> None:
        self.config, self.q, self.answer = config, np.asarray(q_start, float), answer
        self.batches: list[list[P.Packet]] = []
        self.sent: list[P.Body] = []
        self.frame, self.t_settled, self.key = 0, bench_time_us(), (0, 0)
        self.after_move: Callable[[Scripted, P.Command], list[list[P.Body]]] = Scripted.fresh
        self.ack = True
        self.first_tip = True
        self.settle_offset_us = 0  # ACKs report a settle time this far from now

    # what the controller calls on an Endpoint
    def send(self, body: P.Body, addr: tuple, session: int, episode: int) -> int:
        self.sent.append(body)
        self.key = (session, episode)
        role = P.Role.ROBOT if addr == ROBOT else P.Role.IMAGING
        if isinstance(body, P.Start) and self.answer:
            self.deliver([[P.Status(role, P.State.RUNNING, 1, self.t_settled, self.q, self.q)]])
            if role is P.Role.IMAGING and self.first_tip:
                self.first_tip = False
                self.deliver([[self.tip()]])
        elif isinstance(body, P.Stop) and self.answer:
            self.deliver([[P.Status(role, P.State.STOPPED, 1)]])
        elif isinstance(body, P.Command) and self.ack:
            if not body.hold:
                self.q = body.q_target.copy()
                self.t_settled = bench_time_us() + self.settle_offset_us
            self.deliver([[self.ack_of(body)]])
            self.deliver(self.after_move(self, body))
        return len(self.sent)

    def wait(self, timeout_s: float, others: tuple = ()) -> list:
        if not self.batches:
            time.sleep(max(timeout_s, 0.0))
        return []

    def drain(self) -> list:
        return [(self.packet(b), None) for b in self.batches.pop(0)] if self.batches else []

    def stats(self) -> dict:
        return {}

    def close(self) -> None:
        pass

    # script helpers
    def packet(self, body: P.Body | P.Packet) -> P.Packet:
        return body if isinstance(body, P.Packet) else P.Packet(0, *self.key, 0, body)

    def deliver(self, batches: list[list[P.Body]]) -> None:
        self.batches += [b for b in batches if b]

    def ack_of(self, cmd: P.Command) -> P.Ack:
        return P.Ack(cmd.cmd_id, P.AckStatus.EXECUTED, (False,) * 6, self.t_settled,
                     self.q, self.q)  # fmt: skip

    def tip(self, frame: int | None = None, t_frame: int | None = None, lost: bool = False,
            x: float | None = None) -> P.Tip:  # fmt: skip
        if frame is None:
            self.frame += 1
            frame = self.frame
        x = 200.0 + 1e5 * self.q[-1] if x is None else x
        t = bench_time_us() if t_frame is None else t_frame
        return P.Tip(frame, t, x, 150.0, 0.9, lost)

    @staticmethod
    def fresh(bench: Scripted, cmd: P.Command) -> list[list[P.Body]]:
        return [] if cmd.hold else [[bench.tip()]]

    def commands(self, hold: bool | None = None) -> list[P.Command]:
        return [b for b in self.sent if isinstance(b, P.Command) and hold in (None, b.hold)]


class Recorder:
    """A policy that keeps its observations and answers with a fixed action."""

    def __init__(self, action: tuple[float, float] = (0.0, 0.5)) -> None:
        self.action = np.array(action, dtype=np.float32)
        self.observations: list[np.ndarray] = []

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        self.observations.append(np.asarray(observation))
        return self.action.copy(), None


FAST = ControllerConfig(
    measurement_timeout_ms=20, max_silence_ms=150, ack_timeout_ms=20, max_resends=3,
    retry_ms=10, start_timeout_ms=200, stop_timeout_ms=100, max_iterations=5,
)  # fmt: skip


def run_scripted(
    policy: Recorder | None = None,
    config: EnvConfig | None = None,
    q_start: np.ndarray | None = None,
    settings: ControllerConfig = FAST,
    script: Callable | None = None,
    target: tuple[float, float] = (400.0, 150.0),
    **bench_options: object,
) -> tuple:
    config = config or EnvConfig()
    q0 = config.sim.robot.q_home if q_start is None else q_start
    bench = Scripted(config, q0)
    for k, v in bench_options.items():
        setattr(bench, k, v)
    if script is not None:
        bench.after_move = script
    policy = policy or Recorder()
    ctl = Controller(policy, "CTROCT-Coords-v0", config, ROBOT, IMAGING, settings)
    ctl.endpoint.close()
    ctl.endpoint = bench
    ep = ctl.run_episode(0, target)
    return ep, bench, policy


def test_a_clean_episode_runs_to_its_time_limit_and_stops_both_nodes() -> None:
    ep, bench, policy = run_scripted()
    assert ep.reason == "max_iterations" and ep.iterations == FAST.max_iterations
    assert len(bench.commands()) == FAST.max_iterations == len(policy.observations)
    stops = [b for b in bench.sent if isinstance(b, P.Stop)]
    assert len(stops) == 2 and {s.reason for s in stops} == {P.StopReason.MAX_ITERATIONS}
    assert ep.stopped and ep.records[0].reward is None and ep.records[-1].reward is not None
    frames = [r.frame for r in ep.records]
    assert frames == sorted(set(frames))


def test_stale_reordered_and_duplicate_measurements_are_never_used() -> None:
    def script(bench: Scripted, cmd: P.Command) -> list[list[P.Body]]:
        n = bench.frame
        bench.frame += 3
        before = bench.t_settled - 1  # acquired before the move settled
        return [
            [bench.tip(n + 1, before, x=10.0)],  # stale
            [bench.tip(n + 3), bench.tip(n + 3, x=20.0), bench.tip(n + 2, x=30.0)],
        ]

    ep, _, policy = run_scripted(script=script)
    assert ep.reason == "max_iterations"
    used_x = [(o[0] + 1) * 250 for o in policy.observations[1:]]  # tip x back to px
    assert all(x > 100 for x in used_x)  # never the stale (10), duplicate (20), older (30)
    moves = FAST.max_iterations
    assert ep.counts["tips_stale"] == moves
    assert ep.counts["tips_duplicate"] == moves and ep.counts["tips_reordered"] == moves
    for r in ep.records:
        assert r.t_frame_us >= r.t_settled_us


def test_a_measurement_older_than_max_age_is_stale() -> None:
    def script(bench: Scripted, cmd: P.Command) -> list[list[P.Body]]:
        old = bench_time_us() - 5_000_000  # after the settle, but 5 s old
        return [] if cmd.hold else [[bench.tip(t_frame=old)]]

    ep, _, _ = run_scripted(
        script=script, settings=FAST.replace(max_age_ms=1000), settle_offset_us=-10_000_000
    )
    assert ep.reason == "measurement_timeout" and ep.iterations == 1
    assert ep.counts["tips_stale"] == 1


def test_silence_means_holding_still_then_a_timeout_with_a_reason() -> None:
    ep, bench, _ = run_scripted(script=lambda bench, cmd: [])
    assert ep.reason == "measurement_timeout" and ep.iterations == 1
    moves, holds = bench.commands(hold=False), bench.commands(hold=True)
    assert len(moves) == 1 and len(holds) >= 3
    for h in holds:  # the zero command: the last acknowledged joints, nothing else
        assert np.array_equal(h.q_target, moves[0].q_target)
    assert isinstance(bench.sent[-1], P.Stop)
    assert bench.sent[-1].reason is P.StopReason.MEASUREMENT_TIMEOUT


def test_a_hold_that_brings_a_frame_lets_the_episode_go_on() -> None:
    def script(bench: Scripted, cmd: P.Command) -> list[list[P.Body]]:
        return [[bench.tip()]] if cmd.hold else []  # frames only after holds

    ep, _, _ = run_scripted(script=script)
    assert ep.reason == "max_iterations"
    assert all(r.holds == 1 for r in ep.records[1:])


def test_a_lost_track_stops_at_once() -> None:
    def script(bench: Scripted, cmd: P.Command) -> list[list[P.Body]]:
        return [[bench.tip(lost=len(bench.commands()) == 2)]]

    ep, bench, _ = run_scripted(script=script)
    assert ep.reason == "lost" and ep.iterations == 2 and len(bench.commands()) == 2
    assert ep.records[-1].reward == -EnvConfig().task.failure_penalty
    assert bench.sent[-1].reason is P.StopReason.LOST


def test_reaching_the_target_ends_with_the_tasks_rule() -> None:
    def script(bench: Scripted, cmd: P.Command) -> list[list[P.Body]]:
        return [[bench.tip(x=400.0 + 2.0 / len(bench.commands()))]]

    ep, _, _ = run_scripted(script=script)
    assert ep.reason == "reached" and ep.iterations == 1
    assert ep.records[-1].reward > 9  # the success bonus
    assert ep.final_tracked_error_um <= EnvConfig().task.tolerance_um


@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_commands_never_leave_the_joint_or_velocity_limits(direction: float) -> None:
    cfg = EnvConfig.from_any({
        "joints": {"step": [0.5, 2e-3]},
        "sim": {"actuators": {"max_linear_step_m": 3e-4, "max_rotary_step_rad": 0.02}},
    })  # fmt: skip
    robot = cfg.sim.robot
    lo, hi = robot.task_rho_limits_m()
    task = paper_joint_set(robot)
    q0 = task.q([0.0, (hi if direction > 0 else lo) - direction * 1e-3])
    settings = FAST.replace(max_iterations=12)
    ep, bench, _ = run_scripted(Recorder((direction, direction)), cfg, q0, settings)
    max_step = step_limits(cfg.sim.actuators, robot.n_tubes)
    q_from = q0
    for cmd in bench.commands():
        assert command_allowed(robot, q_from, cmd.q_target, max_step)
        q_from = cmd.q_target
    rho = [task.u(c.q_target)[1] for c in bench.commands()]
    assert rho[-1] == pytest.approx(hi if direction > 0 else lo, abs=1e-12)
    assert all(r.limited for r in ep.records[:-1]) and ep.counts["commands_limited"] == 12


def test_a_policy_that_fails_ends_the_episode_without_moving() -> None:
    ep, bench, _ = run_scripted(Recorder((np.nan, 0.0)))
    assert ep.reason == "policy_error" and "finite" in ep.error
    assert bench.commands() == [] and bench.sent[-1].reason is P.StopReason.POLICY_ERROR


def test_a_failure_on_the_controllers_side_still_stops_the_bench_with_a_reason() -> None:
    def script(bench: Scripted, cmd: P.Command) -> list[list[P.Body]]:
        raise OSError("network is unreachable")

    ep, bench, _ = run_scripted(script=script)
    assert ep.reason == "controller_error" and "network is unreachable" in ep.error
    assert bench.sent[-1].reason is P.StopReason.CONTROLLER_ERROR and ep.stopped


def test_unanswered_commands_are_resent_with_their_id_then_time_out() -> None:
    ep, bench, _ = run_scripted(ack=False)
    assert ep.reason == "robot_timeout"
    ids = {c.cmd_id for c in bench.commands()}
    assert len(bench.commands()) == FAST.max_resends + 1 and ids == {1}


def test_a_lost_ack_costs_one_resend() -> None:
    lost = {"left": 1}

    def script(bench: Scripted, cmd: P.Command) -> list[list[P.Body]]:
        if lost["left"]:
            lost["left"] -= 1
            bench.batches.pop()  # the ACK just queued never arrives
            return []
        return [[bench.tip()]]

    ep, bench, _ = run_scripted(script=script)
    assert ep.reason == "max_iterations" and ep.records[0].resends == 1
    ids = [c.cmd_id for c in bench.commands()]
    assert ids[:2] == [1, 1] and ids[2:] == sorted(set(ids[2:]))


def test_a_silent_bench_is_unavailable() -> None:
    t0 = time.monotonic()
    ep, bench, policy = run_scripted(answer=False)
    assert ep.reason == "bench_unavailable" and not ep.stopped and policy.observations == []
    assert time.monotonic() - t0 < 2.0
    assert sum(isinstance(b, P.Start) for b in bench.sent) >= 4  # resent every retry_ms


def test_packets_of_another_session_are_counted_and_ignored() -> None:
    def script(bench: Scripted, cmd: P.Command) -> list[list[P.Body]]:
        foreign = P.Packet(0, bench.key[0] + 1, bench.key[1], 0, bench.tip(x=10.0))
        return [[foreign], [bench.tip()]]

    ep, _, policy = run_scripted(script=script)
    assert ep.counts["foreign"] == FAST.max_iterations
    assert all((o[0] + 1) * 250 > 100 for o in policy.observations)


def test_the_action_scaling_is_the_envs() -> None:
    env = gym.make("CTROCT-Coords-v0").unwrapped
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(50):
        env._command = rng.normal(size=2) * (0.2, 1e-3)
        action = rng.uniform(-2, 2, size=2).astype(np.float32)
        assert np.array_equal(joint_target(env.config, env._command, action),
                              env._joint_target(action))  # fmt: skip
    for bad in ([np.nan, 0.0], [1.0], [1.0, 2.0, 3.0]):
        with pytest.raises(ValueError, match="2 finite numbers"):
            joint_target(env.config, env._command, bad)
        with pytest.raises(ValueError, match="2 finite numbers"):
            env._joint_target(np.array(bad))


BENCH_IDS = ["CTROCT-Coords-v1", "CTROCT-Goal-v1", "CTROCT-Image-v1", "CTROCT3D-Coords-v1",
             "CTROCT3D-Goal-v1", "CTROCT3D-Image-v1", "CTROCT3D-Image-v2"]


@pytest.mark.parametrize("env_id", BENCH_IDS)
def test_the_bridges_observation_is_the_envs_of_the_same_tracker_outputs(env_id: str) -> None:
    from ctr_oct_env.bridge.controller import bench_ids
    from ctr_oct_env.registration import env_class

    env = gym.make(env_id).unwrapped
    obs, _ = env.reset(seed=3)
    for _ in range(4):
        m = env._last.measurement
        tracked = m.tracked if env.volume else m.tracked_px  # a volume's has its z
        err = env.task.error_um(tracked, env.target)
        image = CScan(m.stack, m.roi, m.offsets_m) if env.volume else m.image  # what comes
        again = env_class(env_id).observe_tracker(env.task, env.config, tracked, env.target,
                                                  err, m.track.score, image)
        for a, b in zip(leaves(obs), leaves(again), strict=True):
            assert np.array_equal(a, b)
        obs, *_ = env.step(env.action_space.sample())
    assert set(bench_ids()) == {f"{i[:-1]}{v}" for i in BENCH_IDS for v in (0, 1)} | {
        "CTROCT3D-Image-v2"}


def leaves(obs):
    """The arrays of an observation (a Dict space's in key order)."""
    return [obs[k] for k in sorted(obs)] if isinstance(obs, dict) else [obs]


def test_the_published_table_has_a_row_per_run_and_sums_the_limit_checks() -> None:
    from collections import Counter

    from ctr_oct_env.bench import bridge as bench

    rows = [{"reason": "reached", "success": True, "final_error_um": 20.0, "iterations": 9},
            {"reason": "lost", "success": False, "final_error_um": 80.0, "iterations": 4}]
    f = {"episodes": 2.0, "first_seed": 1_000_000.0, "wall_clock_s": 12.0}
    for policy in bench.POLICIES:
        f |= bench._figures(f"{policy}_inprocess", rows, None)
        for cond in bench.CONDITIONS:
            counts = Counter(commands=13, outside_limits=0, sent=40, fault_dropped=3, holds=1)
            timed = [{**r, "wall_s": 2.5} for r in rows]
            f |= bench._figures(f"{policy}_{cond}", timed, counts)
    md = bench.publish(f)["bridge_faults"]
    table = [line for line in md.splitlines() if line.startswith("| ")]
    assert len(table) == 1 + len(bench.POLICIES) * (1 + len(bench.CONDITIONS))
    assert "| servo | in-process env | 50 [0, 100] | 50.0 [20.0, 80.0] |" in md
    assert "reached 1, lost 1" in md and "3 of 40" in md and "| 2.5 | 0 of 2 |" in md
    n = 13 * len(bench.POLICIES) * len(bench.CONDITIONS)
    assert f"Commands outside the joint or velocity limits sent: 0 of {n} commands" in md
