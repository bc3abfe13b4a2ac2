"""Dry-run link: stands in for :class:`~softwrist_rig.link.RigLink` without a serial port."""

from __future__ import annotations

import time
from collections.abc import Callable

from . import protocol as P
from .link import RigNakError

__all__ = ["NullLink"]


class NullLink:
    """Stands in for :class:`~softwrist_rig.link.RigLink` without a serial port (dry run).

    Every frame that would have been sent is encoded (same bytes as on the wire) and appended
    to :attr:`sent` as ``(time.monotonic(), command name, payload tuple, wire bytes)``.
    """

    def __init__(
        self, soft_limit: int = P.ABS_LIMIT_STEPS, clock: Callable[[], float] = time.monotonic
    ):
        self.sent: list[tuple[float, str, tuple, bytes]] = []
        self.info = P.HelloInfo(P.PROTOCOL_VERSION, (0, 0, 0), "NULL", 3000, soft_limit)
        self._seq = 0
        self._clock = clock
        self.closed = False
        lim = self.info.soft_limit_steps
        self._limits = ((-lim,) * P.N_MOTORS, (lim,) * P.N_MOTORS)
        self._positions = (0,) * P.N_MOTORS
        self._pending: P.Status | RigNakError | None = None

    def _record(self, name: str, frame: P.Frame, payload: tuple = ()) -> None:
        self._seq = (self._seq + 1) & 0xFF
        self.sent.append((self._clock(), name, payload, P.encode(frame)))

    def handshake(self, total_timeout: float = 0.0) -> P.HelloInfo:
        self._record("HELLO", P.hello(self._seq))
        return self.info

    def set_targets(self, targets) -> P.Status:
        """Record the frame; the status says every motor is already at its target."""
        t = tuple(int(v) for v in targets)
        lo, hi = self._limits
        for i, v in enumerate(t):
            if not lo[i] <= v <= hi[i]:
                raise RigNakError(P.Nak(P.Command.SET_TARGETS, P.NakCode.SOFT_LIMIT, i))
        self._record("SET_TARGETS", P.set_targets(self._seq, t), t)
        self._positions = t
        return self._status()

    def status(self) -> P.Status:
        self._record("STATUS", P.status_request(self._seq))
        return self._status()

    def send_targets(self, targets) -> None:
        """Pipelined :meth:`set_targets` (as `RigLink.send_targets`): recorded now; the status,
        or the refusal, comes with the next :meth:`collect`."""
        try:
            reply: P.Status | RigNakError = self.set_targets(targets)
        except RigNakError as e:
            reply = e
        self._pending = reply

    def send_status_request(self) -> None:
        self._pending = self.status()

    def poll(self) -> P.Status | None:
        return self._pending if isinstance(self._pending, P.Status) else None

    def collect(self, retries: int | None = None) -> P.Status | None:
        reply, self._pending = self._pending, None
        if isinstance(reply, RigNakError):
            raise reply
        return reply

    @property
    def pending(self) -> bool:
        return self._pending is not None

    def _status(self) -> P.Status:
        flags = P.StatusFlag.READY | P.StatusFlag.ZEROED | P.StatusFlag.LIMITS
        ms = int(1000 * self._clock()) & 0xFFFFFFFF
        p = self._positions
        return P.Status((p[0], p[1], p[2], p[3]), flags, P.FaultCode.NONE, 0xFF, 0, ms)

    def set_limits(self, lo, hi) -> None:
        self._limits = (tuple(int(v) for v in lo), tuple(int(v) for v in hi))
        self._record("SET_LIMITS", P.set_limits(self._seq, *self._limits), self._limits)

    def zero(self) -> None:
        self._record("ZERO", P.zero(self._seq))

    def rearm(self) -> None:
        self._record("REARM", P.rearm(self._seq))

    def stop_heartbeat(self) -> None:
        """Nothing to stop: the dry run has no heartbeat thread."""

    def stop(self) -> None:
        self._record("STOP", P.stop(self._seq))

    def close(self) -> None:
        self.closed = True

    def commands(self, name: str) -> list[tuple]:
        """Payloads of the recorded frames of one command, e.g. ``"SET_TARGETS"``."""
        return [p for _, n, p, _ in self.sent if n == name]
