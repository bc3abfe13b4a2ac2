"""Notebooks 05-07: their `OUTPUTS` lists agree with the registry (`softwrist.figures`); the
HIL-log reconstruction they identify from is exact. The notebooks themselves are executed by
tests/test_notebooks.py (through `softwrist figs`, on a real kernel)."""

from __future__ import annotations

import ast
import pathlib

import pytest

NOTEBOOKS = pathlib.Path(__file__).resolve().parent.parent / "notebooks"
NAMES = ["05_sweeps", "06_identification", "07_rig_hil"]


def promised_outputs(path: pathlib.Path) -> list[str]:
    """The notebook's module-level `OUTPUTS = [...]` (a literal list of file names)."""
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == "OUTPUTS" for t in node.targets
        ):
            names = ast.literal_eval(node.value)
            assert isinstance(names, list) and names and all(isinstance(n, str) for n in names)
            return names
    raise AssertionError(f"{path.name}: no module-level OUTPUTS = [...]")


@pytest.mark.parametrize("name", NAMES)
def test_outputs_are_declared(name):
    names = promised_outputs(NOTEBOOKS / f"{name}.py")
    assert len(set(names)) == len(names)
    assert all(n.endswith((".png", ".csv")) for n in names)
    # every figure comes with its plotted data
    assert {n[:-4] for n in names if n.endswith(".png")} == {
        n[:-4] for n in names if n.endswith(".csv")
    }
    # and the notebook's own list is the registry's (what `softwrist figs` and the runner check)
    from softwrist.figures import output_files

    assert sorted(names) == sorted(output_files(name))


# "rest" (older logs) is the same reconstruction from another start: slow, to keep the fast suite
# in its budget; "static" is the start of every log `rig sim` writes now
@pytest.mark.parametrize("plant_start", [pytest.param("rest", marks=pytest.mark.slow), "static"])
def test_hil_log_data_reconstructs_the_bridge_input_exactly(plant_start):
    """What notebook 06 relies on: a HIL-like log (the bridge's plant advanced on an irregular
    firmware clock, tension linear over each advance) identified through `hil_log_data` gives
    back the hidden stiffness factor from the plant's own deflection to rounding, and the camera
    signal is what `signal="measured"` fits; both for a plant that starts straight with slack
    tendons (older logs) and for the held start of `run_hil` (`plant_start` "static": at rest
    in the equilibrium of the first tension, under gravity)."""
    import jax
    import numpy as np

    import softwrist as sw
    from softwrist.hil import EmulatedWrist

    jax.config.update("jax_enable_x64", True)
    base = sw.WristParams()
    truth = 0.85
    wrist = EmulatedWrist(base.replace(spring_stiffness=base.spring_stiffness * truth))
    rng = np.random.default_rng(3)
    uptime = np.concatenate([[5], 5 + np.cumsum(rng.integers(12, 29, size=130))])  # ms, irregular
    uptime[40] = uptime[39]  # two statuses on the same millisecond (an advance of no substep)
    tension0 = np.array([4.0, 1.0, 3.0, 0.5]) + 2.0 * np.sin(np.arange(4))  # the k = 0 tension
    state = wrist.init(tension0 if plant_start == "static" else None)
    rec = {"time": [], "tip": [], "tension": []}
    for k, ms in enumerate(uptime):
        tension = np.array([4.0, 1.0, 3.0, 0.5]) + 2.0 * np.sin(0.3 * k + np.arange(4))
        state, out = wrist.step(state, tension, int(ms))
        rec["time"].append(state.time)
        rec["tip"].append(np.asarray(out.tip_deflection))
        rec["tension"].append(tension)
    t = np.asarray(rec["time"])
    tip = np.asarray(rec["tip"])
    n = t.size
    camera = tip + 2e-5 * rng.standard_normal(tip.shape)
    camera[10] = np.nan  # a lost marker
    traj = sw.Trajectory(
        time=np.arange(n) * 0.02, reference=np.zeros((n, 2)), angles=np.zeros((n, 2)),
        tip_deflection=tip, currents=np.zeros((n, 4)), tensions=np.asarray(rec["tension"]),
        header={"source": "hil", "metadata": {"plant_start": plant_start}},
        extras={"plant_time": t, "measured_tip_deflection": camera},
    )  # fmt: skip
    d_truth = sw.identify.hil_log_data(traj, signal="truth")
    d_cam = sw.identify.hil_log_data(traj, signal="measured")
    assert d_truth.actuation == "tension" and d_truth.dt == 1e-3
    assert (d_truth.start is None) == (plant_start == "rest")
    assert d_truth.currents.shape == (round(t[-1] / 1e-3), 4)
    assert int(d_truth.mask.sum()) == n - 2  # the first tick (plant time 0) and one duplicate
    assert int(d_cam.mask.sum()) == n - 3  # and the lost marker
    ident = sw.identify.identify([d_truth])
    assert abs(ident.factors["stiffness_scale"] - truth) < 1e-8
    assert ident.residual_rms_m < 1e-10
    sim = sw.Trajectory(time=traj.time, reference=traj.reference, angles=traj.angles,
                        tip_deflection=tip, currents=traj.currents, tensions=traj.tensions,
                        header={"source": "simulation"}, extras=traj.extras)  # fmt: skip
    with pytest.raises(ValueError, match="not 'hil'"):
        sw.identify.hil_log_data(sim)
