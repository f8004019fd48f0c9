"""The bench protocol, version 2: fixed-layout little-endian datagrams (``docs/bridge.md``).

Every datagram is a 28-byte header, a payload whose layout the message type fixes, and a
CRC-32 of both::

    header  <4sBBHIIIQ  magic b"CTRB", version, type, flags, seq, session, episode, t_send_us
    payload             per type (below)
    crc     <I          zlib.crc32(header + payload)

``seq`` counts the sender's datagrams (+1 each, resends included); ``session`` is chosen by the
controller for one run and echoed by the nodes; ``episode`` numbers the episodes of a session;
``t_send_us`` is the sender's bench clock (µs). Joints are [α1, ρ1, α2, ρ2, α3, ρ3] in rad and
m; image coordinates in px (x the column, y the row), and the out-of-plane offset z in m (0 for
a B-scan bench; a C-scan bench's tracker estimates it). Version 2 added z to START and TIP.

:func:`decode` raises :class:`ProtocolError` (with a ``kind`` a node counts) on anything that is
not a well-formed version-2 datagram; it never raises anything else.
"""

from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass, field
from enum import IntEnum
from typing import ClassVar

import numpy as np

MAGIC = b"CTRB"
VERSION = 2  # 2: START and TIP carry the out-of-plane z (a volume bench)
N_JOINTS = 6  # the paper's 3-tube robot
HEADER = struct.Struct("<4sBBHIIIQ")
CRC = struct.Struct("<I")
MAX_DATAGRAM = 65507  # UDP over IPv4
_U32 = 2**32


class MsgType(IntEnum):
    START = 1  # controller → both nodes
    STOP = 2  # controller → both nodes
    STATUS = 3  # node → controller: the answer to START and STOP
    TIP = 4  # imaging → controller: one tracked frame
    FRAME = 5  # imaging → controller: rows of a B-scan (only when START asked for images)
    CMD = 6  # controller → robot: absolute joint targets
    ACK = 7  # robot → controller: the answer to CMD
    SCAN = 8  # imaging → controller: a C-scan's window and slice offsets (its rows: FRAME)


class Role(IntEnum):
    ROBOT = 1
    IMAGING = 2


class State(IntEnum):
    IDLE = 0
    WAITING = 1  # imaging: START received, the start pose not yet there
    RUNNING = 2
    STOPPED = 3


class AckStatus(IntEnum):
    EXECUTED = 0  # moved (or held) as commanded
    REPEATED = 1  # this cmd_id was already executed: not moved again
    REJECTED_LIMITS = 2  # outside the joint limits or above the velocity limit: not moved
    STALE = 3  # older than the last executed cmd_id: not moved
    NOT_RUNNING = 4  # no running episode with this session and episode: not moved
    FAULT = 5  # the robot cannot move (a stage fault; in simulation, no kinematics solution)


class StopReason(IntEnum):
    REACHED = 1
    LOST = 2
    MAX_ITERATIONS = 3
    MEASUREMENT_TIMEOUT = 4
    ROBOT_TIMEOUT = 5
    POLICY_ERROR = 6
    INTERRUPTED = 7
    BENCH_UNAVAILABLE = 8
    ROBOT_FAULT = 9
    ROBOT_REFUSED = 10
    CONTROLLER_ERROR = 11


START_IMAGES = 0x1  # START flag: send FRAME datagrams with every TIP
TIP_LOST = 0x1  # TIP flag: the tracker lost the tip (position = last good estimate)
CMD_HOLD = 0x1  # CMD flag: hold still (q_target is the last acknowledged q_commanded)


class ProtocolError(ValueError):
    """A datagram that is not a well-formed version-2 message; ``kind`` says why."""

    KINDS: ClassVar[tuple[str, ...]] = (
        "short", "magic", "version", "crc", "type", "length", "value"
    )  # fmt: skip

    def __init__(self, kind: str, detail: str) -> None:
        super().__init__(f"{kind}: {detail}")
        self.kind = kind


def _joints(values: np.ndarray | tuple[float, ...]) -> np.ndarray:
    q = np.asarray(values, dtype=np.float64).reshape(-1)
    if q.shape != (N_JOINTS,):
        raise ValueError(f"joints must be {N_JOINTS} values [α1, ρ1, ..., ρ3], got {q.shape}")
    return q


def _finite(name: str, *values: float) -> None:
    if not all(math.isfinite(v) for v in values):
        raise ProtocolError("value", f"{name} must be finite, got {values}")


def _enum(cls: type[IntEnum], value: int) -> IntEnum:
    try:
        return cls(value)
    except ValueError:
        raise ProtocolError("value", f"{cls.__name__} {value} is not defined") from None


@dataclass(frozen=True)
class Start:
    """Start an episode toward ``target_px`` (x, y) and ``target_z_m`` out of the plane (0 on a
    B-scan bench); ``images``: also send FRAME datagrams."""

    TYPE: ClassVar[MsgType] = MsgType.START
    LAYOUT: ClassVar[struct.Struct] = struct.Struct("<ddd")
    target_px: tuple[float, float]
    images: bool = False
    target_z_m: float = 0.0

    def pack(self) -> tuple[int, bytes]:
        flags = START_IMAGES if self.images else 0
        return flags, self.LAYOUT.pack(*self.target_px, self.target_z_m)

    @classmethod
    def unpack(cls, flags: int, payload: bytes) -> Start:
        x, y, z = cls.LAYOUT.unpack(payload)
        _finite("target", x, y, z)
        return cls((x, y), bool(flags & START_IMAGES), z)


@dataclass(frozen=True)
class Stop:
    """End the episode; the stages hold where they are."""

    TYPE: ClassVar[MsgType] = MsgType.STOP
    LAYOUT: ClassVar[struct.Struct] = struct.Struct("<B3x")
    reason: StopReason

    def pack(self) -> tuple[int, bytes]:
        return 0, self.LAYOUT.pack(int(self.reason))

    @classmethod
    def unpack(cls, flags: int, payload: bytes) -> Stop:
        (reason,) = cls.LAYOUT.unpack(payload)
        return cls(_enum(StopReason, reason))


def _nan_joints() -> np.ndarray:
    return np.full(N_JOINTS, np.nan)


@dataclass(frozen=True)
class Status:
    """A node's state, answering the START or STOP datagram ``answered_seq``.

    The robot fills ``t_settled_us`` (the start pose reached, bench clock, µs) and its joints;
    the imaging node sends 0 and NaN joints.
    """

    TYPE: ClassVar[MsgType] = MsgType.STATUS
    LAYOUT: ClassVar[struct.Struct] = struct.Struct(f"<BB2xIQ{N_JOINTS}d{N_JOINTS}d")
    role: Role
    state: State
    answered_seq: int
    t_settled_us: int = 0
    q_commanded: np.ndarray = field(default_factory=_nan_joints)
    q_measured: np.ndarray = field(default_factory=_nan_joints)

    def pack(self) -> tuple[int, bytes]:
        return 0, self.LAYOUT.pack(
            int(self.role),
            int(self.state),
            self.answered_seq,
            self.t_settled_us,
            *_joints(self.q_commanded),
            *_joints(self.q_measured),
        )

    @classmethod
    def unpack(cls, flags: int, payload: bytes) -> Status:
        role, state, answered, t_settled, *q = cls.LAYOUT.unpack(payload)
        return cls(
            _enum(Role, role),
            _enum(State, state),
            answered,
            t_settled,
            np.array(q[:N_JOINTS]),
            np.array(q[N_JOINTS:]),
        )


@dataclass(frozen=True)
class Tip:
    """One tracked frame (a B-scan, or a C-scan on a volume bench): tip (x, y) px and its
    out-of-plane offset ``z_m`` (0 on a B-scan bench), NCC peak score, lost flag, acquisition
    time (µs)."""

    TYPE: ClassVar[MsgType] = MsgType.TIP
    LAYOUT: ClassVar[struct.Struct] = struct.Struct("<IQdddd")
    frame: int
    t_frame_us: int
    x_px: float
    y_px: float
    score: float
    lost: bool = False
    z_m: float = 0.0

    def pack(self) -> tuple[int, bytes]:
        payload = self.LAYOUT.pack(self.frame, self.t_frame_us, self.x_px, self.y_px, self.z_m,
                                   self.score)  # fmt: skip
        return (TIP_LOST if self.lost else 0), payload

    @classmethod
    def unpack(cls, flags: int, payload: bytes) -> Tip:
        frame, t_frame, x, y, z, score = cls.LAYOUT.unpack(payload)
        _finite("tip", x, y, z, score)
        return cls(frame, t_frame, x, y, score, bool(flags & TIP_LOST), z)


@dataclass(frozen=True)
class Frame:
    """Rows ``row0`` … ``row0 + rows − 1`` of B-scan ``frame`` (uint8, row-major)."""

    TYPE: ClassVar[MsgType] = MsgType.FRAME
    LAYOUT: ClassVar[struct.Struct] = struct.Struct("<IQHHHH")
    frame: int
    t_frame_us: int
    width_px: int
    height_px: int
    row0: int
    pixels: np.ndarray  # (rows, width_px) uint8

    def pack(self) -> tuple[int, bytes]:
        px = np.ascontiguousarray(self.pixels, dtype=np.uint8)
        rows = px.shape[0]
        head = self.LAYOUT.pack(
            self.frame, self.t_frame_us, self.width_px, self.height_px, self.row0, rows
        )
        return 0, head + px.tobytes()

    @classmethod
    def unpack(cls, flags: int, payload: bytes) -> Frame:
        size = cls.LAYOUT.size
        if len(payload) < size:
            raise ProtocolError("length", f"FRAME payload of {len(payload)} bytes < {size}")
        frame, t_frame, width, height, row0, rows = cls.LAYOUT.unpack(payload[:size])
        data = payload[size:]
        if width == 0 or height == 0 or rows == 0 or row0 + rows > height:
            raise ProtocolError("value", f"FRAME rows {row0}+{rows} of a {width}×{height} image")
        if len(data) != rows * width:
            raise ProtocolError("length", f"FRAME carries {len(data)} bytes for {rows}×{width}")
        pixels = np.frombuffer(data, dtype=np.uint8).reshape(rows, width)
        return cls(frame, t_frame, width, height, row0, pixels)


@dataclass(frozen=True)
class Scan:
    """The geometry of C-scan ``frame`` on a volume bench (sent before its FRAME rows when START
    asked for images): the window (x0, y0, x1, y1) px its slices cover and each slice's offset
    from the B-scan plane (m); the FRAME rows are the slices stacked, n × (y1 − y0) rows of
    x1 − x0 bytes."""

    TYPE: ClassVar[MsgType] = MsgType.SCAN
    LAYOUT: ClassVar[struct.Struct] = struct.Struct("<IQHHHHH")
    frame: int
    t_frame_us: int
    x0: int
    y0: int
    x1: int
    y1: int
    offsets_m: tuple[float, ...]

    @property
    def roi(self) -> tuple[int, int, int, int]:
        return self.x0, self.y0, self.x1, self.y1

    @property
    def shape(self) -> tuple[int, int]:
        """The stacked slices' (rows, width) px, as the FRAME datagrams carry them."""
        return len(self.offsets_m) * (self.y1 - self.y0), self.x1 - self.x0

    def pack(self) -> tuple[int, bytes]:
        n = len(self.offsets_m)
        head = self.LAYOUT.pack(self.frame, self.t_frame_us, self.x0, self.y0, self.x1, self.y1,
                                n)  # fmt: skip
        return 0, head + struct.pack(f"<{n}d", *self.offsets_m)

    @classmethod
    def unpack(cls, flags: int, payload: bytes) -> Scan:
        size = cls.LAYOUT.size
        if len(payload) < size:
            raise ProtocolError("length", f"SCAN payload of {len(payload)} bytes < {size}")
        frame, t_frame, x0, y0, x1, y1, n = cls.LAYOUT.unpack(payload[:size])
        if not (x1 > x0 and y1 > y0 and n >= 1):
            raise ProtocolError("value", f"SCAN window ({x0}, {y0}, {x1}, {y1}) of {n} slices")
        if len(payload) - size != 8 * n:
            raise ProtocolError("length", f"SCAN carries {len(payload) - size} bytes for {n} "
                                "offsets")  # fmt: skip
        offsets = struct.unpack(f"<{n}d", payload[size:])
        _finite("scan", *offsets)
        return cls(frame, t_frame, x0, y0, x1, y1, tuple(offsets))


@dataclass(frozen=True)
class Command:
    """Move the stages to absolute joints ``q_target`` (rad, m); ``hold``: stay still."""

    TYPE: ClassVar[MsgType] = MsgType.CMD
    LAYOUT: ClassVar[struct.Struct] = struct.Struct(f"<I{N_JOINTS}d")
    cmd_id: int
    q_target: np.ndarray
    hold: bool = False

    def pack(self) -> tuple[int, bytes]:
        return (CMD_HOLD if self.hold else 0), self.LAYOUT.pack(
            self.cmd_id, *_joints(self.q_target)
        )

    @classmethod
    def unpack(cls, flags: int, payload: bytes) -> Command:
        cmd_id, *q = cls.LAYOUT.unpack(payload)
        _finite("q_target", *q)
        return cls(cmd_id, np.array(q), bool(flags & CMD_HOLD))


@dataclass(frozen=True)
class Ack:
    """The robot's answer to command ``cmd_id``: what it did, when it settled, its joints.

    ``limited`` flags the joints whose move the robot itself cut (a controller that applies
    the limits first never sees one).
    """

    TYPE: ClassVar[MsgType] = MsgType.ACK
    LAYOUT: ClassVar[struct.Struct] = struct.Struct(f"<IBB2xQ{N_JOINTS}d{N_JOINTS}d")
    cmd_id: int
    status: AckStatus
    limited: tuple[bool, ...]
    t_settled_us: int
    q_commanded: np.ndarray
    q_measured: np.ndarray

    def pack(self) -> tuple[int, bytes]:
        mask = sum(1 << j for j, hit in enumerate(self.limited) if hit)
        return 0, self.LAYOUT.pack(
            self.cmd_id,
            int(self.status),
            mask,
            self.t_settled_us,
            *_joints(self.q_commanded),
            *_joints(self.q_measured),
        )

    @classmethod
    def unpack(cls, flags: int, payload: bytes) -> Ack:
        cmd_id, status, mask, t_settled, *q = cls.LAYOUT.unpack(payload)
        _finite("ACK joints", *q)
        limited = tuple(bool(mask >> j & 1) for j in range(N_JOINTS))
        return cls(
            cmd_id,
            _enum(AckStatus, status),
            limited,
            t_settled,
            np.array(q[:N_JOINTS]),
            np.array(q[N_JOINTS:]),
        )


Body = Start | Stop | Status | Tip | Frame | Scan | Command | Ack
MESSAGES: dict[MsgType, type] = {
    cls.TYPE: cls for cls in (Start, Stop, Status, Tip, Frame, Scan, Command, Ack)
}


@dataclass(frozen=True)
class Packet:
    """A decoded datagram: the header fields and the message."""

    seq: int
    session: int
    episode: int
    t_send_us: int
    body: Body

    @property
    def type(self) -> MsgType:
        return self.body.TYPE


def encode(body: Body, seq: int, session: int, episode: int, t_send_us: int) -> bytes:
    """The datagram of ``body`` with these header fields (integers wrap at their widths)."""
    flags, payload = body.pack()
    head = HEADER.pack(
        MAGIC, VERSION, int(body.TYPE), flags, seq % _U32, session % _U32, episode % _U32,
        t_send_us % 2**64,
    )  # fmt: skip
    data = head + payload
    if len(data) + CRC.size > MAX_DATAGRAM:
        raise ValueError(f"{body.TYPE.name} datagram of {len(data) + CRC.size} bytes is too large")
    return data + CRC.pack(zlib.crc32(data))


def decode(data: bytes) -> Packet:
    """The packet in ``data``; raises :class:`ProtocolError` on anything malformed or foreign."""
    if len(data) < HEADER.size + CRC.size:
        raise ProtocolError("short", f"{len(data)} bytes < {HEADER.size + CRC.size}")
    magic, version, mtype, flags, seq, session, episode, t_send = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise ProtocolError("magic", f"{magic!r} is not {MAGIC!r}")
    if version != VERSION:
        raise ProtocolError("version", f"version {version}, this side speaks {VERSION}")
    (crc,) = CRC.unpack_from(data, len(data) - CRC.size)
    if crc != zlib.crc32(data[: -CRC.size]):
        raise ProtocolError("crc", "checksum mismatch")
    try:
        cls = MESSAGES[MsgType(mtype)]
    except ValueError:
        raise ProtocolError("type", f"message type {mtype} is not defined") from None
    payload = data[HEADER.size : -CRC.size]
    if cls not in (Frame, Scan) and len(payload) != cls.LAYOUT.size:
        raise ProtocolError(
            "length", f"{cls.TYPE.name} payload of {len(payload)} bytes, not {cls.LAYOUT.size}"
        )
    return Packet(seq, session, episode, t_send, cls.unpack(flags, payload))
