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


LIMIT = 6000  # test window, steps (inside the firmware's ABS_LIMIT 6400)


@pytest.fixture
def link(emu):
    link = emu.link(timeout=0.3)  # the emulator's link zeroes after its handshake
    link.handshake()
    link.set_limits([-LIMIT] * 4, [LIMIT] * 4)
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
    link = emu.link(timeout=1.0, retries=5)
    # The first request may come before the firmware has booted (and be lost): wait until it
    # answers a STATUS (allowed before a handshake) so that the one-shot HELLO below is heard.
    assert not link.status().flags & P.StatusFlag.READY
    with pytest.raises(RigNakError, match="NOT_READY"):
        link.set_targets([1, 0, 0, 0])  # motion refused before HELLO
    info = link.handshake()
    assert info.protocol_version == P.PROTOCOL_VERSION
    assert info.firmware_version == (0, 2, 0) and info.board_id == "UNO3"
    assert info.max_steps_per_s == 3000 and info.soft_limit_steps == P.ABS_LIMIT_STEPS
    s = link.status()
    assert s.flags & P.StatusFlag.READY and not s.moving and s.positions == (0, 0, 0, 0)
    assert s.zeroed and not s.drivers_enabled
    with pytest.raises(RigNakError, match="NOT_READY"):
        link.set_targets([1, 0, 0, 0])  # no limits yet
    with pytest.raises(RigNakError, match="SOFT_LIMIT"):
        link.set_limits([0] * 4, [P.ABS_LIMIT_STEPS + 1, 0, 0, 0])  # beyond the spool's travel
    link.close()


def test_crc_table_is_the_reflected_polynomial():
    """The firmware's PROGMEM CRC table, recomputed here from 0xEDB88320."""
    import re

    from softwrist_rig.emulator import rig_dir

    src = (rig_dir() / "firmware" / "softwrist_fw" / "softwrist_fw.ino").read_text()
    body = re.search(r"crc_table\[256\] PROGMEM = \{(.*?)\};", src, re.DOTALL).group(1)
    table = [int(v.strip().rstrip("UL"), 16) for v in body.split(",") if v.strip()]

    def entry(b):
        for _ in range(8):
            b = (b >> 1) ^ (0xEDB88320 if b & 1 else 0)
        return b

    assert table == [entry(b) for b in range(256)]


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
    link.set_targets([LIMIT, -LIMIT, LIMIT, -LIMIT])  # ~2 s of travel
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
    # The trip latches: SET_TARGETS is answered with the latched status and not applied.
    s = link.set_targets([0, 0, 0, 0])
    assert s.watchdog_tripped and not s.moving and s.positions == stop.positions
    # The drivers are released HOLD_MS after the trip (simulated time).
    off = emu.wait_event(
        "DRIVERS", timeout=2.0, predicate=lambda e: e.values == (0,) and e.t_us > stop.t_us
    )
    hold_ms = (off.t_us - stop.t_us) / 1000.0
    print(f"watchdog: drivers released {hold_ms:.1f} ms after the last step (hold {P.HOLD_MS} ms)")
    assert P.HOLD_MS - 1.0 <= hold_ms <= P.HOLD_MS + 1.0
    link.zero_on_handshake = False
    link.handshake()  # a new HELLO does not clear it
    assert link.status().watchdog_tripped
    link.rearm()  # only REARM does
    s = link.set_targets([0, 0, 0, 0])  # back to zero
    assert not s.watchdog_tripped and s.fault == P.FaultCode.NONE and s.moving


def test_stop_stops(emu, link):
    t0 = time.monotonic()
    link.set_targets([LIMIT, LIMIT, -LIMIT, LIMIT])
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
    assert s.positions == stop.positions and abs(s.positions[0]) > 10
    assert len([e for e in emu.events_of("STEPSTART") if e.wall >= t0]) == 1
    # the end of a run: drivers released HOLD_MS after STOP
    off = emu.wait_event(
        "DRIVERS", timeout=2.0, predicate=lambda e: e.values == (0,) and e.t_us > stop_frame.t_us
    )
    assert P.HOLD_MS - 1.0 <= (off.t_us - stop_frame.t_us) / 1000.0 <= P.HOLD_MS + 1.0
    assert not link.status().drivers_enabled


def test_soft_limit_refused(emu, link):
    with pytest.raises(RigNakError, match="SOFT_LIMIT") as e:
        link.set_targets([0, 0, 0, LIMIT + 1])
    assert e.value.nak.detail == 3
    s = link.status()
    assert s.fault == P.FaultCode.SOFT_LIMIT and s.fault_motor == 3 and s.flags & P.StatusFlag.FAULT
    assert not s.moving  # all or nothing: no motor got a new target
    link.set_targets([0, 0, 0, -LIMIT])  # the limit itself is allowed
    assert link.status().fault == P.FaultCode.NONE


def test_garbage_is_counted_and_survived(emu, link):
    emu.port.write(b"\x00\x07\x07\x07junk\xff\x00" + b"\x55" * 100 + b"\x00")
    s = link.status()
    assert s.bad_frames == 2  # the short junk chunk and the over-long one
    assert s.flags & P.StatusFlag.READY


def test_firmware_refuses_other_protocol_versions(emu):
    link = emu.link(timeout=1.0, retries=5)
    # The first request may come before the firmware has booted (and be lost): wait until it
    # answers a STATUS (allowed before a handshake) so that the one-shot HELLO below is heard.
    assert not link.status().flags & P.StatusFlag.READY
    # Header in v2 but the HELLO payload asks for v1: NAK BAD_VERSION naming the firmware's.
    with pytest.raises(RigNakError, match="BAD_VERSION") as e:
        link._transact(
            P.Frame(P.Command.HELLO, bytes((1,)), 1), (P.Command.HELLO_REPLY,), retries=0
        )
    assert e.value.nak.detail == P.PROTOCOL_VERSION
    # A v1 host: the firmware answers in its own version (v2), so the host can name both.
    emu.port.write(b"\x00" + P.encode(P.Frame(P.Command.HELLO, bytes((1,)), 5, version=1)))
    dec, replies = P.Decoder(), []
    deadline = time.monotonic() + 1.0
    while not replies and time.monotonic() < deadline:
        replies = dec.feed(emu.port.read(64))
    assert [P.Nak.from_frame(f).code for f in replies] == [P.NakCode.BAD_VERSION]
    assert replies[0].seq == 5 and replies[0].version == P.PROTOCOL_VERSION
    s = link.status()
    assert not s.flags & P.StatusFlag.READY and s.bad_frames == 1


def test_reset_on_open_forgets_the_zero(emu, link):
    """An Uno resets when a host opens its port: step counts restart at 0 wherever the motors
    stand. The emulated reset shows the firmware then refuses motion until a new ZERO."""
    link.set_targets([300, 0, 0, 0])

    # wait for the move to end at its target: "not moving" alone can be read before the move has
    # started, and a loaded host can take more than 2 s (a CI run reset the port at step 108)
    def arrived():
        s = link.status()
        return s.positions[0] == 300 and not s.moving

    assert pump(link, 10.0, until=arrived), link.status()
    bare = emu.link(zero_on_handshake=False, reset=True, timeout=0.3)  # a host opens the port
    bare.handshake()
    s = bare.status()
    assert s.positions == (0, 0, 0, 0) and not s.zeroed and not s.drivers_enabled
    bare.set_limits([-LIMIT] * 4, [LIMIT] * 4)
    with pytest.raises(RigNakError, match="NOT_ZEROED"):
        bare.set_targets([10, 0, 0, 0])
    # the motors (pin counts) did not move back: the old position is physical (the event is
    # read from the emulator's log; on a loaded host it may arrive after the NAK)
    emu.wait_event("STEPSTOP", timeout=3.0)
    assert emu.events_of("STEPSTOP")[-1].positions[0] == 300


def _watchdog_times(emu, t0, moving=True):
    """Simulated ms from the last valid frame to the trip (the drivers' release minus HOLD_MS)
    and, if the motors were `moving`, to their last step pulse."""
    on = emu.wait_event("DRIVERS", timeout=3.0, after=t0, predicate=lambda e: e.values == (1,))
    off = emu.wait_event(
        "DRIVERS", timeout=3.0, predicate=lambda e: e.values == (0,) and e.t_us > on.t_us
    )
    # frames after the trip (the run's final STOP) do not count
    trip_us = off.t_us - P.HOLD_MS * 1000.0
    frames = [f.t_us for f in emu.events_of("FRAME") if f.wall >= t0 and f.t_us <= trip_us]
    last = max(frames)
    trip_ms = (off.t_us - last) / 1000.0 - P.HOLD_MS
    halt_ms = None
    if moving:
        stop = emu.wait_event("STEPSTOP", timeout=3.0, after=t0, predicate=lambda e: e.t_us > last)
        halt_ms = (stop.t_us - last) / 1000.0
    return trip_ms, halt_ms


@pytest.mark.parametrize("stall", ["loop", "camera"])
def test_runtime_stall_trips_the_watchdog(emu, link, stall):
    """The control loop (or its camera read) stalls 0.4 s mid-move: the heartbeat thread of the
    set-up phase is stopped by the run, nothing feeds the watchdog, the firmware halts within
    100 ms of the last frame, and the run ends as watchdog_tripped with its log."""
    import numpy as np

    from softwrist_rig.controller import MLPController, random_spec
    from softwrist_rig.runtime import RigRuntime

    class Pose:  # the runtime only hands it on to the estimator
        corners_px = None

    class Estimator:
        def estimate(self, pose):
            from softwrist_rig.tracking import WristState

            return WristState(np.zeros(2), np.zeros(3), 0.0)

    class Tracker:
        def estimate(self, image, previous=None):
            return Pose()

    n = {"k": 0}

    class Camera:
        def read(self):
            n["k"] += 1
            if stall == "camera" and n["k"] == 30:
                time.sleep(0.4)
            return True, np.zeros((4, 4), np.uint8)

    def reference(t):
        if stall == "loop" and n["k"] == 30:
            time.sleep(0.4)
        return np.array([0.5, 0.0])

    spec = random_spec(3, seed=3, dt=0.01)
    link.start_heartbeat()  # set-up phase; RigRuntime.run must stop it
    t0 = time.monotonic()
    rt = RigRuntime(
        link, Camera(), Tracker(), Estimator(), MLPController(spec), reference=reference
    )
    _, header = rt.run(max_ticks=200)
    assert header["stop_reason"] == "watchdog_tripped", header
    assert 28 <= header["n_ticks"] <= 32
    trip_ms, _ = _watchdog_times(emu, t0, moving=False)
    print(
        f"stall {stall}: tripped {trip_ms:.2f} ms after the last frame, drivers released "
        f"{P.HOLD_MS} ms later"
    )
    assert 99.0 <= trip_ms <= 100.2


def test_killed_host_trips_the_watchdog(emu, tmp_path):
    """A host process killed mid-move (SIGKILL: no STOP, no close): the firmware halts within
    100 ms of its last frame and releases the drivers after the hold time."""
    import os
    import signal
    import subprocess
    import sys

    code = (
        "import sys, time, serial\n"
        "from softwrist_rig.link import RigLink\n"
        "port = serial.Serial(sys.argv[1], 1000000, timeout=0.005)\n"
        "link = RigLink(port, zero_on_handshake=True); link.handshake()\n"
        f"link.set_limits([-{LIMIT}] * 4, [{LIMIT}] * 4)\n"
        f"link.set_targets([{LIMIT}, 0, 0, 0]); print('moving', flush=True)\n"
        "while True:\n    link.status(); time.sleep(0.01)\n"
    )
    t0 = time.monotonic()
    proc = subprocess.Popen(
        [sys.executable, "-c", code, emu.pty_path], stdout=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout.readline().strip() == "moving"
        time.sleep(0.3)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=5)
    trip_ms, halt_ms = _watchdog_times(emu, t0)
    print(
        f"killed host: tripped {trip_ms:.2f} ms, last step {halt_ms:.2f} ms after the last "
        f"frame; drivers released {P.HOLD_MS} ms after the trip"
    )
    assert 99.0 <= trip_ms <= 100.2 and 99.0 <= halt_ms <= 100.2


def test_interrupts_off_below_one_byte_time(emu, link):
    """Worst-case interrupt-off stretch, measured instruction by instruction in simavr, while
    all four motors step at full speed and the host keeps requests in flight: below one byte
    time at the firmware's baud (10 bits per byte). The UART holds two received bytes and
    shifts in a third, so an overrun needs the RX interrupt held off for more than two byte
    times. Measured 97 cycles (0.61 byte times), in the Arduino core's millis interrupt
    (TIMER0_OVF); the step tick is ISR_NOBLOCK (4 cycles with interrupts off) and the UART
    interrupts are the firmware's own (a few dozen cycles each)."""
    link.set_targets([LIMIT, -LIMIT, LIMIT, -LIMIT])
    end = time.monotonic() + 0.5
    while time.monotonic() < end:
        link.status()
        link.set_targets([LIMIT, -LIMIT, LIMIT, -LIMIT])
    cycles, pc = emu.interrupts_off_max()
    byte_cycles = 16e6 * 10 / 1_000_000
    print(
        f"interrupts off: worst {cycles} cycles (from pc 0x{pc:x}) = {cycles / 16:.2f} us; byte at 1 Mbaud "
        f"{byte_cycles:.0f} cycles = {byte_cycles / 16:.1f} us"
    )
    assert cycles < byte_cycles


@pytest.mark.parametrize("baud,period_ms", [(1_000_000, 5.0), (115_200, 10.0)])
def test_link_round_trip_fits_the_tick(baud, period_ms):
    """One control tick's link cost, SET_TARGETS in to STATUS_REPLY out, in simulated time
    (the UART delivers bytes at its baud rate): the firmware's share of a 200 Hz tick at
    1 Mbaud and of a 100 Hz tick at 115200 baud. The host's share (camera, tracker, controller)
    is measured by RigRuntime's own tick histogram."""
    import numpy as np

    from softwrist_rig.emulator import build

    firmware, runner = build(baud=baud)
    with Emulator(firmware, runner=runner, realtime=True, limit_s=30) as emu:
        link = emu.link(timeout=0.5)
        link.handshake()
        link.set_limits([-LIMIT] * 4, [LIMIT] * 4)
        t0 = time.monotonic()
        for k in range(100):
            link.set_targets([k % 40, -(k % 40), 0, 0])
        time.sleep(0.05)
        rx = [e.t_us for e in emu.events_of("RXFRAME") if e.wall >= t0]
        tx = [e.t_us for e in emu.events_of("TXFRAME") if e.wall >= t0]
    rts = []
    for r in rx:
        later = [t for t in tx if t > r]
        if later:
            rts.append((later[0] - r) / 1000.0)
    rts = np.array(rts)
    assert len(rts) >= 99
    wire_ms = 53 * 10 / baud * 1e3  # 22 + 31 wire bytes, 10 bits each
    p50, p99, worst = np.percentile(rts, 50), np.percentile(rts, 99), rts.max()
    print(
        f"{baud} baud: SET_TARGETS -> STATUS_REPLY {p50:.3f}/{p99:.3f}/{worst:.3f} ms "
        f"(p50/p99/max, simulated; wire alone {wire_ms:.3f} ms) of a {period_ms:g} ms tick"
    )
    # measured 1.24 ms of 5 ms at 1 Mbaud, 6.18 ms of 10 ms at 115200 (the rest is the host's)
    assert worst < (0.4 if baud == 1_000_000 else 0.7) * period_ms


def test_bridge_survives_queued_bytes(emu, link):
    """Bursts of garbage and of valid requests written without reading a reply, up to 4 KiB at
    once (v1's bridge stopped forwarding after 64 queued bytes): the link answers afterwards,
    and every frame the firmware could parse was counted or answered."""
    import random

    rng = random.Random(5)
    frames = b"".join(P.encode(P.status_request(s % 256)) for s in range(60))
    for size in (65, 200, 1000, 4096):
        junk = bytes(rng.randrange(256) for _ in range(size))
        emu.port.write(junk + b"\x00" + frames[: size // 2])
        emu.port.flush()
    time.sleep(0.5)
    emu.port.reset_input_buffer()
    link.decoder.reset()
    s = link.status()
    assert s.flags & P.StatusFlag.READY and s.bad_frames > 0
    assert link.set_targets([5, 0, 0, 0]).zeroed


@pytest.mark.slow
@pytest.mark.parametrize("baud,rate_hz", [(1_000_000, 200.0), (115_200, 100.0)])
def test_loop_rate_histogram(baud, rate_hz):
    """The runtime against the firmware in simavr at the target rates, with a camera and tracker
    that cost nothing, so the loop is the link's: the tick histogram lands in the run header.
    Wall-clock numbers depend on how fast this host runs simavr (it needs a free core); the
    firmware's share in simulated time is test_link_round_trip_fits_the_tick's."""
    import numpy as np

    from softwrist_rig.controller import MLPController, random_spec
    from softwrist_rig.emulator import build
    from softwrist_rig.runtime import RigRuntime
    from softwrist_rig.tracking import WristState

    class Tracker:
        def estimate(self, image, previous=None):
            return Tracker  # any object: the estimator below ignores it

    class Estimator:
        def estimate(self, pose):
            return WristState(np.zeros(2), np.zeros(3), 0.0)

    class Camera:
        def read(self):
            return True, None

    firmware, runner = build(baud=baud)
    with Emulator(firmware, runner=runner, realtime=True, limit_s=30) as emu:
        link = emu.link(timeout=0.5)
        link.handshake()
        spec = random_spec(3, seed=1, dt=1.0 / rate_hz)
        rt = RigRuntime(link, Camera(), Tracker(), Estimator(), MLPController(spec),
                        rate_hz=rate_hz, reference=lambda t: np.array([0.3, 0.0]))  # fmt: skip
        _, h = rt.run(duration_s=3.0)
        link.close()
    print(
        f"{baud} baud at {rate_hz:g} Hz: {h['n_ticks']} ticks, {h['overruns']} overruns; tick cost "
        f"p50/p99/max {1e3 * h['tick_cost_p50_s']:.2f}/{1e3 * h['tick_cost_p99_s']:.2f}/"
        f"{1e3 * h['tick_cost_max_s']:.2f} ms; period {1e3 * h['tick_period_p50_s']:.2f}/"
        f"{1e3 * h['tick_period_p99_s']:.2f}/{1e3 * h['tick_period_max_s']:.2f} ms"
    )
    assert h["stop_reason"] == "duration"
    assert all(h[k] is not None for k in ("tick_cost_p99_s", "tick_period_p99_s"))
