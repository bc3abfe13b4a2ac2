"""The generated C header on the AVR: built with avr-gcc (strict C99, -Werror), run in simavr
through the rig's runner (rig/hil/swrig_hil), compared with the numpy float64 runtime.

The program (rig/firmware/mlp_test) prints the scaled features and the output of every tick as
the raw bits of their binary32 values, so the comparison is exact on the AVR side."""

import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from softwrist_rig.controller import MLPController, random_spec, save_weights
from softwrist_rig.emulator import Emulator, rig_dir

pytestmark = pytest.mark.firmware

# float32 on the AVR (avr-gcc's double is 32-bit too) against float64: measured max ~1.3e-6 A
# (rig/WEIGHTS.md); asserted with ~8x margin.  Features are compared relative to their size.
AVR_TOL_A = 1e-5
N_TICKS = 60


def error_sequence(n, seed):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.01
    e = 0.02 * np.sin(2 * np.pi * 0.5 * t[:, None] + rng.uniform(0, 6, 2))
    e = e + rng.normal(0, 0.002, (n, 2))
    e[20:25] = 0.2  # a step large enough to saturate the integral and the output
    return e.astype(np.float32).astype(np.float64)  # the AVR reads these float32 values


def build_program(tmp: Path, spec, errors) -> Path:
    gen = tmp / "gen"
    gen.mkdir()
    save_weights(gen / "softwrist_mlp.h", spec)
    vals = ",\n".join(f"    {float(np.float32(v)):.8e}f" for v in errors.ravel())
    (gen / "mlp_inputs.h").write_text(
        f"#define MLP_N_TICKS {len(errors)}\n"
        f"static const float mlp_inputs[{errors.size}] PROGMEM = {{\n{vals}\n}};\n"
    )
    proc = subprocess.run(
        ["make", "-C", str(rig_dir() / "firmware" / "mlp_test"), f"GEN_DIR={gen}", f"BUILD={tmp}"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, f"avr-gcc build failed:\n{proc.stdout}\n{proc.stderr}"
    return tmp / "mlp_test.elf"


def run_in_simavr(elf: Path, runner: Path, timeout=20.0) -> list[str]:
    with Emulator(elf, runner=runner, realtime=False, limit_s=timeout + 5) as emu:
        buf, sent = b"", 0.0
        deadline = time.monotonic() + timeout
        while b"DONE\n" not in buf:
            assert time.monotonic() < deadline, f"no DONE from the AVR; got {buf[-200:]!r}"
            if b"MLP" not in buf and time.monotonic() - sent > 0.2:
                emu.port.write(b"G")  # the program waits for it, so nothing is sent too early
                sent = time.monotonic()
            buf += emu.port.read(4096)
    return buf.decode("ascii").splitlines()


def f32(hex_bits: str) -> float:
    return float(np.frombuffer(bytes.fromhex(hex_bits)[::-1], dtype="<f4")[0])


@pytest.fixture(scope="module")
def runner(firmware_binaries):
    return firmware_binaries[1]


@pytest.mark.parametrize("n_in", [1, 3])
def test_header_in_simavr_matches_numpy(tmp_path, runner, n_in):
    spec = random_spec(n_in, seed=10 + n_in)
    errors = error_sequence(N_TICKS, seed=n_in)
    lines = run_in_simavr(build_program(tmp_path, spec, errors), runner)
    head = lines[0].split()
    assert head == ["MLP", str(N_TICKS), str(n_in), spec.sha256]
    rows = [ln.split() for ln in lines if ln.startswith("R ")]
    assert len(rows) == 2 * N_TICKS
    x_avr = np.zeros((N_TICKS, 2, n_in))
    u_avr = np.zeros((N_TICKS, 2))
    cycles = []
    for r in rows:
        k, p = int(r[1]), int(r[2])
        x_avr[k, p] = [f32(v) for v in r[3 : 3 + n_in]]
        u_avr[k, p] = f32(r[3 + n_in])
        cycles.append(8 * int(r[4 + n_in]))

    ctrl = MLPController(spec)
    ctrl32 = MLPController(spec, np.float32)
    state, state32 = ctrl.init(), ctrl32.init()
    x_ref, u_ref, u_np32 = [], [], []
    for e in errors:
        x, _ = ctrl.features(state, e)
        u, state = ctrl.step(state, e)
        u32, state32 = ctrl32.step(state32, e)
        x_ref.append(x)
        u_ref.append(u)
        u_np32.append(u32)
    x_ref, u_ref = np.array(x_ref), np.array(u_ref)

    err_u = np.max(np.abs(u_avr - u_ref))
    err_x = np.max(np.abs(x_avr - x_ref) / np.maximum(1.0, np.abs(x_ref)))
    print(
        f"n_in={n_in}: AVR vs float64 max |du| = {err_u:.3g} A, features {err_x:.3g} (rel); "
        f"numpy f32 vs float64 {np.max(np.abs(np.array(u_np32) - u_ref)):.3g} A; "
        f"AVR cycles/plane median {int(np.median(cycles))}, max {max(cycles)}"
    )
    assert err_u < AVR_TOL_A
    assert err_x < 1e-5


@pytest.mark.skipif(shutil.which("cc") is None, reason="needs a host C compiler")
def test_header_compiles_as_host_c99(tmp_path):
    # The same header must also build for the host (plain const tables, no PROGMEM).
    save_weights(tmp_path / "softwrist_mlp.h", random_spec(3, seed=1))
    src = tmp_path / "t.c"
    src.write_text(
        '#include "softwrist_mlp.h"\n#include <stdio.h>\n'
        "int main(void){swmlp_plane_t s; swmlp_plane_init(&s); float u = 0;\n"
        "for (int k = 0; k < 10; ++k) u = swmlp_step(&s, 0.01f * k);\n"
        'printf("%.9g\\n", (double)u); return 0;}\n'
    )
    exe = tmp_path / "t"
    proc = subprocess.run(
        [
            "cc",
            "-std=c99",
            "-Wall",
            "-Wextra",
            "-Werror",
            "-pedantic",
            "-O2",
            str(src),
            "-o",
            str(exe),
            "-lm",
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    out = float(subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout)
    ctrl = MLPController(random_spec(3, seed=1))
    state = ctrl.init()
    for k in range(10):
        u, state = ctrl.step(state, np.full(2, np.float32(0.01) * k, np.float64))
    assert abs(out - u[0]) < AVR_TOL_A


@pytest.mark.skipif(shutil.which("cc") is None, reason="needs a host C compiler")
def test_point_header_compiles_and_its_caller_forms_the_error(tmp_path):
    """A version-2 header (point_offset > 0) builds as strict C99 and carries the offset as
    SWMLP_POINT_OFFSET; its functions take the error, so the caller forms the point's, e =
    (r5 - y5) + SWMLP_POINT_OFFSET (theta_r - theta), and gets the numpy runtime's command."""
    spec = random_spec(3, seed=2).replace(point_offset=0.09)
    save_weights(tmp_path / "softwrist_mlp.h", spec)
    r5, y5, th_r, th = 0.004, 0.0025, 0.2, 0.15
    src = tmp_path / "t.c"
    src.write_text(
        '#include "softwrist_mlp.h"\n#include <stdio.h>\n'
        "int main(void){swmlp_plane_t s; swmlp_plane_init(&s); float u = 0;\n"
        f"const float r5 = {r5}f, y5 = {y5}f, th_r = {th_r}f, th = {th}f;\n"
        "const float e = (r5 - y5) + SWMLP_POINT_OFFSET * (th_r - th);\n"
        "for (int k = 0; k < 5; ++k) u = swmlp_step(&s, e);\n"
        'printf("%d %.9g %.9g\\n", SWMLP_FORMAT_VERSION, (double)e, (double)u); return 0;}\n'
    )
    exe = tmp_path / "t"
    cmd = ["cc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2", str(src), "-o",
           str(exe), "-lm"]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split()
    assert out[0] == "2"
    f = np.float32
    e = (f(r5) - f(y5)) + f(0.09) * (f(th_r) - f(th))
    assert np.float32(out[1]) == e  # %.9g reads back as the same float32
    assert abs(float(e) - ((r5 - y5) + 0.09 * (th_r - th))) < 1e-8  # the point's error
    ctrl = MLPController(spec)
    state = ctrl.init()
    for _ in range(5):
        u, state = ctrl.step(state, np.full(2, float(e)))
    assert abs(float(out[2]) - u[0]) < AVR_TOL_A
