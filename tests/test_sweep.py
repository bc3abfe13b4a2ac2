"""`softwrist sweep`: config validation, member == single simulate, sharded == unsharded,
resume after kill -9, two processes, status per member, the command.

Episodes are 0.3 s of the PID (cheap to compile; the length of tests/test_simulate.py's, whose
compiled single episode the member check reuses); every in-process sweep uses chunks of 2 so the
compiled batch is shared between tests.
"""

import argparse
import json
import os
import pathlib
import signal
import socket
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

import softwrist as sw
from softwrist.sweep import (
    _command,
    load_config,
    make_plan,
    parse_config,
    quick_config,
    run_group_chunk,
)
from softwrist.sweep._run import STATUSES, score
from softwrist.sweep._table import read_table

ROOT = pathlib.Path(__file__).resolve().parent.parent
DURATION = 0.3


def _study(**parameters):
    return {
        "study": {"name": "t", "duration_s": DURATION, "chunk_size": 2, "controllers": ["pid"],
                  "scenarios": ["step"], "metrics": ["steady_state_error_rad", "rmse_m"]},
        "parameters": parameters or {"stiffness_scale": {"values": [0.8, 1.0, 1.3]}},
    }  # fmt: skip


def _write(path, text):
    path.write_text(textwrap.dedent(text))
    return str(path)


# ------------------------------------------------------------------------------ config
@pytest.mark.parametrize("path", sorted((ROOT / "sweeps").glob("*.toml")))
def test_shipped_configs_parse(path):
    cfg = load_config(path)
    assert make_plan(cfg).num_members > 0


@pytest.mark.parametrize(
    "mutate, key",
    [
        (lambda d: d["study"].update(colour="red"), "study.colour"),
        (lambda d: d.update(extra={}), "extra"),
        (lambda d: d["parameters"].update(stiffness_scale={"start": 1.5, "stop": 0.5, "num": 3}), "parameters.stiffness_scale"),
        (lambda d: d["parameters"].update(stiffness_scale={"values": []}), "parameters.stiffness_scale.values"),
        (lambda d: d["parameters"].update(stiffness_scale={"values": [1.0, -0.5]}), "parameters.stiffness_scale.values"),
        (lambda d: d["parameters"].update(spring_9={"values": [1.0]}), "parameters.spring_9"),
        (lambda d: d["parameters"].update(stiffness_scale={"start": 0.5, "stop": 1.5}), "parameters.stiffness_scale"),
        (lambda d: d["study"].update(controllers=["lqr"]), "study.controllers"),
        (lambda d: d["study"].update(scenarios=["jump"]), "study.scenarios"),
        (lambda d: d["study"].update(metrics=["joy"]), "study.metrics"),
        (lambda d: d["study"].update(duration_s=-1), "study.duration_s"),
        (lambda d: d.update(sampling={"method": "lhs"}), "sampling.samples"),
        (lambda d: d.update(parameters={}), "parameters"),
        (lambda d: d["study"].update(controllers=["nn_e2e"])
         or d["parameters"].update(control_rate_hz={"values": [100.0]}), "study.controllers"),
    ],
)  # fmt: skip
def test_bad_config_names_the_key(mutate, key):
    data = _study()
    mutate(data)
    with pytest.raises(ValueError) as e:
        parse_config(data)
    msg = str(e.value)
    assert msg.startswith(f"{key}: ") and "\n" not in msg


def test_bad_toml_file(tmp_path):
    with pytest.raises(ValueError, match="not valid TOML"):
        load_config(_write(tmp_path / "x.toml", "[study\nname = 1"))
    with pytest.raises(ValueError, match="no such file"):
        load_config(tmp_path / "missing.toml")


def test_quick_form_errors_name_the_option():
    with pytest.raises(ValueError, match=r"^--stiffness-scale: "):
        quick_config("1.5:0.5:3", ["pid"])
    with pytest.raises(ValueError, match=r"^--stiffness-scale: "):
        quick_config("a:b", ["pid"])
    with pytest.raises(ValueError, match=r"^--controller: "):
        quick_config("0.5:1.5:3", ["lqr"])
    cfg = quick_config("0.5:1.5:21", ["all"])
    assert len(cfg.grid["stiffness_scale"]) == 21 and "nn" not in cfg.controllers


def test_latin_hypercube_strata():
    data = _study(**{f"spring_{i}": {"low": 0.5, "high": 1.5} for i in range(1, 6)})
    data["sampling"] = {"method": "lhs", "samples": 8}
    s = parse_config(data).samples_table()
    for i in range(1, 6):  # one sample in each eighth of the range
        assert sorted(np.floor((s[f"spring_{i}"] - 0.5) * 8).astype(int)) == list(range(8))


# ---------------------------------------------------------------------------- execution
@pytest.mark.parametrize("name", ["pid", "nn_e2e"])
def test_member_equals_single_simulate(name):
    """A member equals its single `simulate`; for the network, the sweep's matrix-product
    layers against `simulate`'s broadcast sums (`TanhMLP.products`)."""
    grid = {"values": [0.8, 1.3]}
    data = _study(stiffness_scale=grid, payload_kg={"values": [0.0, 0.2]})
    if name != "pid":
        data = _study(stiffness_scale=grid)
        data["study"]["controllers"] = [name]
    plan = make_plan(parse_config(data))  # chunks of 2, compiled once for all these tests
    params = sw.WristParams()
    ref = sw.step_reference("ulnar", 30.0, duration=DURATION)
    from softwrist.sweep._controllers import make_controller

    controller = make_controller(name, params)
    for g, members in plan.chunks:
        raw = run_group_chunk(plan, plan.groups[g], members)
        for i, m in enumerate(members):
            s = plan.sample_of[m]
            scen = sw.make_scenario(ref, stiffness_scale=plan.samples["stiffness_scale"][s],
                                    payload=float(plan.samples["payload_kg"][s]))  # fmt: skip
            one = sw.simulate(params, controller, scen)
            for f in ("angles", "tip_deflection", "reference_model"):
                np.testing.assert_allclose(
                    raw[f][i], np.asarray(getattr(one, f)), rtol=0, atol=1e-12
                )


def test_status_per_member_not_nan():
    plan = make_plan(parse_config(_study()))
    g, members = plan.chunks[0]
    t = np.arange(5) * 1e-3
    good = np.stack([np.zeros(5), -np.linspace(0, 0.5, 5)], 1)
    raw = {"time": np.stack([t, t]), "reference": np.stack([good, good]),
           "reference_deflection": np.zeros((2, 5, 2)), "reference_model": np.zeros((2, 5, 2)),
           "angles": np.stack([good, good * np.nan]), "tip_deflection": np.zeros((2, 5, 2)),
           "finite": np.array([True, False]), "peak_angle": np.array([1.5, 0.0])}  # fmt: skip
    out = score(plan, plan.groups[g], members, raw)
    assert [STATUSES[s] for s in out["status"]] == ["diverged", "nonfinite"]
    assert out["valid"][0].any() and not out["valid"][1].any()
    assert np.all(np.isfinite(out["values"]))


def _sharded_script(out):
    return textwrap.dedent(f"""
        import jax, numpy as np
        jax.config.update("jax_enable_x64", True)
        from softwrist.sweep import make_plan, parse_config, run_group_chunk
        assert len(jax.devices()) == 2
        data = {_study(stiffness_scale={"values": [0.8, 1.0, 1.3]})!r}
        plan = make_plan(parse_config(data), devices=2, chunk_size=4)
        (g, members), = plan.chunks
        two = run_group_chunk(plan, plan.groups[g], members)
        one = run_group_chunk(plan, plan.groups[g], members, devices=jax.devices()[:1])
        np.savez({str(out)!r}, two=two["tip_deflection"], one=one["tip_deflection"])
    """)


def _env(**extra):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), str(ROOT / "rig"), env.get("PYTHONPATH", "")])
    env.update(extra)
    return env


@pytest.mark.slow
def test_sharded_equals_unsharded(tmp_path):
    out = tmp_path / "s.npz"
    env = _env(XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu")
    subprocess.run([sys.executable, "-c", _sharded_script(out)], env=env, check=True, timeout=300)
    z = np.load(out)
    assert z["two"].shape == (3, round(DURATION / 1e-3), 2)
    # equal to rounding: the two layouts (2 members per device against 4 on one) vectorise the
    # same float64 arithmetic differently (measured 1.3e-12 m at most on one machine; on
    # another 1.2e-14 m, 1.3e-9 relative on a 9e-6 m sample, so the tolerance is relative to
    # the signal's scale, 4.5e-3 m, not to each sample)
    scale = float(np.max(np.abs(z["one"])))
    np.testing.assert_allclose(z["two"], z["one"], rtol=1e-9, atol=1e-9 * scale)


_WIDE_SHARDED = """
import jax, numpy as np
jax.config.update("jax_enable_x64", True)
from softwrist.sweep import make_plan, parse_config, run_group_chunk
assert len(jax.devices()) == 2
data = {data!r}
plan = make_plan(parse_config(data), devices=2, chunk_size=128)
(g, members), = plan.chunks
raw = run_group_chunk(plan, plan.groups[g], members)
assert raw["finite"].all() and raw["tip_deflection"].shape[0] == 128
"""


@pytest.mark.slow
def test_wide_sharded_chunk_does_not_hang():
    """64 members a device on 2 host devices: the chunk size at which building the plants
    inside the sharded program deadlocked (two batched eigendecompositions each waiting on the
    thread pool the other held; softwrist.sweep._run). The subprocess must finish."""
    data = _study(stiffness_scale={"values": np.linspace(0.7, 1.3, 128).tolist()})
    env = _env(XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu")
    subprocess.run([sys.executable, "-c", _WIDE_SHARDED.format(data=data)], env=env,
                   check=True, timeout=240)  # fmt: skip


# ------------------------------------------------------------------ resume and processes
def _rows(path):
    t = read_table(path)
    return {k: t.column(k).to_pylist() for k in t.column_names}


def test_resume_after_interruption(tmp_path):
    cfg = parse_config(_study())
    calls = []

    def stop(i):
        calls.append(i)
        raise KeyboardInterrupt  # as if killed after the first chunk reached the disk

    with pytest.raises(KeyboardInterrupt):
        _command.run_sweep(cfg, str(tmp_path / "a"), progress=False, after_chunk=stop)
    assert sorted(os.listdir(tmp_path / "a" / "chunks")) == ["00000.npz"]
    s = _command.run_sweep(cfg, str(tmp_path / "a"), progress=False)
    assert (s["chunks_computed"], s["chunks_reused"]) == (1, 1)
    full = _command.run_sweep(cfg, str(tmp_path / "b"), progress=False)
    assert full["chunks_computed"] == 2
    assert _rows(s["table"]) == _rows(full["table"])
    again = _command.run_sweep(cfg, str(tmp_path / "a"), progress=False)
    assert (again["chunks_computed"], again["chunks_reused"]) == (0, 2)
    other = parse_config({**_study(), "study": {**_study()["study"], "duration_s": 0.1}})
    with pytest.raises(ValueError, match=r"^--out: "):
        _command.run_sweep(other, str(tmp_path / "a"), progress=False)


_RUNNER = """
import sys, time, json
import jax
jax.config.update("jax_enable_x64", True)  # as the softwrist command does at its start
from softwrist.sweep import _command, parse_config
data = json.loads(sys.argv[1])
pause = float(sys.argv[3])
s = _command.run_sweep(parse_config(data), sys.argv[2], progress=False, after_chunk=lambda i: time.sleep(pause))
print(json.dumps(s))
"""


@pytest.mark.slow
def test_kill_9_resume_recomputes_only_missing(tmp_path):
    data = _study(stiffness_scale={"values": [0.8, 0.9, 1.0, 1.1, 1.2, 1.3]})
    out = tmp_path / "k"
    p = subprocess.Popen(
        [sys.executable, "-c", _RUNNER, json.dumps(data), str(out), "30"], env=_env()
    )
    chunk0 = out / "chunks" / "00000.npz"
    deadline = time.time() + 240
    while not chunk0.exists() and time.time() < deadline and p.poll() is None:
        time.sleep(0.2)
    assert chunk0.exists()
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    assert sorted(os.listdir(out / "chunks")) == ["00000.npz"]  # temp files are hidden dot-files
    s = _command.run_sweep(parse_config(data), str(out), progress=False)
    assert (s["chunks_computed"], s["chunks_reused"]) == (2, 1)
    assert s["status"]["successful"] + s["status"]["diverged"] == 6


def _free_port():
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_two_processes_equal_one(tmp_path):
    data = _study(stiffness_scale={"values": [0.8, 1.0, 1.3]})
    port = _free_port()
    (tmp_path / "runner.py").write_text(_RUNNER)
    procs = []
    for i in range(2):
        # jax.distributed first (before any computation), then the same runner as above
        code = (
            "import sys; from softwrist.sweep._run import init_distributed; "
            f"init_distributed('localhost:{port}', 2, {i}); exec(open(sys.argv[4]).read())"
        )
        argv = [
            sys.executable,
            "-c",
            code,
            json.dumps(data),
            str(tmp_path / "multi"),
            "0",
            str(tmp_path / "runner.py"),
        ]
        procs.append(
            subprocess.Popen(argv, env=_env(JAX_PLATFORMS="cpu"), stdout=subprocess.PIPE, text=True)
        )
    outs = [p.communicate(timeout=300)[0] for p in procs]
    assert [p.returncode for p in procs] == [0, 0]
    summaries = [json.loads(o.strip().splitlines()[-1]) for o in outs]
    assert [s["processes"] for s in summaries] == [2, 2]
    assert sum(s["chunks_computed"] for s in summaries) == 2  # each chunk computed once
    single = _command.run_sweep(parse_config(data), str(tmp_path / "single"), progress=False)
    assert _rows(summaries[0]["table"]) == _rows(single["table"])


# ------------------------------------------------------------------------------ command
def _parser():
    p = argparse.ArgumentParser()
    _command.add_arguments(p)
    return p


def test_command_config_file_and_json(tmp_path, capsys):
    cfg = _write(
        tmp_path / "s.toml",
        f"""
        [study]
        name = "cmd"
        duration_s = {DURATION}
        chunk_size = 2
        controllers = ["pid"]
        scenarios = ["step"]
        metrics = ["steady_state_error_rad", "rmse_m"]
        [parameters]
        stiffness_scale = {{ values = [0.8, 1.0, 1.3] }}
    """,
    )
    assert _command.run(_parser().parse_args([cfg, "--out", str(tmp_path / "o"), "--json"])) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["members"] == 3 and sum(s["status"].values()) == 3
    rows = _rows(s["table"])
    assert rows["stiffness_scale"] == [0.8, 1.0, 1.3]
    assert set(rows["status"]) <= set(STATUSES)
    assert all(v is None or np.isfinite(v) for v in rows["steady_state_error_rad"])
    assert all(os.path.getsize(p) > 1000 for p in s["plots"])


def test_command_bad_arguments(tmp_path):
    bad = _write(
        tmp_path / "b.toml",
        """
        [study]
        name = "b"
        [parameters]
        stiffness_scale = { start = -0.5, stop = 1.0, num = 3 }
    """,
    )
    with pytest.raises(ValueError, match=r"^parameters\.stiffness_scale\.start: "):
        _command.run(_parser().parse_args([bad]))
    with pytest.raises(ValueError, match=r"^CONFIG: "):
        _command.run(_parser().parse_args([]))
    with pytest.raises(ValueError, match=r"^--stiffness-scale: "):
        _command.run(_parser().parse_args([bad, "--stiffness-scale", "0.5:1:3"]))
