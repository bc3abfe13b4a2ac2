"""Every rig loader refuses corrupted input with ValueError only (issue 11, item 6): 2,000
mutations per file type, 0 escapes. A mutation that is still a valid file may load; one that
loads must load to something that passes the type's own validation (the loader's job)."""

import json

import numpy as np
import pytest

from softwrist_rig.calibration import CameraCalibration, load_calibration, save_calibration
from softwrist_rig.controller import encode, load_weights, random_spec
from softwrist_rig.stepper import TendonStepperMap, load_rig_config, save_rig_config

N = 2000


@pytest.mark.parametrize("fmt,suffix", [("json", ".json"), ("npz", ".npz"), ("c-header", ".h")])
def test_weights_fuzz(fuzz_loader, fmt, suffix):
    data = encode(random_spec(3, (5, 7), seed=4), fmt)
    accepted, refused = fuzz_loader(load_weights, data, suffix, N, seed=1)
    print(f"weights {fmt}: {N} mutations, {refused} refused, {accepted} loaded, 0 escapes")
    assert refused + accepted == N and refused > 0.9 * N


def test_calibration_fuzz(fuzz_loader, tmp_path):
    k = np.array([[615.0, 0, 320], [0, 612.0, 240], [0, 0, 1]])
    cal = CameraCalibration(k, np.array([0.08, -0.15, 0.001, -0.0005, 0.05]), (640, 480), 0.2,
                            {"kind": "chessboard"}, 12)  # fmt: skip
    save_calibration(tmp_path / "cal.json", cal)
    data = (tmp_path / "cal.json").read_bytes()
    accepted, refused = fuzz_loader(load_calibration, data, ".json", N, seed=2)
    print(f"calibration: {N} mutations, {refused} refused, {accepted} loaded, 0 escapes")
    assert refused + accepted == N


def test_rig_config_fuzz(fuzz_loader, tmp_path):
    save_rig_config(tmp_path / "rig.json", TendonStepperMap())
    data = (tmp_path / "rig.json").read_bytes()
    accepted, refused = fuzz_loader(load_rig_config, data, ".json", N, seed=3)
    print(f"rig config: {N} mutations, {refused} refused, {accepted} loaded, 0 escapes")
    assert refused + accepted == N


@pytest.mark.parametrize(
    "doc,match",
    [
        ([], "JSON object"),
        ({"format": "softwrist-rig-config", "version": 1, "tendon_stepper": {"zero_steps": [1e400, 0, 0, 0]}}, "zero_steps"),
        ({"format": "softwrist-rig-config", "version": 1, "tendon_stepper": {"zero_steps": [7000, 0, 0, 0]}}, "window"),
        ({"format": "softwrist-rig-config", "version": 1, "tendon_stepper": {"zero_steps": [1.5, 0, 0, 0]}}, "zero_steps"),
        ({"format": "softwrist-rig-config", "version": 1, "tendon_stepper": {"direction": "abcd"}}, "direction"),
    ],
)  # fmt: skip
def test_rig_config_bad_values_are_one_line_errors(tmp_path, doc, match):
    p = tmp_path / "rig.json"
    p.write_text(json.dumps(doc).replace("Infinity", "1e400"))
    with pytest.raises(ValueError, match=match) as e:
        load_rig_config(p)
    assert "\n" not in str(e.value)


def test_calibration_huge_image_size_is_a_one_line_error(tmp_path):
    k = np.array([[615.0, 0, 320], [0, 612.0, 240], [0, 0, 1]])
    cal = CameraCalibration(k, np.zeros(5), (640, 480), 0.2, {}, 3)
    save_calibration(tmp_path / "cal.json", cal)
    text = (tmp_path / "cal.json").read_text().replace("640", "1e400", 1)
    (tmp_path / "cal.json").write_text(text)
    with pytest.raises(ValueError, match="image_size") as e:
        load_calibration(tmp_path / "cal.json")
    assert "\n" not in str(e.value)
