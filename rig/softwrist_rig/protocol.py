"""Binary serial protocol between the host and the rig firmware (see ``rig/PROTOCOL.md``).

Wire format: every frame is ``COBS(raw) + b"\\x00"``; the zero byte never occurs inside a
COBS-encoded block, so a receiver that lost sync simply waits for the next zero.

Raw frame (before COBS), multi-byte integers little-endian (the AVR's native order)::

    offset  size  field
    0       1     protocol version (PROTOCOL_VERSION)
    1       1     sequence number (host counts up; a reply echoes its request's number)
    2       1     command
    3       1     payload length N (0..MAX_PAYLOAD)
    4       N     payload
    4+N     4     CRC-32 (ISO-HDLC, as zlib.crc32) over bytes 0..4+N-1

This module is pure Python + stdlib: the firmware and the tests build on exactly these rules.
"""

from __future__ import annotations

import contextlib
import enum
import struct
import zlib
from dataclasses import dataclass, field

PROTOCOL_VERSION = 2
MAX_PAYLOAD = 32
HEADER_SIZE = 4
CRC_SIZE = 4
MAX_RAW_FRAME = HEADER_SIZE + MAX_PAYLOAD + CRC_SIZE
# COBS adds one code byte per started run of 254 data bytes; raw frames are < 254 bytes.
MAX_ENCODED_FRAME = MAX_RAW_FRAME + 1
DELIMITER = 0x00
N_MOTORS = 4
# The firmware halts all motors when no valid frame arrived for this long while the drivers
# are on, and latches the trip until REARM.
WATCHDOG_MS = 100
# After a trip or a STOP the motors hold position this long, then the drivers are released.
HOLD_MS = 500
# No SET_LIMITS window may reach beyond +-ABS_LIMIT_STEPS from zero: 2 spool turns at 1/16
# microstepping (6400 steps, 75 mm of tendon on the 6 mm spool), the most the wrist's tendons
# can travel (rig/PROTOCOL.md, "Zero and limits").
ABS_LIMIT_STEPS = 6400


class Command(enum.IntEnum):
    """Command byte. Host requests are < 0x80; firmware replies have the top bit set."""

    HELLO = 0x01
    SET_TARGETS = 0x02
    STOP = 0x03
    STATUS = 0x04
    HEARTBEAT = 0x05
    REARM = 0x06
    SET_LIMITS = 0x07
    ZERO = 0x08
    HELLO_REPLY = 0x81
    STATUS_REPLY = 0x84
    ACK = 0x90
    NAK = 0x91


class StatusFlag(enum.IntFlag):
    """Bits of the ``flags`` byte in STATUS_REPLY."""

    MOVING = 0x01  # at least one motor is not at its target (or still has speed)
    WATCHDOG = 0x02  # host silence tripped the watchdog; latched until REARM
    STOPPED = 0x04  # STOP (or a position-limit halt) stopped the motors; cleared by a move
    FAULT = 0x08  # fault_code is not NONE
    READY = 0x10  # a HELLO has been accepted since reset
    ZEROED = 0x20  # ZERO was accepted since reset: positions count from the slack tendons
    DRIVERS = 0x40  # the stepper drivers are enabled
    LIMITS = 0x80  # SET_LIMITS was accepted since reset


class FaultCode(enum.IntEnum):
    """Latched fault reported in STATUS_REPLY (cleared by REARM; SOFT_LIMIT also by a move)."""

    NONE = 0
    SOFT_LIMIT = 1  # a SET_TARGETS asked for a position outside the soft limits (rejected)
    WATCHDOG = 2  # no valid frame for WATCHDOG_MS: all motors were halted
    POSITION_LIMIT = 3  # a motor was found outside the soft limits: emergency halt


class NakCode(enum.IntEnum):
    """Reason byte in a NAK reply."""

    BAD_VERSION = 1  # request header carried another protocol version
    UNKNOWN_COMMAND = 2
    BAD_LENGTH = 3  # payload length does not match the command
    SOFT_LIMIT = 4  # SET_TARGETS outside the soft limits; detail = motor index
    NOT_READY = 5  # motion command before HELLO and SET_LIMITS, or ZERO before HELLO
    NOT_ZEROED = 6  # SET_TARGETS before ZERO (positions mean nothing after a reset)
    BUSY = 7  # ZERO or SET_LIMITS while a motor moves


# Exact payload length of every command; anything else is rejected by both ends.
PAYLOAD_SIZE: dict[Command, int] = {
    Command.HELLO: 1,
    Command.SET_TARGETS: 4 * N_MOTORS,
    Command.STOP: 0,
    Command.STATUS: 0,
    Command.HEARTBEAT: 0,
    Command.REARM: 0,
    Command.SET_LIMITS: 8 * N_MOTORS,
    Command.ZERO: 0,
    Command.HELLO_REPLY: 14,
    Command.STATUS_REPLY: 4 * N_MOTORS + 9,
    Command.ACK: 1,
    Command.NAK: 3,
}

_HELLO_REPLY = struct.Struct("<BBBB4sHI")
_STATUS_REPLY = struct.Struct("<4iBBBHI")
_TARGETS = struct.Struct("<4i")
_LIMITS = struct.Struct("<8i")
_NAK = struct.Struct("<BBB")
_CRC = struct.Struct("<I")
assert _HELLO_REPLY.size == PAYLOAD_SIZE[Command.HELLO_REPLY]
assert _STATUS_REPLY.size == PAYLOAD_SIZE[Command.STATUS_REPLY]

INT32_MIN, INT32_MAX = -(2**31), 2**31 - 1


def crc32(data: bytes) -> int:
    """CRC-32/ISO-HDLC (reflected poly 0xEDB88320, init and xorout 0xFFFFFFFF).

    Check value: ``crc32(b"123456789") == 0xCBF43926``.
    """
    return zlib.crc32(data) & 0xFFFFFFFF


# ---------------------------------------------------------------------------------------------
# COBS


def cobs_encode(data: bytes) -> bytes:
    """Consistent overhead byte stuffing: the output contains no zero byte."""
    out = bytearray()
    for seg in bytes(data).split(b"\x00"):
        # Each zero-free run becomes blocks of at most 254 bytes; a 0xFF code means "254 bytes,
        # no zero follows", so long runs are split without inventing zeros.
        while len(seg) >= 254:
            out.append(0xFF)
            out += seg[:254]
            seg = seg[254:]
        out.append(len(seg) + 1)
        out += seg
    return bytes(out)


def cobs_decode(data: bytes) -> bytes | None:
    """Inverse of :func:`cobs_encode`; ``None`` if ``data`` is not a valid COBS block."""
    out = bytearray()
    i = 0
    n = len(data)
    if n == 0:
        return None
    while i < n:
        code = data[i]
        if code == 0:
            return None
        end = i + code
        if end > n:
            return None  # the code byte points past the end: truncated or corrupted
        block = data[i + 1 : end]
        if 0 in block:
            return None
        out += block
        i = end
        if code != 0xFF and i < n:
            out.append(0)
    return bytes(out)


# ---------------------------------------------------------------------------------------------
# Frames


@dataclass(frozen=True)
class Frame:
    """One protocol frame. ``command`` may be a :class:`Command` or its integer value."""

    command: int
    payload: bytes = b""
    seq: int = 0
    version: int = PROTOCOL_VERSION

    def __post_init__(self) -> None:
        try:
            cmd = Command(self.command)
        except ValueError:
            raise ValueError(f"unknown command 0x{int(self.command):02x}") from None
        object.__setattr__(self, "command", cmd)
        object.__setattr__(self, "payload", bytes(self.payload))
        if not 0 <= self.seq <= 0xFF:
            raise ValueError(f"sequence number {self.seq} outside 0..255")
        if not 0 <= self.version <= 0xFF:
            raise ValueError(f"protocol version {self.version} outside 0..255")
        expected = PAYLOAD_SIZE[cmd]
        if len(self.payload) != expected:
            raise ValueError(
                f"{cmd.name} payload must be {expected} bytes, got {len(self.payload)}"
            )


def encode_raw(frame: Frame) -> bytes:
    """Header + payload + CRC, before COBS (exposed for tests and the spec)."""
    body = bytes((frame.version, frame.seq, int(frame.command), len(frame.payload)))
    body += frame.payload
    return body + _CRC.pack(crc32(body))


def encode(frame: Frame) -> bytes:
    """Bytes to put on the wire: COBS-encoded raw frame followed by the 0x00 delimiter."""
    return cobs_encode(encode_raw(frame)) + b"\x00"


@dataclass
class DecoderStats:
    """Why chunks between delimiters were rejected (a chunk counts once, first reason)."""

    frames: int = 0
    bad_cobs: int = 0
    too_long: int = 0
    bad_crc: int = 0
    bad_length: int = 0
    bad_version: int = 0
    unknown_command: int = 0

    @property
    def bad_frames(self) -> int:
        return (
            self.bad_cobs
            + self.too_long
            + self.bad_crc
            + self.bad_length
            + self.bad_version
            + self.unknown_command
        )


@dataclass
class Decoder:
    """Incremental frame decoder: ``feed`` any bytes, get the frames completed so far.

    Never raises on garbage. Rejected chunks are counted in :attr:`stats`. A chunk whose CRC is
    right but whose version differs is remembered in :attr:`foreign_version`, so that a link
    can tell "peer speaks another protocol version" apart from "line noise".
    """

    version: int = PROTOCOL_VERSION
    stats: DecoderStats = field(default_factory=DecoderStats)
    foreign_version: int | None = None
    _buf: bytearray = field(default_factory=bytearray, repr=False)
    _overflow: bool = field(default=False, repr=False)

    def reset(self) -> None:
        """Drop any partial frame (e.g. after reopening the port)."""
        self._buf.clear()
        self._overflow = False

    def feed(self, data: bytes) -> list[Frame]:
        frames: list[Frame] = []
        data = bytes(data)
        start = 0
        while start < len(data):
            zero = data.find(b"\x00", start)
            if zero < 0:
                self._append(data[start:])
                break
            self._append(data[start:zero])
            start = zero + 1
            chunk, overflow = bytes(self._buf), self._overflow
            self.reset()
            if overflow:
                self.stats.too_long += 1
            elif chunk:  # back-to-back delimiters are idle fill, not errors
                frame = self._parse(chunk)
                if frame is not None:
                    frames.append(frame)
        return frames

    def _append(self, part: bytes) -> None:
        if self._overflow:
            return
        if len(self._buf) + len(part) > MAX_ENCODED_FRAME:
            # Longer than any legal frame: stop buffering and reject at the next delimiter.
            self._overflow = True
            self._buf.clear()
            return
        self._buf += part

    def _parse(self, chunk: bytes) -> Frame | None:
        raw = cobs_decode(chunk)
        if raw is None:
            self.stats.bad_cobs += 1
            return None
        if len(raw) < HEADER_SIZE + CRC_SIZE:
            self.stats.bad_length += 1
            return None
        body, crc = raw[:-CRC_SIZE], raw[-CRC_SIZE:]
        if crc32(body) != _CRC.unpack(crc)[0]:
            self.stats.bad_crc += 1
            return None
        version, seq, cmd, length = body[0], body[1], body[2], body[3]
        if version != self.version:
            self.stats.bad_version += 1
            self.foreign_version = version
            return None
        try:
            command = Command(cmd)
        except ValueError:
            self.stats.unknown_command += 1
            return None
        payload = body[HEADER_SIZE:]
        if length != len(payload) or length != PAYLOAD_SIZE[command]:
            self.stats.bad_length += 1
            return None
        self.stats.frames += 1
        return Frame(command, payload, seq, version)


# ---------------------------------------------------------------------------------------------
# Payload helpers


def _check_int32(values, what: str) -> tuple[int, ...]:
    vals = tuple(int(v) for v in values)
    if len(vals) != N_MOTORS:
        raise ValueError(f"{what} needs {N_MOTORS} values, got {len(vals)}")
    for i, v in enumerate(vals):
        if not INT32_MIN <= v <= INT32_MAX:
            raise ValueError(f"{what}[{i}] = {v} does not fit in int32")
    return vals


def hello(seq: int, version: int = PROTOCOL_VERSION) -> Frame:
    """Handshake request; the header and the payload both carry the host's version."""
    return Frame(Command.HELLO, bytes((version,)), seq, version)


def set_targets(seq: int, targets) -> Frame:
    return Frame(Command.SET_TARGETS, _TARGETS.pack(*_check_int32(targets, "targets")), seq)


def set_limits(seq: int, lo, hi) -> Frame:
    """Per-motor position window ``lo[i] <= position <= hi[i]`` (steps from zero)."""
    lo, hi = _check_int32(lo, "lo"), _check_int32(hi, "hi")
    pairs = [v for pair in zip(lo, hi) for v in pair]
    return Frame(Command.SET_LIMITS, _LIMITS.pack(*pairs), seq)


def parse_limits(frame: Frame) -> tuple[tuple[int, ...], tuple[int, ...]]:
    _expect(frame, Command.SET_LIMITS)
    v = _LIMITS.unpack(frame.payload)
    return v[0::2], v[1::2]


def rearm(seq: int) -> Frame:
    return Frame(Command.REARM, b"", seq)


def zero(seq: int) -> Frame:
    return Frame(Command.ZERO, b"", seq)


def stop(seq: int) -> Frame:
    return Frame(Command.STOP, b"", seq)


def status_request(seq: int) -> Frame:
    return Frame(Command.STATUS, b"", seq)


def heartbeat(seq: int) -> Frame:
    return Frame(Command.HEARTBEAT, b"", seq)


def ack(seq: int, command: int) -> Frame:
    return Frame(Command.ACK, bytes((int(command),)), seq)


def nak(seq: int, command: int, code: int, detail: int = 0) -> Frame:
    return Frame(Command.NAK, _NAK.pack(int(command), int(code), int(detail)), seq)


def parse_targets(frame: Frame) -> tuple[int, ...]:
    _expect(frame, Command.SET_TARGETS)
    return _TARGETS.unpack(frame.payload)


@dataclass(frozen=True)
class HelloInfo:
    protocol_version: int
    firmware_version: tuple[int, int, int]
    board_id: str
    max_steps_per_s: int
    soft_limit_steps: int

    def to_frame(self, seq: int) -> Frame:
        payload = _HELLO_REPLY.pack(
            self.protocol_version,
            *self.firmware_version,
            self.board_id.encode("ascii").ljust(4, b"\x00")[:4],
            self.max_steps_per_s,
            self.soft_limit_steps,
        )
        return Frame(Command.HELLO_REPLY, payload, seq)

    @classmethod
    def from_frame(cls, frame: Frame) -> HelloInfo:
        _expect(frame, Command.HELLO_REPLY)
        proto, major, minor, patch, board, vmax, limit = _HELLO_REPLY.unpack(frame.payload)
        board_id = board.rstrip(b"\x00").decode("ascii", errors="replace")
        return cls(proto, (major, minor, patch), board_id, vmax, limit)


@dataclass(frozen=True)
class Status:
    positions: tuple[int, int, int, int]
    flags: StatusFlag
    fault: FaultCode | int
    fault_motor: int  # 0..3, or 0xFF when the fault concerns no single motor
    bad_frames: int  # frames the firmware rejected since reset (saturates at 65535)
    uptime_ms: int

    @property
    def moving(self) -> bool:
        return bool(self.flags & StatusFlag.MOVING)

    @property
    def watchdog_tripped(self) -> bool:
        return bool(self.flags & StatusFlag.WATCHDOG)

    @property
    def position_fault(self) -> bool:
        return self.fault == FaultCode.POSITION_LIMIT

    @property
    def zeroed(self) -> bool:
        return bool(self.flags & StatusFlag.ZEROED)

    @property
    def drivers_enabled(self) -> bool:
        return bool(self.flags & StatusFlag.DRIVERS)

    def to_frame(self, seq: int) -> Frame:
        payload = _STATUS_REPLY.pack(
            *_check_int32(self.positions, "positions"),
            int(self.flags),
            int(self.fault),
            self.fault_motor,
            self.bad_frames,
            self.uptime_ms,
        )
        return Frame(Command.STATUS_REPLY, payload, seq)

    @classmethod
    def from_frame(cls, frame: Frame) -> Status:
        _expect(frame, Command.STATUS_REPLY)
        *pos, flags, fault, motor, bad, uptime = _STATUS_REPLY.unpack(frame.payload)
        try:
            fault = FaultCode(fault)
        except ValueError:
            pass  # a newer firmware may report codes we do not know; keep the number
        return cls(tuple(pos), StatusFlag(flags), fault, motor, bad, uptime)


@dataclass(frozen=True)
class Nak:
    command: int
    code: NakCode | int
    detail: int

    @classmethod
    def from_frame(cls, frame: Frame) -> Nak:
        _expect(frame, Command.NAK)
        cmd, code, detail = _NAK.unpack(frame.payload)
        with contextlib.suppress(ValueError):
            code = NakCode(code)
        return cls(cmd, code, detail)

    def describe(self) -> str:
        try:
            cmd = Command(self.command).name
        except ValueError:
            cmd = f"0x{self.command:02x}"
        code = self.code.name if isinstance(self.code, NakCode) else f"code {self.code}"
        return f"firmware refused {cmd}: {code} (detail {self.detail})"


def _expect(frame: Frame, command: Command) -> None:
    if frame.command != command:
        raise ValueError(f"expected a {command.name} frame, got {Command(frame.command).name}")
