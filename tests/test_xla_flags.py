"""The small-loop option that `import softwrist` appends to XLA_FLAGS (softwrist/_xla_flags.py)."""

import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import pytest

import softwrist as sw
from softwrist import _xla_flags as X


def test_flag_is_appended_to_what_the_user_set():
    want = f"--xla_backend_extra_options={X.OPTION}={X.SMALL_LOOP_BYTES}"
    assert X.small_loop_flag("", None) == want
    assert X.small_loop_flag("--xla_force_host_platform_device_count=2", "1") == (
        f"--xla_force_host_platform_device_count=2 {want}"
    )


@pytest.mark.parametrize(
    ("flags", "opt_out"),
    [("--xla_backend_extra_options=xla_cpu_disable_loop_unrolling", None), ("", "0"), ("", " 0 ")],
)
def test_flag_leaves_the_users_choice_alone(flags, opt_out):
    assert X.small_loop_flag(flags, opt_out) is None


def test_the_option_reaches_xla_in_this_process():
    # the suite imports softwrist before its first computation, as a user's script should: the
    # scan of the plant's step is then compiled as one function (XLA marks it a small call),
    # and with XLA's default threshold (1024 bytes) it would not be
    assert X.small_loop_flag_active()
    plant = sw.WristPlant(sw.WristParams())

    def run(currents):
        return jax.lax.scan(lambda s, c: (plant.step(s, c), s.q), plant.init(), currents)[1]

    text = jax.jit(run).lower(jnp.zeros((50, 4))).compile().as_text()
    assert 'xla_cpu_small_call="true"' in text


def test_importing_after_the_first_computation_warns():
    # a fresh interpreter that computes with jax before `import softwrist`: XLA has read its
    # flags, so the option cannot apply there, and the user is told
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", X.OPT_OUT)}
    code = "import jax.numpy as jnp; jnp.ones(2) + 1; import softwrist"
    for prelude, warns in ((code, True), ("import softwrist", False)):
        proc = subprocess.run(
            [sys.executable, "-W", "always", "-c", prelude], env=env, capture_output=True, text=True
        )
        assert proc.returncode == 0, proc.stderr
        assert ("small-loop option" in proc.stderr) is warns, proc.stderr
