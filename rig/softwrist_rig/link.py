"""Host side of the rig serial link: handshake, commands, heartbeat, and a fake firmware.

``RigLink`` works over anything that looks like a pyserial port (``read``, ``write``,
``timeout``): a real USB serial port, the pty of the simavr runner (``softwrist_rig.emulator``),
or :class:`FakeFirmwarePort` around ``serial.serial_for_url("loop://")`` in tests.

Every read is bounded: the port gets a short poll timeout and each request has a deadline,
so no call can block forever.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from . import protocol as P

#: The firmware's default UART rate (rig/firmware/Makefile BAUD; 115200 for the slow build).
DEFAULT_BAUDRATE = 1_000_000
_POLL_S = 0.005  # port read timeout: short so deadlines are honoured closely
P_WATCHDOG_S = P.WATCHDOG_MS / 1000.0


class RigError(RuntimeError):
    """Base class of link errors."""


class RigTimeoutError(RigError, TimeoutError):
    """The firmware did not answer in time."""


class ProtocolVersionError(RigError):
    """Host and firmware speak different protocol versions."""

    def __init__(self, host: int, firmware: int):
        self.host_version = host
        self.firmware_version = firmware
        super().__init__(
            f"protocol version mismatch: host softwrist_rig speaks v{host}, firmware speaks "
            f"v{firmware}; flash the firmware from this softwrist_rig release (rig/firmware) "
            "or install the softwrist_rig matching the firmware"
        )


class RigNakError(RigError):
    """The firmware refused a request (NAK)."""

    def __init__(self, nak: P.Nak):
        self.nak = nak
        super().__init__(nak.describe())


class RigLink:
    """Request/reply link to the rig firmware.

    Parameters
    ----------
    port:
        An open pyserial-like port. Its read timeout is set to a short poll interval.
    timeout:
        Seconds to wait for each reply before resending.
    retries:
        Resends after the first attempt (requests are idempotent: targets are absolute).
    heartbeat_period:
        :meth:`heartbeat` sends a HEARTBEAT only if nothing was sent for this long. Must be
        well below the firmware watchdog (100 ms).
    zero_on_handshake:
        Send ZERO right after a successful handshake.  Only for a rig whose tendons are known
        to be slack at reset: the emulated one (``softwrist_rig.emulator``).  A real rig needs
        the user's confirmation (``RigRuntime(zero_confirmed=True)``).
    """

    def __init__(
        self,
        port,
        *,
        timeout: float = 0.25,
        retries: int = 2,
        heartbeat_period: float = 0.02,
        zero_on_handshake: bool = False,
    ):
        if heartbeat_period >= P_WATCHDOG_S:
            raise ValueError(
                f"heartbeat_period {heartbeat_period}s must be below the firmware watchdog "
                f"({P_WATCHDOG_S}s)"
            )
        self._port = port
        self._port.timeout = _POLL_S
        if getattr(self._port, "write_timeout", None) is None:
            try:
                self._port.write_timeout = timeout
            except (AttributeError, ValueError):
                pass  # ports without write timeouts (loop://) cannot block on write anyway
        self.timeout = timeout
        self.retries = retries
        self.heartbeat_period = heartbeat_period
        self.zero_on_handshake = bool(zero_on_handshake)
        self.decoder = P.Decoder()
        self.info: P.HelloInfo | None = None
        self.stale_replies = 0  # replies that arrived after their request timed out
        #: The newest firmware status (from STATUS or SET_TARGETS replies), ``None`` before one;
        #: a hardware-in-the-loop camera can read the positions here without a second round trip.
        self.last_status: P.Status | None = None
        self._seq = 0
        # a pipelined request: (frame, the replies it expects, its reply once poll() saw it)
        self._pending: (
            tuple[P.Frame, tuple[P.Command, ...], P.Status | RigNakError | None] | None
        ) = None
        self._lock = threading.Lock()
        self._last_tx = 0.0
        self._hb_thread: threading.Thread | None = None
        self._hb_stop = threading.Event()
        self.heartbeat_error: BaseException | None = None
        self._closed = False

    # -- construction -------------------------------------------------------------------------

    @classmethod
    def open(
        cls,
        url: str,
        *,
        baudrate: int = DEFAULT_BAUDRATE,
        handshake_timeout: float = 3.0,
        **kwargs,
    ) -> RigLink:
        """Open ``url`` (device path or pyserial URL) and perform the handshake."""
        import serial  # local import: protocol users need not have pyserial

        port = serial.serial_for_url(url, baudrate=baudrate, timeout=_POLL_S)
        link = cls(port, **kwargs)
        try:
            link.handshake(total_timeout=handshake_timeout)
        except BaseException:
            port.close()
            raise
        return link

    def __enter__(self) -> RigLink:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- commands -----------------------------------------------------------------------------

    def handshake(self, total_timeout: float = 3.0) -> P.HelloInfo:
        """Send HELLO until answered or ``total_timeout`` passes; check the versions.

        The generous total covers boards that reset when the port opens (Uno bootloader).
        """
        # A lone delimiter ends whatever partial frame the firmware buffered before we came.
        self._write(b"\x00")
        with contextlib.suppress(AttributeError, OSError):
            self._port.reset_input_buffer()
        self.decoder.reset()
        self.decoder.foreign_version = None
        deadline = time.monotonic() + total_timeout
        last_error: RigTimeoutError | None = None
        while time.monotonic() < deadline:
            try:
                reply = self._transact(
                    P.hello(self._next_seq()),
                    (P.Command.HELLO_REPLY,),
                    retries=0,
                    check_version=True,
                )
                break
            except RigTimeoutError as e:
                last_error = e
            except RigNakError as e:
                # Same frame version but the HELLO payload named another one.
                if e.nak.code == P.NakCode.BAD_VERSION:
                    raise ProtocolVersionError(P.PROTOCOL_VERSION, e.nak.detail) from e
                raise
        else:
            raise RigTimeoutError(
                f"no HELLO reply within {total_timeout:.2f}s (is the firmware running and the "
                f"baud rate {getattr(self._port, 'baudrate', '?')} right?)"
            ) from last_error
        info = P.HelloInfo.from_frame(reply)
        if info.protocol_version != P.PROTOCOL_VERSION:
            raise ProtocolVersionError(P.PROTOCOL_VERSION, info.protocol_version)
        self.info = info
        if self.zero_on_handshake:
            self.zero()
        return info

    def set_targets(self, targets) -> P.Status:
        """Absolute step targets for the 4 motors; returns the firmware's status in the same
        round trip (protocol v2).  A latched watchdog trip or position fault is *not* applied:
        the returned status says so.  Raises :class:`RigNakError` if refused."""
        reply = self._transact(P.set_targets(self._next_seq(), targets), (P.Command.STATUS_REPLY,))
        self.last_status = P.Status.from_frame(reply)
        return self.last_status

    def send_targets(self, targets) -> None:
        """Pipelined :meth:`set_targets`: send the targets now and return at once; the status
        that answers them comes with the next :meth:`collect` (or, if it has arrived by then,
        :meth:`poll`). A control loop collects it just before it sends its next targets, by
        which time it has arrived, so the round trip no longer adds to the loop's period.
        Raises :class:`RigError` if a reply is still pending."""
        self._send_pending(P.set_targets(self._next_seq(), targets), (P.Command.STATUS_REPLY,))

    def send_status_request(self) -> None:
        """Pipelined :meth:`status`: the request now, its reply at the next :meth:`collect`."""
        self._send_pending(P.status_request(self._next_seq()), (P.Command.STATUS_REPLY,))

    def poll(self) -> P.Status | None:
        """The pending request's status if it has arrived (reads only the bytes already
        waiting, never blocks), else ``None``; :attr:`last_status` is updated when it has."""
        pending = self._pending
        if pending is None:
            return None
        request, expect, got = pending
        if got is not None:  # seen by an earlier poll (a refusal waits for collect)
            return got if isinstance(got, P.Status) else None
        with self._lock:
            waiting = getattr(self._port, "in_waiting", 0) or 0
            if not waiting:
                return None
            for frame in self.decoder.feed(self._port.read(waiting)):
                if not self._answers(frame, request, expect):
                    continue
                if frame.command == P.Command.NAK:
                    self._pending = (request, expect, RigNakError(P.Nak.from_frame(frame)))
                    return None
                self.last_status = P.Status.from_frame(frame)
                self._pending = (request, expect, self.last_status)
                return self.last_status
        return None

    def collect(self, retries: int | None = None) -> P.Status | None:
        """The status answering the request of the last :meth:`send_targets` or
        :meth:`send_status_request`, waiting for it as :meth:`set_targets` does (resent,
        idempotently, after each ``timeout``, up to `retries` times, default ``self.retries``);
        ``None`` when nothing is pending. Raises :class:`RigNakError` when the request was
        refused and :class:`RigTimeoutError` when no reply came."""
        pending, self._pending = self._pending, None
        if pending is None:
            return None
        request, expect, got = pending
        if isinstance(got, RigNakError):
            raise got
        if got is not None:
            return got
        reply = self._transact(request, expect, retries=retries, sent=True)
        self.last_status = P.Status.from_frame(reply)
        return self.last_status

    @property
    def pending(self) -> bool:
        """Whether a pipelined request awaits :meth:`collect`."""
        return self._pending is not None

    def _send_pending(self, request: P.Frame, expect: tuple[P.Command, ...]) -> None:
        if self._pending is not None:
            raise RigError(
                "a pipelined request is still pending: collect() its reply before sending another"
            )
        with self._lock:
            self._write(P.encode(request))
        self._pending = (request, expect, None)

    def set_limits(self, lo, hi) -> None:
        """Per-motor position window (steps from zero), inside +-``info.soft_limit_steps``."""
        self._transact(P.set_limits(self._next_seq(), lo, hi), (P.Command.ACK,))

    def zero(self) -> None:
        """Declare the present motor positions zero: the user confirmed that every tendon is
        just slack (or a homing routine found it).  Refused while a motor moves."""
        self._transact(P.zero(self._next_seq()), (P.Command.ACK,))

    def rearm(self) -> None:
        """Clear a latched watchdog trip or fault: the only way to move again after one."""
        self._transact(P.rearm(self._next_seq()), (P.Command.ACK,))

    def stop(self) -> None:
        """Halt all motors now (targets become the current positions)."""
        self._transact(P.stop(self._next_seq()), (P.Command.ACK,))

    def status(self) -> P.Status:
        reply = self._transact(P.status_request(self._next_seq()), (P.Command.STATUS_REPLY,))
        self.last_status = P.Status.from_frame(reply)
        return self.last_status

    def heartbeat(self, force: bool = False) -> bool:
        """Keep the firmware watchdog fed between requests (set-up phases, tests; the control
        loop feeds it with its own SET_TARGETS or STATUS every tick).

        Sends a HEARTBEAT only when nothing was sent for ``heartbeat_period`` (any frame feeds
        the watchdog). Never blocks on a request in flight: that request feeds it too.
        Returns whether a frame was sent.
        """
        if not force and time.monotonic() - self._last_tx < self.heartbeat_period:
            return False
        if not self._lock.acquire(blocking=False):
            return False
        try:
            self._write(P.encode(P.heartbeat(self._next_seq())))
        finally:
            self._lock.release()
        return True

    def start_heartbeat(self, period: float | None = None) -> None:
        """Background thread calling :meth:`heartbeat` every ``period`` s (default: half of
        ``heartbeat_period``). Errors stop the thread and are kept in ``heartbeat_error``.

        For set-up phases only: :meth:`RigRuntime.run` stops it before its first tick, since a
        thread that keeps feeding the watchdog would hide a stalled control loop."""
        if self._hb_thread is not None:
            return
        period = self.heartbeat_period / 2 if period is None else period
        self._hb_stop.clear()

        def run() -> None:
            while not self._hb_stop.wait(period):
                try:
                    self.heartbeat()
                except BaseException as e:
                    self.heartbeat_error = e
                    return

        self._hb_thread = threading.Thread(target=run, name="rig-heartbeat", daemon=True)
        self._hb_thread.start()

    def stop_heartbeat(self) -> None:
        if self._hb_thread is None:
            return
        self._hb_stop.set()
        self._hb_thread.join(timeout=1.0)
        self._hb_thread = None

    def close(self) -> None:
        """Stop the heartbeat, ask the firmware to STOP (best effort), close the port."""
        if self._closed:
            return
        self._closed = True
        self.stop_heartbeat()
        try:
            self._transact(P.stop(self._next_seq()), (P.Command.ACK,), retries=1)
        except (RigError, OSError, ValueError):
            pass  # the port may already be gone; the firmware watchdog stops the motors then
        except Exception:
            pass
        with contextlib.suppress(Exception):
            self._port.close()

    # -- internals ----------------------------------------------------------------------------

    def _next_seq(self) -> int:
        self._seq = (self._seq + 1) & 0xFF
        return self._seq

    def _write(self, data: bytes) -> None:
        self._port.write(data)
        flush = getattr(self._port, "flush", None)
        if flush is not None:
            flush()
        self._last_tx = time.monotonic()

    def _answers(self, frame: P.Frame, request: P.Frame, expect: tuple[P.Command, ...]) -> bool:
        """Whether `frame` answers `request` (one of `expect`, or a NAK); any other frame is a
        stale reply (to a request that timed out), counted."""
        if frame.seq != request.seq or frame.command not in (*expect, P.Command.NAK):
            self.stale_replies += 1
            return False
        return True

    def _transact(
        self,
        request: P.Frame,
        expect: tuple[P.Command, ...],
        *,
        retries: int | None = None,
        check_version: bool = False,
        sent: bool = False,
    ) -> P.Frame:
        # `sent`: the first attempt's frame is already on the wire (a pipelined request)
        retries = self.retries if retries is None else retries
        wire = P.encode(request)
        with self._lock:
            for attempt in range(retries + 1):
                if attempt > 0 or not sent:
                    self._write(wire)
                deadline = time.monotonic() + self.timeout
                while time.monotonic() < deadline:
                    data = self._port.read(max(1, getattr(self._port, "in_waiting", 0) or 0))
                    if not data:
                        continue
                    for frame in self.decoder.feed(data):
                        if not self._answers(frame, request, expect):
                            continue
                        if frame.command == P.Command.NAK:
                            raise RigNakError(P.Nak.from_frame(frame))
                        return frame
                    if check_version and self.decoder.foreign_version is not None:
                        raise ProtocolVersionError(P.PROTOCOL_VERSION, self.decoder.foreign_version)
        raise RigTimeoutError(
            f"no reply to {P.Command(request.command).name} (seq {request.seq}) within "
            f"{self.timeout:.3f}s x {retries + 1} attempts"
        )


# ---------------------------------------------------------------------------------------------
# In-process fake firmware (same protocol rules as rig/firmware, idealised motion)


@dataclass
class FakeFirmware:
    """Protocol-level model of the firmware (v2 rules of rig/firmware) for host-side tests.

    Motors move at ``max_steps_per_s`` (no acceleration) in wall-clock time.  As the real
    firmware: motion needs HELLO, SET_LIMITS and ZERO; SET_TARGETS is answered with the status;
    the watchdog halts the motors ``watchdog_s`` after the last valid frame while the drivers
    are on and latches until REARM; the drivers are released ``hold_s`` after a trip or STOP.
    """

    protocol_version: int = P.PROTOCOL_VERSION
    firmware_version: tuple[int, int, int] = (0, 2, 0)
    board_id: str = "FAKE"
    max_steps_per_s: int = 3000
    soft_limit: int = P.ABS_LIMIT_STEPS
    watchdog_s: float = P_WATCHDOG_S
    hold_s: float = P.HOLD_MS / 1000.0
    clock: Callable[[], float] = time.monotonic
    ready: bool = False
    zeroed: bool = False
    limits: tuple | None = None
    drivers: bool = False
    positions: list[float] = field(default_factory=lambda: [0.0] * P.N_MOTORS)
    targets: list[int] = field(default_factory=lambda: [0] * P.N_MOTORS)
    flags: P.StatusFlag = P.StatusFlag(0)  # noqa: RUF009 - immutable
    fault: P.FaultCode = P.FaultCode.NONE
    fault_motor: int = 0xFF
    frames_seen: int = 0

    def __post_init__(self) -> None:
        self._decoder = P.Decoder(version=self.protocol_version)
        self._t_motion = self.clock()
        self._last_valid = self.clock()
        self._t0 = self.clock()
        self._release_at: float | None = None

    def feed(self, data: bytes) -> bytes:
        """Bytes from the host in, reply bytes out."""
        self._advance()
        out = bytearray()
        for frame in self._decoder.feed(data):
            self.frames_seen += 1
            self._last_valid = self.clock()
            reply = self._handle(frame)
            if reply is not None:
                out += P.encode(reply)
        if self._decoder.foreign_version is not None:
            # A CRC-valid frame from another protocol version: answer in our own version,
            # as the real firmware does, so the host can name both versions.
            self._decoder.foreign_version = None
            out += P.encode(
                P.Frame(
                    P.Command.NAK,
                    bytes((P.Command.HELLO, P.NakCode.BAD_VERSION, self.protocol_version)),
                    0,
                    self.protocol_version,
                )
            )
        return bytes(out)

    def _moving(self) -> bool:
        return any(round(p) != t for p, t in zip(self.positions, self.targets))

    def _handle(self, frame: P.Frame) -> P.Frame | None:
        cmd, seq = frame.command, frame.seq
        if cmd == P.Command.HELLO:
            if frame.payload[0] != self.protocol_version:
                return P.nak(seq, cmd, P.NakCode.BAD_VERSION, self.protocol_version)
            self.ready = True
            return P.HelloInfo(
                self.protocol_version,
                self.firmware_version,
                self.board_id,
                self.max_steps_per_s,
                self.soft_limit,
            ).to_frame(seq)
        if cmd == P.Command.HEARTBEAT:
            return None
        if cmd == P.Command.STATUS:
            return self.status().to_frame(seq)
        if cmd == P.Command.STOP:
            self._halt(P.StatusFlag.STOPPED)
            return P.ack(seq, cmd)
        if cmd == P.Command.REARM:
            self._clear_latches()
            return P.ack(seq, cmd)
        if cmd == P.Command.SET_LIMITS:
            if self._moving():
                return P.nak(seq, cmd, P.NakCode.BUSY)
            lo, hi = P.parse_limits(frame)
            for i, (a, b) in enumerate(zip(lo, hi)):
                if a > 0 or b < 0 or a < -self.soft_limit or b > self.soft_limit:
                    return P.nak(seq, cmd, P.NakCode.SOFT_LIMIT, i)
            self.limits = (lo, hi)
            return P.ack(seq, cmd)
        if cmd == P.Command.ZERO:
            if not self.ready:
                return P.nak(seq, cmd, P.NakCode.NOT_READY)
            if self._moving():
                return P.nak(seq, cmd, P.NakCode.BUSY)
            self.positions = [0.0] * P.N_MOTORS
            self.targets = [0] * P.N_MOTORS
            self.zeroed = True
            return P.ack(seq, cmd)
        if cmd == P.Command.SET_TARGETS:
            if not self.ready or self.limits is None:
                return P.nak(seq, cmd, P.NakCode.NOT_READY)
            if not self.zeroed:
                return P.nak(seq, cmd, P.NakCode.NOT_ZEROED)
            if self.flags & P.StatusFlag.WATCHDOG or self.fault == P.FaultCode.POSITION_LIMIT:
                return self.status().to_frame(seq)  # latched: not applied
            targets = P.parse_targets(frame)
            lo, hi = self.limits
            for i, t in enumerate(targets):
                if not lo[i] <= t <= hi[i]:
                    self.fault, self.fault_motor = P.FaultCode.SOFT_LIMIT, i
                    return P.nak(seq, cmd, P.NakCode.SOFT_LIMIT, i)
            self.flags &= ~P.StatusFlag.STOPPED
            if self.fault == P.FaultCode.SOFT_LIMIT:
                self.fault, self.fault_motor = P.FaultCode.NONE, 0xFF
            self.targets = list(targets)
            self.drivers, self._release_at = True, None
            return self.status().to_frame(seq)
        return P.nak(seq, cmd, P.NakCode.UNKNOWN_COMMAND)

    def status(self) -> P.Status:
        self._advance()
        flags = self.flags
        if self._moving():
            flags |= P.StatusFlag.MOVING
        if self.fault != P.FaultCode.NONE:
            flags |= P.StatusFlag.FAULT
        for on, bit in (
            (self.ready, P.StatusFlag.READY),
            (self.zeroed, P.StatusFlag.ZEROED),
            (self.drivers, P.StatusFlag.DRIVERS),
            (self.limits is not None, P.StatusFlag.LIMITS),
        ):
            if on:
                flags |= bit
        uptime = int((self.clock() - self._t0) * 1000) & 0xFFFFFFFF
        pos = [round(p) for p in self.positions]
        return P.Status(
            (pos[0], pos[1], pos[2], pos[3]),
            flags,
            self.fault,
            self.fault_motor,
            min(self._decoder.stats.bad_frames, 0xFFFF),
            uptime,
        )

    def _clear_latches(self) -> None:
        self.flags &= ~(P.StatusFlag.WATCHDOG | P.StatusFlag.STOPPED)
        self.fault, self.fault_motor = P.FaultCode.NONE, 0xFF

    def _halt(self, why: P.StatusFlag, at: float | None = None) -> None:
        self.targets = [round(p) for p in self.positions]
        self.positions = [float(t) for t in self.targets]
        self.flags |= why
        if self.drivers and self._release_at is None:
            self._release_at = (self.clock() if at is None else at) + self.hold_s

    def _advance(self) -> None:
        """Integrate motion up to now, stopping at the watchdog trip time if it passed."""
        now = self.clock()
        armed = self.drivers and self._release_at is None
        trip = self._last_valid + self.watchdog_s if armed else math.inf
        end = min(now, trip)
        dt = max(0.0, end - self._t_motion)
        step = self.max_steps_per_s * dt
        for i, (p, t) in enumerate(zip(self.positions, self.targets)):
            if p != t:
                self.positions[i] = min(p + step, t) if t > p else max(p - step, t)
        self._t_motion = max(self._t_motion, end)
        if now >= trip:
            self._halt(P.StatusFlag.WATCHDOG, at=trip)
            self.fault, self.fault_motor = P.FaultCode.WATCHDOG, 0xFF
        if self._release_at is not None and now >= self._release_at:
            self.drivers, self._release_at = False, None


class FakeFirmwarePort:
    """A pyserial-like port whose far end is a :class:`FakeFirmware`.

    Replies travel through ``serial.serial_for_url("loop://")``, so reads honour timeouts
    exactly as pyserial does; writes are handed to the fake firmware.
    """

    def __init__(self, firmware: FakeFirmware | None = None, url: str = "loop://"):
        import serial

        self.firmware = firmware if firmware is not None else FakeFirmware()
        self._loop = serial.serial_for_url(url, timeout=_POLL_S)
        self.written = bytearray()  # everything the host sent, for assertions
        self.baudrate = DEFAULT_BAUDRATE
        self.write_timeout = None
        self.drop_replies = False  # simulate a dead firmware

    @property
    def timeout(self):
        return self._loop.timeout

    @timeout.setter
    def timeout(self, value) -> None:
        self._loop.timeout = value

    @property
    def in_waiting(self) -> int:
        return self._loop.in_waiting

    def write(self, data: bytes) -> int:
        self.written += data
        reply = self.firmware.feed(bytes(data))
        if reply and not self.drop_replies:
            self._loop.write(reply)
        return len(data)

    def read(self, n: int = 1) -> bytes:
        return self._loop.read(n)

    def flush(self) -> None:
        pass

    def reset_input_buffer(self) -> None:
        self._loop.reset_input_buffer()

    def close(self) -> None:
        self._loop.close()

    @property
    def is_open(self) -> bool:
        return self._loop.is_open
