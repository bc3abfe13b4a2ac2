"""The real firmware, built with avr-gcc and run in simavr (rig/hil/swrig_hil).

Timing claims are checked in *simulated* time from the runner's pin probes: the firmware
toggles D9 on every valid frame (FRAME events) and the runner timestamps every STEP rising
edge (STEPSTOP reports the last one). Simulated time is exact for the firmware whatever speed
the host runs the simulation at.
"""

import time

import pytest
from softwrist_rig import protocol as P
from softwrist_rig.emulator import Emulator
from softwrist_rig.link import RigNakError

pytestmark = pytest.mark.firmware


@pytest.fixture
def emu(firmware_binaries):
    firmware, runner = firmware_binaries
    with Emulator(firmware, runner=runner, realtime=True, limit_s=30) as e:
        yield e


@pytest.fixture
def link(emu):
    link = emu.link(timeout=0.3)
    link.handshake()
    yield link
    link.close()


def pump(link, seconds, until=None):
    """Keep the watchdog fed for ``seconds`` (or until ``until()`` is true), like a runtime."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if until is not None and until():
            return True
        link.heartbeat()
        time.sleep(0.005)
    return until is None


def test_handshake(emu):
    link = emu.link()
    with pytest.raises(RigNakError, match="NOT_READY"):
        link.set_targets([1, 0, 0, 0])  # motion refused before HELLO
    info = link.handshake()
    assert info.protocol_version == P.PROTOCOL_VERSION
    assert info.firmware_version == (0, 1, 0) and info.board_id == "UNO3"
    assert info.max_steps_per_s == 3000 and info.soft_limit_steps == 60000
    s = link.status()
    assert s.flags & P.StatusFlag.READY and not s.moving and s.positions == (0, 0, 0, 0)
    link.close()


def test_set_targets_moves_motors(emu, link):
    targets = (800, -600, 300, 0)
    t0 = time.monotonic()
    link.set_targets(targets)
    state = {}

    def arrived():
        state["s"] = link.status()
        return not state["s"].moving

    assert pump(link, 5.0, until=arrived), "motors did not reach their targets in 5 s"
    s = state["s"]
    assert s.positions == targets and s.fault == P.FaultCode.NONE
    # The pins agree with the firmware's own count (direction from the DIR pins).
    stop = emu.wait_event("STEPSTOP", timeout=2.0, after=t0)
    assert stop.positions == targets
    # Speed limit: 800 steps at <= 3000 steps/s with a ramp take > 800/3000 s simulated.
    start = emu.wait_event("STEPSTART", timeout=0.1, after=t0)
    assert (stop.t_us - start.t_us) * 1e-6 > 800 / 3000


def test_watchdog_stops_motors_within_100ms(emu, link):
    t0 = time.monotonic()
    link.set_targets([20000, -20000, 20000, -20000])  # ~7 s of travel
    pump(link, 0.4)  # heartbeats every ~5-20 ms: must keep it moving
    assert link.status().moving
    t_silent = time.monotonic()
    # Host silence from here on. The runner reports the last step edge once idle.
    stop = emu.wait_event("STEPSTOP", timeout=3.0, after=t0)
    start = emu.wait_event("STEPSTART", timeout=0.1, after=t0)
    frames = [f for f in emu.events_of("FRAME") if f.wall >= t0 and f.t_us <= stop.t_us]
    last_frame = max(frames, key=lambda f: f.t_us)
    latency_ms = (stop.t_us - last_frame.t_us) / 1000.0
    print(f"watchdog: last valid frame -> last step pulse = {latency_ms:.3f} ms (simulated)")
    # Kept moving while fed: stepping lasted well beyond one watchdog period.
    assert (stop.t_us - start.t_us) / 1000.0 > 200.0
    # Stopped within 100 ms of the last valid frame, and not early (it was the watchdog).
    assert 99.0 <= latency_ms <= 100.2
    time.sleep(0.15)  # more silence: nothing may start again on its own
    assert len([e for e in emu.events_of("STEPSTART") if e.wall >= t0]) == 1
    s = link.status()
    assert s.watchdog_tripped and s.fault == P.FaultCode.WATCHDOG and not s.moving
    assert s.positions == stop.positions
    assert time.monotonic() > t_silent
    # A new SET_TARGETS clears the latch and moves again.
    link.set_targets([0, 0, 0, 0])
    s = link.status()
    assert not s.watchdog_tripped and s.fault == P.FaultCode.NONE and s.moving


def test_stop_stops(emu, link):
    t0 = time.monotonic()
    link.set_targets([20000, 20000, -20000, 20000])
    pump(link, 0.3)
    link.stop()
    stop = emu.wait_event("STEPSTOP", timeout=2.0, after=t0)
    # Nothing is sent between STOP and this point, and the runner waits 20 ms of simulated
    # idleness before reporting, so the STOP frame is the last FRAME up to stop + 10 ms.
    stop_frame = max(
        (f for f in emu.events_of("FRAME") if f.wall >= t0 and f.t_us <= stop.t_us + 10_000),
        key=lambda f: f.t_us,
    )
    # Pulses were ~333 us apart at full speed; the last one is at most one 100 us timer tick
    # after the STOP frame was accepted.
    assert -400.0 <= stop.t_us - stop_frame.t_us <= 100.0
    pump(link, 0.2)  # heartbeats must not restart anything
    s = link.status()
    assert s.flags & P.StatusFlag.STOPPED and not s.moving
    assert s.positions == stop.positions and abs(s.positions[0]) > 100
    assert len([e for e in emu.events_of("STEPSTART") if e.wall >= t0]) == 1


def test_soft_limit_refused(emu, link):
    with pytest.raises(RigNakError, match="SOFT_LIMIT") as e:
        link.set_targets([0, 0, 0, 60001])
    assert e.value.nak.detail == 3
    s = link.status()
    assert s.fault == P.FaultCode.SOFT_LIMIT and s.fault_motor == 3 and s.flags & P.StatusFlag.FAULT
    assert not s.moving  # all or nothing: no motor got a new target
    link.set_targets([0, 0, 0, -60000])  # the limit itself is allowed
    assert link.status().fault == P.FaultCode.NONE


def test_garbage_is_counted_and_survived(emu, link):
    emu.port.write(b"\x00\x07\x07\x07junk\xff\x00" + b"\x55" * 100 + b"\x00")
    s = link.status()
    assert s.bad_frames == 2  # the short junk chunk and the over-long one
    assert s.flags & P.StatusFlag.READY


def test_firmware_refuses_other_protocol_versions(emu):
    link = emu.link()
    # Header in v1 but the HELLO payload asks for v2: NAK BAD_VERSION naming the firmware's.
    with pytest.raises(RigNakError, match="BAD_VERSION") as e:
        link._transact(
            P.Frame(P.Command.HELLO, bytes((2,)), 1), (P.Command.HELLO_REPLY,), retries=0
        )
    assert e.value.nak.detail == P.PROTOCOL_VERSION
    # Header in v2: the firmware answers in its own version (v1) so a host can name both.
    emu.port.write(b"\x00" + P.encode(P.Frame(P.Command.HELLO, bytes((2,)), 5, version=2)))
    dec, replies = P.Decoder(), []
    deadline = time.monotonic() + 1.0
    while not replies and time.monotonic() < deadline:
        replies = dec.feed(emu.port.read(64))
    assert [P.Nak.from_frame(f).code for f in replies] == [P.NakCode.BAD_VERSION]
    assert replies[0].seq == 5 and replies[0].version == P.PROTOCOL_VERSION
    s = link.status()
    assert not s.flags & P.StatusFlag.READY and s.bad_frames == 1
