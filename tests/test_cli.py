"""The command line: help, open-loop simulate, bench, reproduce, figs."""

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
    # ulnar bend in plane 0; in plane 1 the default wrist's hand sags towards flexion under the
    # palm-down forearm's gravity (no current holds it)
    assert out["final_angles_rad"][0] < 0 and out["final_angles_rad"][1] < -0.1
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
    assert entry["xla_small_loops"] is True  # import softwrist set it (softwrist/_xla_flags.py)
    assert main(["bench", "no_such_benchmark"]) == 2


def _summary_rows(printed: str, stages) -> dict[str, list[str]]:
    """The printed summary's rows (stage -> its fields), one per stage and the total."""
    lines = printed.splitlines()
    header = next(i for i, ln in enumerate(lines) if ln.split()[:1] == ["stage"])
    rows = {ln.split()[0]: ln.split() for ln in lines[header + 2 : header + 3 + len(stages)]}
    assert list(rows) == [*stages, "total"]
    return rows


def _figure_files(stems, tables) -> set[str]:
    return {f"{s}.{x}" for s in stems for x in ("png", "csv")} | {
        f"{s}.{x}" for s in tables for x in ("md", "csv")
    }


def test_reproduce_quick_every_stage(tmp_path, capsys):
    # Every stage at the quick size (~1 min on 2 shared cores, most of it compiling): the printed
    # summary parses (one row per stage whose time is the one in results.json), results.json,
    # and the figures and tables of every stage, drawn by softwrist.figures (the chain of a
    # few stages is test_reproduce_a_chain_of_stages, slow).
    from softwrist._reproduce import STAGES

    assert main(["reproduce", "--quick", "--out", str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    results = json.loads((tmp_path / "results.json").read_text())
    assert results["stages"] == list(STAGES) and results["quick"] is True
    assert results["model"]["bending_frequencies_hz"][0] > 0
    lo, hi = results["identify"]["ci95"]
    assert lo <= results["identify"]["identified"] <= hi
    assert (
        abs(results["identify"]["identified"] / results["identify"]["true_stiffness_scale"] - 1)
        < 0.05
    )
    nominal = results["compare"]["tables"]["1 kHz"]["nominal"]
    assert nominal["pid"]["status"] == "successful"
    sweep = results["sweep"]["results"]["pid"]
    assert len(sweep) == len(results["sweep"]["scales"])
    assert all(m["status"] == "successful" for m in sweep)
    rows = _summary_rows(printed, STAGES)
    for stage in STAGES:
        assert float(rows[stage][1]) == pytest.approx(results[stage]["seconds"], abs=0.06)
    total = sum(results[s]["seconds"] for s in STAGES)
    assert float(rows["total"][1]) == pytest.approx(total, abs=0.06)
    assert f"R_all pid {results['lm']['pid']['R_all']:.4f}" in printed
    assert results["dataset"]["samples"] > 0 and results["lm"]["pid"]["epochs"] >= 1
    tables = results["compare"]["tables"]
    assert len(tables) == 2 and all(set(t) == {"nominal", "disturbance"} for t in tables.values())
    assert results["compare"]["margins"][0]["dt"] == pytest.approx(1e-3)
    # the figures and tables of every stage, and the former names (docs/_gen reads them)
    chain = {"training_regression", "training_state", "step_response", "table2_rates"}
    chain |= {f"training_lm_{f}" for f in ("error", "pid")}
    model = {"wrist_shapes", "open_loop_step", "model_motions", "model_output_zeros"}
    want = _figure_files(
        chain | model | {"stiffness_sweep"}, ("table1", "table2", "design_margins")
    )
    assert set(results["figures"]["files"]) == want | {"table2.json"}
    assert json.loads((tmp_path / "table2.json").read_text()) == tables
    for f in [*results["figures"]["files"], "results.json"]:
        assert (tmp_path / f).stat().st_size > 0 and f"  {f}" in printed


@pytest.mark.slow
def test_reproduce_a_chain_of_stages(tmp_path, capsys):
    # A short chain of the real stages (the data set runs first, as lm needs it) with the
    # comparison at both rates (what notebook 04 draws): the summary parses, results.json, and
    # only the chain's figures and tables. Slow (~20 s more of the suite when it shared the
    # compiled stages of the full quick run above; alone, its own compiles).
    chain = {"training_regression", "training_state", "step_response", "table2_rates"}
    chain |= {f"training_lm_{f}" for f in ("error", "pid")}
    out = tmp_path / "figs"
    argv = ["reproduce", "--quick", "--stages", "lm,compare,figures", "--out", str(out)]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    results = json.loads((out / "results.json").read_text())
    stages = ["dataset", "lm", "compare", "figures"]
    assert results["stages"] == stages and results["quick"] is True
    rows = _summary_rows(printed, stages)
    for stage in stages:
        assert float(rows[stage][1]) == pytest.approx(results[stage]["seconds"], abs=0.06)
    assert f"R_all pid {results['lm']['pid']['R_all']:.4f}" in printed
    assert results["dataset"]["samples"] > 0 and results["lm"]["pid"]["epochs"] >= 1
    tables = results["compare"]["tables"]
    assert len(tables) == 2 and all(set(t) == {"nominal", "disturbance"} for t in tables.values())
    assert tables["1 kHz"]["nominal"]["pid"]["status"] == "successful"
    assert results["compare"]["margins"][0]["dt"] == pytest.approx(1e-3)
    files = results["figures"]["files"]
    # only the chain's figures and tables (no model, e2e or sweep ones)
    want = _figure_files(chain, ("table1", "table2", "design_margins"))
    want.add("table2.json")  # the former names stay (docs/_gen reads them)
    assert set(files) == want
    assert json.loads((out / "table2.json").read_text()) == tables
    for f in [*files, "results.json"]:
        assert (out / f).stat().st_size > 0 and f"  {f}" in printed


def test_reproduce_unknown_stage(tmp_path, capsys):
    assert main(["reproduce", "--stages", "dataset,tabel2", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "tabel2" in err and "dataset, lm" in err
    assert not (tmp_path / "results.json").exists()


def test_reproduce_former_parts_still_parse(tmp_path, capsys):
    assert main(["reproduce", "--parts", "tabel2", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "tabel2" in err and "plant" in err


def test_figs_unknown_notebook_is_one_line_listing_the_known(tmp_path, capsys):
    from softwrist.figures import NOTEBOOK_OUTPUTS

    assert main(["figs", "--only", "01_model,99_nope", "--out", str(tmp_path / "f")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "99_nope" in err
    assert all(name in err for name in NOTEBOOK_OUTPUTS)
    assert not (tmp_path / "f").exists()


def test_figs_outside_a_checkout_says_so(tmp_path, monkeypatch, capsys):
    # an installed softwrist without its sources: no notebooks/ beside the package
    import softwrist

    fake = tmp_path / "site-packages" / "softwrist"
    fake.mkdir(parents=True)
    monkeypatch.setattr(softwrist, "__file__", str(fake / "__init__.py"))
    assert main(["figs", "--quick", "--only", "01_model", "--out", str(tmp_path / "f")]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "notebooks/" in err and "checkout" in err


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
    # --quick is 50 LM epochs on 8 episodes of 3 s: R_all 0.999994 measured on this wrist
    assert out["params"] == str(tmp_path / "wrist.json") and out["R_all"] > 0.85
    assert (tmp_path / "nn_lm.eqx").stat().st_size > 0
    assert main([*args, "--params", str(tmp_path / "missing.json")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_train_rig_writes_the_rig_loop_network(tmp_path, capsys):
    # --rig: the data set at the rig's 10 ms from its loop's PID design (every tick kept), the
    # network for that period, named apart from the 1 kHz one
    from softwrist.controllers import load_neuro_controller

    args = ["train", "--method", "lm", "--rig", "--quick", "--json", "--out", str(tmp_path)]
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)
    # --quick: 8 episodes of 3 s at 100 Hz, all 300 ticks each
    assert out["dt"] == 0.01 and out["n_samples"] == 8 * 300 and out["R_all"] > 0.99
    net = load_neuro_controller(tmp_path / "nn_lm_rig.eqx")
    assert net.dt == 0.01 and not (tmp_path / "nn_lm.eqx").exists()
    # the rig loop's PID regulates the point 90 mm out on the hand, and so does its network
    from softwrist.controllers._designs import PID_DESIGNS

    assert net.offset == PID_DESIGNS[0.01]["offset"] == 0.09


def test_train_rig_e2e_starts_from_the_disc5_network(tmp_path, capsys):
    # --rig --method e2e: the shipped nn_e2e_rig regulates disc 5 (nn_ff and nn_adaptive wrap it
    # with disc 5's feed-forward), so its start is the disc-5 PID's network, trained first and
    # kept as nn_lm_rig_disc5.eqx; a start of another output is refused, not trained on
    from softwrist.controllers import load_neuro_controller, save_neuro_controller
    from softwrist.controllers._adaptive import load_shipped_network

    args = ["train", "--method", "e2e", "--rig", "--quick", "--json", "--steps", "2",
            "--out", str(tmp_path)]  # fmt: skip
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["start"] == "trained" and out["dt"] == 0.01
    start = load_neuro_controller(tmp_path / "nn_lm_rig_disc5.eqx")
    net = load_neuro_controller(tmp_path / "nn_e2e_rig.eqx")
    assert start.offset == net.offset == 0.0 and net.dt == 0.01
    assert not (tmp_path / "nn_lm_rig.eqx").exists()
    point = tmp_path / "point"
    point.mkdir()
    save_neuro_controller(point / "nn_lm_rig_disc5.eqx", load_shipped_network("nn_lm", dt=0.01))
    assert main([*args[:-1], str(point)]) == 2
    assert "point offset 0.09 m" in capsys.readouterr().err


def test_simulate_feedforward_and_the_rig_networks(capsys):
    """`--feedforward` runs the two-degree-of-freedom loop (benchmarks/nominal-ff-2026-12-24.md:
    nn_e2e settles the nominal 30 deg ulnar step in 0.444 s); `--rig` runs the shipped rig
    networks (it refused every network before they were shipped); `--feedforward` with
    `--prefilter` is a one-line error."""
    base = ["simulate", "--controller", "nn_e2e", "--json"]
    assert main([*base, "--feedforward", "--duration", "2"]) == 0
    m = json.loads(capsys.readouterr().out)
    assert m["status"] == "successful" and m["settling_time_s"] < 0.5, m
    assert m["steady_state_error_m"] < 1e-4, m
    assert main([*base, "--rig", "--duration", "1"]) == 0
    assert json.loads(capsys.readouterr().out)["status"] == "successful"
    assert main([*base, "--feedforward", "--prefilter"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--feedforward and --prefilter" in err[0]
    # nn_ff and nn_adaptive carry their own: a second one would filter and feed forward twice
    assert (
        main(["simulate", "--controller", "nn_adaptive", "--feedforward", "--duration", "1"]) == 2
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "already follows its own trajectory" in err[0]


def test_simulate_retarget(capsys):
    """`--retarget` aims nn_adaptive at the target angle on the estimated springs: on halved
    springs, 30 deg of extension, 3 s, the angle error at the end is under 0.03 rad (without it
    0.11 rad; benchmarks/retarget-2026-12-24.md: 0.013 at 5 s; the comparison on the same loop
    is tests/test_adaptive_ff.py's); it is a one-line error on a controller that estimates
    nothing and together with the orientation correction."""
    base = ["simulate", "--controller", "nn_adaptive", "--json", "--direction", "extension",
            "--stiffness-scale", "0.5", "--duration", "3", "--retarget"]  # fmt: skip
    assert main(base) == 0
    m = json.loads(capsys.readouterr().out)
    assert m["status"] == "successful" and m["steady_state_error_rad"] < 0.03, m
    for bad, says in ((["--controller", "pid"], "needs a controller that estimates"),
                      (["--orientation-tau", "0.5"], "--retarget and --orientation-tau")):  # fmt: skip
        assert main([*base, *bad]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and says in err[0], err
