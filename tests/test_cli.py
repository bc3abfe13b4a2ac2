"""The command line: help, open-loop simulate, bench, reproduce."""

import json

import numpy as np
import pytest

import softwrist as sw
from softwrist.cli import main


def test_help(capsys):
    assert main([]) == 0
    assert "simulate" in capsys.readouterr().out
    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0


def test_simulate_open_loop_json_and_save(capsys, tmp_path):
    path = tmp_path / "run.npz"
    args = ["simulate", "--direction", "ulnar", "--current", "0.187", "--duration", "0.5"]
    assert main([*args, "--json", "--save", str(path)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["final_angles_rad"][0] < 0 and abs(out["final_angles_rad"][1]) < 1e-12
    traj = sw.load_trajectory(path)
    assert traj.angles.shape == (500, 2)
    np.testing.assert_allclose(traj.angles[-1], out["final_angles_rad"])
    # softer springs bend further under the same current
    assert main([*args, "--json", "--stiffness-scale", "0.7"]) == 0
    soft = json.loads(capsys.readouterr().out)
    assert soft["final_tip_deflection_m"][0] < out["final_tip_deflection_m"][0]


@pytest.mark.parametrize(
    "bad", [["--duration", "-1"], ["--stiffness-scale", "nan"], ["--direction", "up"]]
)
def test_simulate_rejects_bad_arguments(bad, capsys):
    with pytest.raises(SystemExit) as e:
        main(["simulate", "--current", "0.1", *bad])
    assert e.value.code == 2


def test_bench_json(capsys):
    assert main(["bench", "grad_vs_forward", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    entry = out["grad_vs_forward"]
    assert set(entry) >= {"warm_s", "cold_s", "baseline_s", "ratio"}
    assert entry["warm_s"] > 0 and entry["ratio"] > 0
    assert main(["bench", "no_such_benchmark"]) == 2


def test_reproduce_quick(tmp_path):
    # the plant part only: the comparison and motions are covered by their own tests
    assert main(["reproduce", "--quick", "--parts", "plant", "--out", str(tmp_path)]) == 0
    results = json.loads((tmp_path / "results.json").read_text())
    assert results["plant"]["bending_frequencies_hz"][0] > 0
    assert (tmp_path / "wrist_shapes.png").stat().st_size > 1000


def test_reproduce_unknown_part(tmp_path, capsys):
    assert main(["reproduce", "--parts", "tabel2", "--out", str(tmp_path)]) == 2
    assert "tabel2" in capsys.readouterr().err


def test_output_paths_are_checked_before_the_work(tmp_path, capsys):
    # issue 11: `simulate --save /nonexistent/x` used to fail after the whole simulation
    missing = tmp_path / "no" / "such" / "folder" / "x.npz"
    for argv in (["simulate", "--save", str(missing)], ["simulate", "--current", "0.1", "--save", str(missing)],
                 ["rig", "sim", "--log", str(missing)], ["bench", "--out", str(missing)]):  # fmt: skip
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "does not exist" in err and err.count("\n") == 1, err


def test_stale_checkpoint_is_a_one_line_error(tmp_path, capsys):
    (tmp_path / "nn_lm.eqx").write_bytes(b"not a network\n")
    assert main(["train", "--method", "e2e", "--quick", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "not a softwrist neuro-controller file" in err and err.count("\n") == 1, err


def test_train_on_identified_params(tmp_path, capsys):
    # the identify -> train workflow: a parameter file (as `softwrist identify --out` writes it)
    # is the wrist the data set and the network are made on
    soft = sw.WristParams()
    # (a softer wrist makes the PID of the data set saturate: the tanh fit refuses such targets)
    soft = soft.replace(spring_stiffness=1.15 * np.asarray(soft.spring_stiffness))
    sw.save_params_json(tmp_path / "wrist.json", soft)
    args = ["train", "--method", "lm", "--quick", "--json", "--out", str(tmp_path)]
    assert main([*args, "--params", str(tmp_path / "wrist.json")]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["params"] == str(tmp_path / "wrist.json") and out["R_all"] > 0.98
    assert (tmp_path / "nn_lm.eqx").stat().st_size > 0
    assert main([*args, "--params", str(tmp_path / "missing.json")]) == 2
    assert "no such file" in capsys.readouterr().err
