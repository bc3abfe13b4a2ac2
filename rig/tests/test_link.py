"""RigLink against the in-process fake firmware: over loop:// and over a real pty."""

import os
import select
import threading
import time

import pytest
import serial

from softwrist_rig import protocol as P
from softwrist_rig.link import (
    FakeFirmware,
    FakeFirmwarePort,
    ProtocolVersionError,
    RigLink,
    RigNakError,
    RigTimeoutError,
)


@pytest.fixture
def port():
    p = FakeFirmwarePort()
    yield p
    p.close()


def armed(port, **kwargs) -> RigLink:
    """A handshaken link whose firmware has its limits (+-ABS_LIMIT) and its zero."""
    link = RigLink(port, **kwargs)
    link.handshake()
    lim = P.ABS_LIMIT_STEPS
    link.set_limits([-lim] * 4, [lim] * 4)
    link.zero()
    return link


def sent_frames(port: FakeFirmwarePort) -> list[P.Frame]:
    return P.Decoder().feed(bytes(port.written))


def test_handshake_and_info(port):
    link = RigLink(port)
    info = link.handshake()
    assert info.protocol_version == P.PROTOCOL_VERSION
    assert info.board_id == "FAKE" and info.firmware_version == (0, 2, 0)
    assert link.info == info
    assert link.status().flags & P.StatusFlag.READY
    # The first byte sent is a lone delimiter that flushes any partial frame in the firmware.
    assert port.written[0] == 0


def test_version_mismatch_in_header_names_both_versions():
    link = RigLink(FakeFirmwarePort(FakeFirmware(protocol_version=1)))
    with pytest.raises(
        ProtocolVersionError, match=r"host softwrist_rig speaks v2.*firmware speaks v1"
    ) as e:
        link.handshake(total_timeout=1.0)
    assert e.value.host_version == 2 and e.value.firmware_version == 1


def test_v1_host_is_refused_cleanly():
    """A v1 host's HELLO reaches v2 firmware: the NAK comes back in the firmware's version with
    BAD_VERSION and detail 2, which a v1 host reports as a version mismatch."""
    fw = FakeFirmware()
    reply = fw.feed(P.encode(P.Frame(P.Command.HELLO, bytes((1,)), 1, version=1)))
    dec = P.Decoder(version=2)
    (nak,) = dec.feed(reply)
    n = P.Nak.from_frame(nak)
    assert n.code == P.NakCode.BAD_VERSION and n.detail == 2 and not fw.ready


class _LyingFirmware(FakeFirmware):
    """Frames in our version, but announces protocol 9 in the HELLO reply payload."""

    def _handle(self, frame):
        if frame.command == P.Command.HELLO:
            return P.HelloInfo(9, (9, 0, 0), "NEW!", 1, 1).to_frame(frame.seq)
        return super()._handle(frame)


def test_version_mismatch_in_hello_payload_refused():
    link = RigLink(FakeFirmwarePort(_LyingFirmware()))
    with pytest.raises(ProtocolVersionError, match="v9"):
        link.handshake(total_timeout=1.0)
    assert link.info is None


def test_set_targets_and_status(port):
    link = armed(port)
    status = link.set_targets([300, -150, 0, 30])
    assert status.zeroed and status.drivers_enabled  # protocol v2: the reply is the status
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline:
        s = link.status()
        if not s.moving:
            break
        time.sleep(0.01)
    assert s.positions == (300, -150, 0, 30)
    assert not s.watchdog_tripped


def test_nak_becomes_exception(port):
    link = RigLink(port)
    with pytest.raises(RigNakError, match="NOT_READY"):
        link.set_targets([1, 2, 3, 4])  # before HELLO
    link.handshake()
    link.set_limits([-10] * 4, [5000] * 4)
    with pytest.raises(RigNakError, match="NOT_ZEROED"):
        link.set_targets([1, 2, 3, 4])  # limits but no zero
    link.zero()
    with pytest.raises(RigNakError, match="SOFT_LIMIT") as e:
        link.set_targets([0, 0, 5001, 0])
    assert e.value.nak.detail == 2
    s = link.status()
    assert s.fault == P.FaultCode.SOFT_LIMIT and s.fault_motor == 2


def test_every_read_times_out(port):
    link = RigLink(port, timeout=0.05, retries=2)
    link.handshake()
    port.drop_replies = True  # firmware went deaf
    t0 = time.monotonic()
    with pytest.raises(RigTimeoutError, match="STATUS"):
        link.status()
    elapsed = time.monotonic() - t0
    assert 0.15 <= elapsed < 0.5  # 3 attempts x 50 ms, never unbounded
    with pytest.raises(RigTimeoutError, match="HELLO"):
        link.handshake(total_timeout=0.2)


def test_resync_after_line_noise(port):
    link = RigLink(port)
    link.handshake()
    port._loop.write(b"\x01\x02\xffnoise\x00\x07")  # garbage ahead of the next reply
    assert link.status().flags & P.StatusFlag.READY
    assert link.decoder.stats.bad_frames >= 1


def test_stale_reply_is_skipped(port):
    link = RigLink(port)
    link.handshake()
    port._loop.write(P.encode(P.ack(200, P.Command.STOP)))  # answer to an old request
    link.stop()
    assert link.stale_replies == 1


def test_heartbeat_rate_limit(port):
    link = RigLink(port, heartbeat_period=0.05)
    link.handshake()
    assert link.heartbeat() is False  # the HELLO just fed the watchdog
    time.sleep(0.06)
    assert link.heartbeat() is True
    assert link.heartbeat() is False
    assert link.heartbeat(force=True) is True
    kinds = [f.command for f in sent_frames(port)]
    assert kinds.count(P.Command.HEARTBEAT) == 2


def test_heartbeat_thread_keeps_watchdog_fed(port):
    link = armed(port)
    link.set_targets([6000, 0, 0, 0])  # 2 s of travel at 3000 steps/s
    link.start_heartbeat()
    time.sleep(0.35)
    s = link.status()
    assert s.moving and not s.watchdog_tripped and link.heartbeat_error is None
    link.stop_heartbeat()
    time.sleep(0.2)  # > 100 ms of silence
    s = link.status()
    assert s.watchdog_tripped and s.fault == P.FaultCode.WATCHDOG and not s.moving
    # the trip latches: new targets are answered with the status and not applied ...
    s2 = link.set_targets([100, 0, 0, 0])
    assert s2.watchdog_tripped and s2.positions == s.positions
    # ... the drivers are released after the hold time, and only REARM clears the trip
    time.sleep(P.HOLD_MS / 1000.0 + 0.05)
    assert not link.status().drivers_enabled
    link.handshake()
    assert link.status().watchdog_tripped  # a new HELLO does not clear it
    link.rearm()
    assert not link.status().watchdog_tripped


def test_close_sends_stop(port):
    link = armed(port)
    link.set_targets([6000, 0, 0, 0])
    link.start_heartbeat()
    link.close()
    assert sent_frames(port)[-1].command == P.Command.STOP
    assert port.firmware.flags & P.StatusFlag.STOPPED
    link.close()  # idempotent


def test_heartbeat_period_must_beat_watchdog(port):
    with pytest.raises(ValueError, match="watchdog"):
        RigLink(port, heartbeat_period=0.2)


def test_over_a_real_pty():
    """Same link over a kernel pty driven by pyserial, fake firmware on the master side."""
    master, slave = os.openpty()
    name = os.ttyname(slave)
    fw = FakeFirmware()
    stop = threading.Event()

    def serve():
        while not stop.is_set():
            ready, _, _ = select.select([master], [], [], 0.01)
            if ready:
                try:
                    data = os.read(master, 256)
                except OSError:
                    return
                reply = fw.feed(data)
                if reply:
                    os.write(master, reply)

    t = threading.Thread(target=serve, daemon=True)
    t.start()
    try:
        link = RigLink.open(name, handshake_timeout=2.0, zero_on_handshake=True)
        assert isinstance(link._port, serial.Serial)
        link.set_limits([-100] * 4, [100] * 4)
        link.set_targets([30, 0, 0, 0])
        time.sleep(0.05)
        assert link.status().positions[0] == 30
        link.close()
        assert fw.flags & P.StatusFlag.STOPPED
    finally:
        stop.set()
        t.join(1.0)
        os.close(master)
        os.close(slave)


def test_rig_modules_stay_free_of_jax_and_softwrist():
    """Every module of the package imports without JAX or softwrist (the hardware path and
    scene included: rig run needs no simulator)."""
    import subprocess
    import sys

    code = (
        "import sys, pkgutil, importlib, softwrist_rig; "
        "[importlib.import_module('softwrist_rig.' + m.name) "
        "for m in pkgutil.iter_modules(softwrist_rig.__path__)]; "
        "bad = [m for m in sys.modules if m.split('.')[0] in ('jax', 'softwrist')]; "
        "assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)
