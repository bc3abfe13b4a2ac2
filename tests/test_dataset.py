"""PID data set: shapes, determinism, consistency with the PID law, files."""

import numpy as np
import pytest
from helpers import DATASET_DURATION, DATASET_WIDTH

from softwrist.training import PIDDataset, load_dataset, make_pid_dataset, save_dataset

# the episodes of `softwrist reproduce --quick`'s data set (tests/helpers.py), whose compiled
# PID loop then serves these too
KW = {"n_episodes": DATASET_WIDTH, "duration": DATASET_DURATION, "stride": 20}


@pytest.fixture(scope="module")
def small():
    return make_pid_dataset(seed=3, **KW)


def test_shapes_and_metadata(small):
    n_ticks = round(DATASET_DURATION / 1e-3)
    expected = sum(len(range(d["offset"], n_ticks, 20)) for d in small.meta["episodes"])
    assert small.x.shape == (expected, 3) and small.y.shape == (expected,)
    assert small.episode.shape == (expected,) and set(np.unique(small.episode)) == set(
        range(DATASET_WIDTH)
    )
    assert small.inputs("error").shape == (expected, 1) and small.inputs("pid").shape == (
        expected,
        3,
    )
    assert [d["direction"] for d in small.meta["episodes"]] == [
        "radial",
        "ulnar",
        "extension",
        "flexion",
    ] * (DATASET_WIDTH // 4)
    assert small.meta["stats"]["n_samples"] == expected
    for d in small.meta["episodes"]:
        assert 5.0 <= d["angle_deg"] <= 45.0 and 0.7 <= d["stiffness_scale"] <= 1.3
    with pytest.raises(ValueError, match="features"):
        small.inputs("bogus")


def test_deterministic_from_seed(small):
    again = make_pid_dataset(seed=3, **KW)
    np.testing.assert_array_equal(again.x, small.x)
    np.testing.assert_array_equal(again.y, small.y)
    other = make_pid_dataset(seed=4, **KW)
    assert other.meta["episodes"] != small.meta["episodes"]


def test_targets_are_the_pid_law_of_the_features(small):
    # the logged features are the PID's own filter signals, so the current is a function of them
    pid = small.meta["pid"]
    e, i, d = small.x.T
    u = np.clip(
        pid["kp"] * e + pid["ki"] * i + pid["kd"] * d, -pid["current_limit"], pid["current_limit"]
    )
    np.testing.assert_allclose(small.y, u, rtol=0, atol=1e-12)


def test_save_load_roundtrip(small, tmp_path):
    npz, js = save_dataset(tmp_path / "ds.npz", small)
    assert npz.endswith("ds.npz") and js.endswith("ds.json")
    back = load_dataset(tmp_path / "ds")
    assert isinstance(back, PIDDataset)
    np.testing.assert_array_equal(back.x, small.x)
    assert back.meta["settings"] == small.meta["settings"]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".tmp")]
    (tmp_path / "ds.json").write_text('{"format": "other"}')
    with pytest.raises(ValueError, match="not a"):
        load_dataset(tmp_path / "ds")
    with pytest.raises(ValueError):
        load_dataset(tmp_path / "missing")


@pytest.mark.parametrize(
    "kw",
    [
        {"n_episodes": 0},
        {"stride": 0},
        {"duration": 0.5},
        {"stiffness_spread": 0.95},
        {"amplitude_min": 50.0, "amplitude_max": 45.0},
        {"seed": 1.5},
    ],
)
def test_bad_arguments(kw):
    with pytest.raises(ValueError):
        make_pid_dataset(**kw)


def test_pid_of_another_loop_or_type_is_refused():
    from softwrist import make_controller
    from softwrist.controllers import PID
    from softwrist.controllers._designs import RIG_PID_DISC5

    with pytest.raises(ValueError, match="dt = 0.01"):
        make_pid_dataset(pid=PID(dt=0.01, **RIG_PID_DISC5))  # the data set's dt is 1 ms
    with pytest.raises(ValueError, match="PID"):
        make_pid_dataset(pid=make_controller("lqg"))
    # the registry's rig PID regulates a point on the hand: not a disc-5 teacher
    with pytest.raises(ValueError, match="PID, got PointOutput"):
        make_pid_dataset(pid=make_controller("pid", dt=0.01), dt=0.01)


@pytest.fixture(scope="module")
def point():
    # the rig loop's PID of the point 90 mm out on the hand, at the rig's rate
    from softwrist._simulate import RIG_DT
    from softwrist.controllers import PID
    from softwrist.controllers._designs import PID_DESIGNS

    gains = dict(PID_DESIGNS[RIG_DT])
    offset = gains.pop("offset")
    pid = PID(dt=RIG_DT, **gains)
    kw = dict(KW, stride=2, n_episodes=4)
    ds = make_pid_dataset(seed=3, dt=RIG_DT, pid=pid, offset=offset, **kw)
    return ds, pid, offset, kw


def test_point_data_are_the_error_the_point_pid_saw(point):
    """With `offset` the logged error is the point's, `(r5 + a theta_r) - (y5 + a theta)`, and
    the currents are the PID law of its features (so the PID saw that error); the episodes are
    those of the same seed, whose disc-5 error is another signal."""
    import softwrist as sw
    from softwrist._simulate import RIG_DT

    ds, pid, offset, kw = point
    assert ds.meta["settings"]["offset_m"] == offset
    g = ds.meta["pid"]
    e, i, d = ds.x.T
    u = np.clip(g["kp"] * e + g["ki"] * i + g["kd"] * d, -g["current_limit"], g["current_limit"])
    np.testing.assert_allclose(ds.y, u, rtol=0, atol=1e-12)
    # a step episode without a push again, by hand: PointOutput(PID) on its draw
    b, draw = next((b, d) for b, d in enumerate(ds.meta["episodes"])
                   if d["reference"] == "step" and d["disturbance_start_s"] is None)  # fmt: skip
    ref = sw.step_reference(
        draw["direction"], draw["angle_deg"], duration=kw["duration"], dt=RIG_DT
    )
    scen = sw.make_scenario(ref, stiffness_scale=draw["stiffness_scale"],
                            payload=draw["payload_kg"], hold=0.0)  # fmt: skip
    res = sw.simulate(sw.WristParams(), sw.controllers.PointOutput(pid, offset), scen)
    plane = sw.DIRECTIONS[draw["direction"]][0]
    seen = (np.asarray(res.reference_deflection) + offset * np.asarray(res.reference)
            - np.asarray(res.tip_deflection) - offset * np.asarray(res.angles))[:, plane]  # fmt: skip
    first = ds.x[ds.episode == b, 0]
    np.testing.assert_allclose(first, seen[draw["offset"] :: kw["stride"]], rtol=0, atol=1e-12)
    disc5 = (np.asarray(res.reference_deflection) - np.asarray(res.tip_deflection))[:, plane]
    assert np.max(np.abs(first - disc5[draw["offset"] :: kw["stride"]])) > 1e-3


def test_point_offset_is_checked():
    with pytest.raises(ValueError, match="offset"):
        make_pid_dataset(offset=-0.01, **KW)
