"""softwrist._export: JAX NeuroController -> softwrist-mlp spec -> numpy runtime, equality and
refusals (the refusals themselves live in softwrist_rig.controller.load_weights)."""

import itertools
import json
import shutil
import subprocess

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from softwrist._export import (
    controller_to_spec,
    export_controller,
    spec_from_layers,
    spec_to_controller,
)
from softwrist._params import WristParams
from softwrist.controllers import NeuroController, load_neuro_controller
from softwrist.controllers.base import Observation
from softwrist_rig.controller import MLPController, load_weights

# float32 runtime vs float64 JAX: rig/WEIGHTS.md measured 9.6e-7 A (numpy float32 vs float64);
# 1e-5 A is 7e-6 of the 1.5 A full scale.
FLOAT32_TOL_A = 1e-5


def error_sequence(n=600, seed=0):
    """Errors (n, 2) m: a 0.5 Hz 20 mm sine per plane + 2 mm noise, then a 400 mm step held for
    150 ticks (saturates the clamped integral) and a jump back (derivative kick)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    e = 0.02 * np.sin(2 * np.pi * 0.5 * t[:, None] * np.array([1.0, 1.3]) + np.array([0.0, 1.0]))
    e = e + 0.002 * rng.normal(size=(n, 2))
    e[300:450] = np.array([0.4, -0.4])
    return e


_JAX_RUNS = {}


def jax_run(ctrl, errors, key=None):
    """(u, integral, derivative) of the JAX controller over `errors`; cached by `key`."""
    if key is not None and key in _JAX_RUNS:
        return _JAX_RUNS[key]

    @jax.jit
    def run(c, es):
        def body(s, e):
            z = jnp.zeros(2)
            obs = Observation(
                reference=e, reference_rate=z, reference_accel=z, reference_angle=z, measurement=z
            )
            u, s = c.step(s, obs)
            return s, (u, s.error.integral, s.error.derivative)

        return jax.lax.scan(body, c.init(), es)[1]

    out = [np.asarray(a) for a in run(ctrl, jnp.asarray(errors))]
    if key is not None:
        _JAX_RUNS[key] = out
    return out


def numpy_run(ctrl, errors):
    s = ctrl.init()
    us, ints, ders = [], [], []
    for e in errors:
        u, s = ctrl.step(s, e)
        us.append(u)
        ints.append(s.integral)
        ders.append(s.deriv)
    return np.array(us), np.array(ints), np.array(ders)


CONTROLLERS = {
    "shipped": lambda: load_neuro_controller(),
    "random-pid": lambda: NeuroController(jax.random.PRNGKey(3), WristParams(), features="pid"),
    "random-error": lambda: NeuroController(
        jax.random.PRNGKey(4), WristParams(), features="error", dt=0.01
    ),
}


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
@pytest.mark.parametrize("fmt", ["json", "npz", "c-header"])
def test_export_matches_jax_float64(tmp_path, name, fmt):
    nc = CONTROLLERS[name]()
    path = export_controller(
        nc, tmp_path / f"w.{ {'json': 'json', 'npz': 'npz', 'c-header': 'h'}[fmt] }", fmt
    )
    spec = load_weights(path)
    assert spec.sha256 == controller_to_spec(nc).sha256
    errors = error_sequence()
    u_j, i_j, d_j = jax_run(nc, errors, key=name)
    u_n, i_n, d_n = numpy_run(MLPController(spec), errors)
    # measured max |du| ~1e-15 A: the filters differ only in operation order
    np.testing.assert_allclose(u_n, u_j, rtol=0, atol=1e-12)
    np.testing.assert_allclose(i_n, i_j, rtol=0, atol=1e-12)  # integral, m s (clamped at 300..450)
    np.testing.assert_allclose(d_n, d_j, rtol=0, atol=1e-12)  # filtered derivative, m/s
    if nc.features == "pid":
        assert np.any(np.abs(i_j) >= float(nc.i_max) * (1 - 1e-12)), (
            "the sequence must hit the clamp"
        )
    u_32, _, _ = numpy_run(MLPController(spec, dtype=np.float32), errors)
    assert np.max(np.abs(u_32 - u_j)) < FLOAT32_TOL_A


def test_spec_fields_and_retiming():
    nc = load_neuro_controller()
    spec = controller_to_spec(nc)
    assert spec.layer_sizes == (3, 5, 7, 10, 1)
    assert spec.features == ("error", "integral", "derivative")
    assert spec.output_scale == float(nc.current_limit) and spec.dt == nc.dt
    assert spec.integral_limit == float(nc.i_max) and spec.tau_d == float(nc.tau_d)
    fast = controller_to_spec(nc, dt=0.01)
    assert fast.dt == 0.01 and fast.metadata["trained_dt"] == nc.dt
    assert fast.sha256 != spec.sha256  # dt is part of the controller's function
    for a, b in zip(fast.weights, spec.weights):
        np.testing.assert_array_equal(a, b)
    back = spec_to_controller(spec)
    assert controller_to_spec(back).sha256 == spec.sha256


def test_adapter_from_plain_arrays():
    rng = np.random.default_rng(0)
    sizes = (1, 5, 7, 10, 1)
    layers = [(rng.normal(size=(o, i)), rng.normal(size=o)) for i, o in itertools.pairwise(sizes)]
    spec = spec_from_layers(layers, features=("error",), input_scales=[0.02], dt=0.01, tau_d=0.05,
                            integral_limit=0.03, current_limit=1.5)  # fmt: skip
    x = np.array([0.3])
    h = x
    for w, b in layers:
        h = np.tanh(w @ h + b)
    np.testing.assert_allclose(spec.forward(x), 1.5 * h[0], atol=1e-15)
    with pytest.raises(ValueError, match="layer 1: weight shape"):
        spec_from_layers([layers[0], (np.zeros((7, 4)), np.zeros(7)), *layers[2:]], features=("error",),
                         input_scales=[0.02], dt=0.01, tau_d=0.05, integral_limit=0.03, current_limit=1.5)  # fmt: skip


def test_export_refuses_bad_arguments(tmp_path):
    nc = load_neuro_controller()
    with pytest.raises(ValueError, match="unknown export format"):
        export_controller(nc, tmp_path / "w.bin", "pickle")
    with pytest.raises(ValueError, match="cannot tell the encoding"):
        export_controller(nc, tmp_path / "w.bin")
    with pytest.raises(ValueError, match="must be a NeuroController"):
        export_controller(object(), tmp_path / "w.json")


def _exported_json(tmp_path):
    path = export_controller(load_neuro_controller(), tmp_path / "w.json", "json")
    return path, json.loads(path.read_text())


def test_tampered_exports_are_refused(tmp_path):
    _, doc = _exported_json(tmp_path)
    cases = {
        "version": ({**doc, "version": 2}, "version"),
        "format": ({**doc, "format": "softwrist-neuro"}, "wrong format"),
        "hash": ({**doc, "sha256": "0" * 64}, "hash"),
    }
    w = [
        row[:-1] for row in doc["layers"][1]["weight"]
    ]  # (7, 4): does not take layer 0's 5 outputs
    layers = [dict(layer) for layer in doc["layers"]]
    layers[1]["weight"] = w
    cases["shape"] = ({**doc, "layers": layers}, r"layer 1: weight shape \(7, 4\)")
    bumped = [dict(layer) for layer in doc["layers"]]
    bumped[0]["bias"] = [b + 1e-9 for b in bumped[0]["bias"]]  # a changed weight, stale hash
    cases["changed weight"] = ({**doc, "layers": bumped}, "hash")
    for name, (bad, pattern) in cases.items():
        p = tmp_path / f"bad-{name.replace(' ', '_')}.json"
        p.write_text(json.dumps(bad))
        with pytest.raises(ValueError, match=pattern):
            load_weights(p)


def test_tampered_header_is_refused(tmp_path):
    path = export_controller(load_neuro_controller(), tmp_path / "w.h", "c-header")
    text = path.read_text()
    assert '"version": 1' in text
    bad = tmp_path / "bad.h"
    bad.write_text(text.replace('"version": 1', '"version": 7', 1))
    with pytest.raises(ValueError, match="version"):
        load_weights(bad)


@pytest.mark.skipif(shutil.which("cc") is None, reason="no host C compiler (cc)")
def test_export_header_compiles_and_matches(tmp_path):
    """export -> .h -> host cc (tables in RAM) -> same plane commands as numpy float32."""
    nc = load_neuro_controller()
    path = export_controller(nc, tmp_path / "swmlp.h", "c-header")
    errors = error_sequence(200)[:, 0]
    src = tmp_path / "main.c"
    src.write_text(
        '#define SWMLP_NO_PROGMEM\n#include <stdio.h>\n#include "swmlp.h"\n'
        f"static const float E[{len(errors)}] = {{{', '.join(f'{e:.9e}f' for e in errors)}}};\n"
        "int main(void) { swmlp_plane_t s; swmlp_plane_init(&s);\n"
        f'  for (int k = 0; k < {len(errors)}; ++k) printf("%.9e\\n", (double)swmlp_step(&s, E[k]));\n'
        "  return 0; }\n"
    )
    exe = tmp_path / "main"
    subprocess.run(["cc", "-std=c99", "-O1", "-o", str(exe), str(src), "-lm", f"-I{path.parent}"], check=True,
                   capture_output=True, timeout=60)  # fmt: skip
    out = np.array([float(v) for v in subprocess.run([str(exe)], capture_output=True, text=True, check=True,
                                                      timeout=30).stdout.split()])  # fmt: skip
    u64, _, _ = numpy_run(MLPController(load_weights(path)), np.stack([errors, errors], 1))
    assert np.max(np.abs(out - u64[:, 0])) < FLOAT32_TOL_A


def test_export_without_weights_takes_the_network_of_the_loop(tmp_path, capsys):
    """`export --dt 0.01` without --weights writes the network trained for the rig's loop, not
    the 1 kHz one re-timed; other periods re-time the 1 kHz network."""
    from softwrist.cli import main
    from softwrist.controllers import load_shipped_network
    from softwrist_rig.controller import load_weights

    rig, retimed = tmp_path / "rig.json", tmp_path / "retimed.json"
    assert main(["export", "--format", "json", "--out", str(rig), "--dt", "0.01"]) == 0
    assert main(["export", "--format", "json", "--out", str(retimed), "--dt", "0.005"]) == 0
    capsys.readouterr()
    spec, spec_retimed = load_weights(str(rig)), load_weights(str(retimed))
    assert spec.dt == 0.01 and spec_retimed.dt == 0.005
    nn_rig, nn = load_shipped_network("nn_lm", dt=0.01), load_shipped_network("nn_lm")
    np.testing.assert_array_equal(spec.weights[0], np.asarray(nn_rig.mlp.layers[0].weight))
    np.testing.assert_array_equal(spec_retimed.weights[0], np.asarray(nn.mlp.layers[0].weight))
    assert spec.metadata["weights"] == "shipped:nn_lm_rig.eqx"


@pytest.mark.parametrize("fmt", ["json", "npz", "c-header"])
def test_point_network_exports_its_point(tmp_path, fmt):
    """The rig's shipped network regulates the point 90 mm out on the hand: its export carries
    `point_offset` (a version-2 file), reads back to the same network with the same point, and
    the numpy runtime fed that point's error commands what the JAX network does on the
    observation it forms the error from; a disc-5 network still exports as version 1."""
    from softwrist.controllers import load_shipped_network

    nc = load_shipped_network("nn_lm", dt=0.01)
    assert nc.offset == 0.09
    suffix = {"json": "json", "npz": "npz", "c-header": "h"}[fmt]
    path = export_controller(nc, tmp_path / f"w.{suffix}", fmt)
    spec = load_weights(path)
    assert spec.point_offset == pytest.approx(0.09, rel=1e-7)
    if fmt == "json":
        assert json.loads(path.read_text())["version"] == 2
    assert spec_to_controller(spec).offset == pytest.approx(0.09, rel=1e-7)
    if fmt != "c-header":  # the header's tables are float32
        assert spec.sha256 == controller_to_spec(nc).sha256
    assert controller_to_spec(load_neuro_controller()).point_offset == 0.0
    # the same tick sequence: JAX on (y5, theta) observations, numpy on the point's error
    rng = np.random.default_rng(0)
    y5, th = 2e-3 * rng.normal(size=(80, 2)), 2e-2 * rng.normal(size=(80, 2))
    r5, thr = np.array([-0.02, 0.0]), np.array([-0.5, 0.0])
    z = jnp.zeros(2)
    ctrl = MLPController(spec)
    s, cs = nc.init(), ctrl.init()
    for k in range(80):
        obs = Observation(reference=jnp.asarray(r5), reference_rate=z, reference_accel=z,
                          reference_angle=jnp.asarray(thr), measurement=jnp.asarray(y5[k]),
                          orientation=jnp.asarray(th[k]))  # fmt: skip
        u_j, s = nc.step(s, obs)
        u_n, cs = ctrl.step(cs, (r5 - y5[k]) + spec.point_offset * (thr - th[k]))
        tol = FLOAT32_TOL_A if fmt == "c-header" else 1e-12
        np.testing.assert_allclose(np.asarray(u_n), np.asarray(u_j), rtol=0, atol=tol)
