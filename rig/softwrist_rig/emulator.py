"""Run the real rig firmware in simavr and talk to it over a pseudo-terminal.

The C runner ``rig/hil/swrig_hil`` loads the firmware, wires UART0 to a pty and reports probe
events (frame strobe, step pulses) on stdout with simulated timestamps. :class:`Emulator`
builds both with ``make`` if needed, starts the runner, opens the pty with pyserial and
collects the events::

    with Emulator() as emu:
        link = emu.link()
        link.handshake()
        ...
        stop = emu.wait_event("STEPSTOP", timeout=2.0)

Needs the system packages installed by ``rig/install-system-deps.sh`` and the rig source tree
(an editable install, or ``SOFTWRIST_RIG_DIR`` pointing at the ``rig/`` folder).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from .link import DEFAULT_BAUDRATE, RigLink


class EmulatorError(RuntimeError):
    """The emulator could not be built or started."""


def rig_dir() -> Path:
    """The ``rig/`` source folder holding ``firmware/`` and ``hil/``."""
    env = os.environ.get("SOFTWRIST_RIG_DIR")
    path = Path(env) if env else Path(__file__).resolve().parent.parent
    if not (path / "firmware" / "Makefile").is_file() or not (path / "hil" / "Makefile").is_file():
        raise EmulatorError(
            f"rig source tree not found at {path} (need firmware/Makefile and hil/Makefile); "
            "install softwrist_rig editable (pip install -e ./rig) or set SOFTWRIST_RIG_DIR"
        )
    return path


def missing_tools() -> list[str]:
    """What is missing to build and run the emulator, as human-readable items."""
    missing = []
    for exe, pkg in (("make", "make"), ("cc", "build-essential"), ("avr-gcc", "gcc-avr")):
        if shutil.which(exe) is None:
            missing.append(f"{exe} (Debian package {pkg})")
    files = {
        "/usr/lib/avr/include/avr/io.h": "avr-libc",
        "/usr/share/arduino/hardware/arduino/avr/cores/arduino/Arduino.h": "arduino-core-avr",
        "/usr/include/simavr/sim_avr.h": "libsimavr-dev",
        "/usr/include/simavr/parts/uart_pty.h": "libsimavr-dev",
    }
    for path, pkg in files.items():
        if not Path(path).is_file():
            missing.append(f"{path} (Debian package {pkg})")
    return missing


def build(rig: Path | None = None, baud: int = DEFAULT_BAUDRATE) -> tuple[Path, Path]:
    """Run ``make`` for the firmware (UART at `baud`) and the runner; return (firmware ELF,
    runner binary).  The default baud builds into ``firmware/build``, others into
    ``firmware/build-<baud>``."""
    missing = missing_tools()
    if missing:
        raise EmulatorError(
            "cannot build the emulator, missing: "
            + "; ".join(missing)
            + " -- run rig/install-system-deps.sh"
        )
    rig = rig_dir() if rig is None else rig
    fw_build = "build" if baud == DEFAULT_BAUDRATE else f"build-{int(baud)}"
    for sub, args in (("firmware", [f"BAUD={int(baud)}", f"BUILD={fw_build}"]), ("hil", [])):
        proc = subprocess.run(
            ["make", "-C", str(rig / sub), *args],
            capture_output=True,
            text=True,
            timeout=300,
            check=False,
        )
        if proc.returncode != 0:
            raise EmulatorError(
                f"make -C {rig / sub} failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}"
            )
    return rig / "firmware" / fw_build / "softwrist_fw.elf", rig / "hil" / "build" / "swrig_hil"


@dataclass(frozen=True)
class Event:
    """One probe line of the runner. ``t_us`` is simulated time; ``values`` the rest."""

    kind: str
    t_us: float
    values: tuple[int, ...]
    wall: float  # time.monotonic() when the host read the line

    @property
    def positions(self) -> tuple[int, ...]:
        """Signed step counts of STEPSTOP/EXIT events (from the pins, not from the firmware)."""
        return self.values[-4:]


_EVENT_KINDS = (
    "FRAME",
    "STEPSTART",
    "STEPSTOP",
    "DRIVERS",
    "RESET",
    "IOFF",
    "RXFRAME",
    "TXFRAME",
    "EXIT",
)


class Emulator:
    """The firmware running in simavr, reachable through :attr:`port` (a pyserial port).

    ``realtime`` throttles the simulation to the wall clock (it never runs ahead), so host
    timing such as heartbeat periods means the same to the firmware as on hardware.
    ``limit_s`` is a hard wall-clock limit enforced by the runner itself.
    """

    def __init__(
        self,
        firmware: Path | str | None = None,
        *,
        realtime: bool = True,
        limit_s: float = 60.0,
        idle_ms: float = 20.0,
        runner: Path | str | None = None,
        start_timeout: float = 10.0,
    ):
        if firmware is None or runner is None:
            fw, run = build()
            firmware = fw if firmware is None else firmware
            runner = run if runner is None else runner
        self.firmware = Path(firmware)
        self.runner = Path(runner)
        for what, path in (("firmware", self.firmware), ("runner", self.runner)):
            if not path.is_file():
                raise EmulatorError(f"{what} not found: {path}")
        self.realtime = realtime
        self.limit_s = limit_s
        self.idle_ms = idle_ms
        self.start_timeout = start_timeout
        self.events: list[Event] = []
        self.output: list[str] = []  # every stdout line, for diagnostics
        self._cond = threading.Condition()
        self._proc: subprocess.Popen | None = None
        self._reader: threading.Thread | None = None
        self._stderr = None
        self.pty_path: str | None = None
        self.port = None

    # -- lifecycle ----------------------------------------------------------------------------

    def start(self) -> Emulator:
        import serial

        cmd = [str(self.runner), "-t", f"{self.limit_s:g}", "-i", f"{self.idle_ms:g}"]
        if self.realtime:
            cmd.append("-r")
        cmd.append(str(self.firmware))
        # stderr goes to a file: an unread pipe could fill up and stall the simulation.
        self._stderr = tempfile.TemporaryFile(mode="w+")  # noqa: SIM115 - closed in close()
        try:
            self._proc = subprocess.Popen(
                cmd,
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=self._stderr,
                text=True,
                bufsize=1,
            )
        except OSError as e:
            raise EmulatorError(f"cannot start {self.runner}: {e}") from e
        self._reader = threading.Thread(target=self._read_stdout, name="swrig-hil", daemon=True)
        self._reader.start()
        deadline = time.monotonic() + self.start_timeout
        with self._cond:
            while self.pty_path is None:
                if self._proc.poll() is not None and not self._reader.is_alive():
                    break
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self._cond.wait(min(left, 0.1))
        if self.pty_path is None:
            err = self._stop_process()
            raise EmulatorError(
                f"{self.runner.name} did not report its pty within {self.start_timeout}s; "
                f"stdout: {self.output[-5:]}; stderr: {err.strip()[-500:]}"
            )
        self.port = serial.Serial(self.pty_path, DEFAULT_BAUDRATE, timeout=0.005)
        return self

    def close(self) -> None:
        """Close the port and stop the runner (SIGTERM, then SIGKILL after 3 s)."""
        if self.port is not None:
            try:
                self.port.close()
            finally:
                self.port = None
        self._stop_process()

    def __enter__(self) -> Emulator:
        if self._proc is None:
            self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _stop_process(self) -> str:
        proc, err = self._proc, ""
        if proc is None:
            return err
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=3.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=3.0)
        if self._reader is not None:
            self._reader.join(timeout=2.0)
        if self._stderr is not None:
            try:
                self._stderr.seek(0)
                err = self._stderr.read()
            except (OSError, ValueError):
                err = ""
            self._stderr.close()
            self._stderr = None
        for pipe in (proc.stdin, proc.stdout):
            if pipe is not None:
                try:
                    pipe.close()
                except OSError:
                    pass  # the runner is gone; a broken pipe on close is expected
        self._proc = None
        return err

    # -- use ----------------------------------------------------------------------------------

    def link(self, *, zero_on_handshake: bool = True, reset: bool = False, **kwargs) -> RigLink:
        """A :class:`RigLink` on the emulator's pty (not yet handshaken).

        The emulated rig's tendons are slack at reset, so by default the link sends ZERO after
        its handshake (``zero_on_handshake``); pass False to test the refusal of a real rig.
        ``reset=True`` resets the MCU first, as an Uno does when a host opens its port
        (:meth:`reset`).
        """
        if self.port is None:
            raise EmulatorError("emulator not started")
        if reset:
            self.reset()
        return RigLink(self.port, zero_on_handshake=zero_on_handshake, **kwargs)

    def reset(self) -> None:
        """Reset the MCU, as an Uno's DTR line does when a host opens the port: the firmware
        forgets its zero, limits and handshake; the motors (pin counts) stay where they are."""
        if self._proc is None or self._proc.stdin is None:
            raise EmulatorError("emulator not started")
        after = time.monotonic()
        self._proc.stdin.write("RESET\n")
        self._proc.stdin.flush()
        self.wait_event("RESET", timeout=2.0, after=after)

    def interrupts_off_max(self, timeout: float = 2.0) -> tuple[int, int]:
        """Longest stretch with interrupts disabled since 50 ms after reset: (cycles, flash
        byte address where it began), measured by the runner instruction by instruction."""
        if self._proc is None or self._proc.stdin is None:
            raise EmulatorError("emulator not started")
        after = time.monotonic()
        self._proc.stdin.write("IOFF\n")
        self._proc.stdin.flush()
        ev = self.wait_event("IOFF", timeout=timeout, after=after)
        return ev.values[0], ev.values[1]

    @property
    def running(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    def wait_event(self, kind: str, timeout: float, after: float | None = None, predicate=None):
        """First ``kind`` event read at or after wall time ``after`` (default: any) that
        satisfies ``predicate``; raises :class:`TimeoutError` naming what was awaited."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                for ev in self.events:
                    wanted = ev.kind == kind and (after is None or ev.wall >= after)
                    if wanted and (predicate is None or predicate(ev)):
                        return ev
                left = deadline - time.monotonic()
                if left <= 0 or not self.running:
                    raise TimeoutError(
                        f"no {kind} event within {timeout}s (runner running: {self.running}; "
                        f"last lines: {self.output[-3:]})"
                    )
                self._cond.wait(min(left, 0.05))

    def events_of(self, kind: str) -> list[Event]:
        with self._cond:
            return [e for e in self.events if e.kind == kind]

    def _read_stdout(self) -> None:
        assert self._proc is not None and self._proc.stdout is not None
        for line in self._proc.stdout:
            line = line.strip()
            now = time.monotonic()
            with self._cond:
                self.output.append(line)
                parts = line.split()
                if parts and parts[0] == "PTY" and len(parts) == 2 and self.pty_path is None:
                    self.pty_path = parts[1]
                elif parts and parts[0] in _EVENT_KINDS:
                    ev = _parse_event(parts, now)
                    if ev is not None:
                        self.events.append(ev)
                self._cond.notify_all()
        with self._cond:
            self._cond.notify_all()


def _parse_event(parts: list[str], wall: float) -> Event | None:
    try:
        if parts[0] == "IOFF":  # IOFF <cycles> <t_us> <pc>
            return Event("IOFF", float(parts[2]), (int(parts[1]), int(parts[3], 16)), wall)
        if parts[0] == "EXIT":  # EXIT <reason> <t_us> <p0..p3>
            return Event("EXIT", float(parts[2]), tuple(int(v) for v in parts[3:]), wall)
        return Event(parts[0], float(parts[1]), tuple(int(v) for v in parts[2:]), wall)
    except (IndexError, ValueError):
        return None  # not one of ours after all; the raw line stays in ``output``
