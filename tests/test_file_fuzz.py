"""Every loader of softwrist's own files raises only ValueError on a damaged file (issue 11,
"Files and arguments"): 2,000 seeded mutations of each file type, 0 escapes allowed."""

import numpy as np
import pytest

import softwrist as sw
from softwrist.controllers import load_neuro_controller, save_neuro_controller

N_MUTATIONS = 2000


def _mutations(data: bytes, n: int, seed: int):
    """Byte flips, overwritten runs, truncations and insertions, seeded."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        b = bytearray(data)
        kind = rng.integers(0, 4)
        if kind == 0:  # flip 1-8 random bits
            for _ in range(int(rng.integers(1, 9))):
                i = int(rng.integers(0, len(b)))
                b[i] ^= 1 << int(rng.integers(0, 8))
        elif kind == 1:  # overwrite a run with random bytes
            i = int(rng.integers(0, len(b)))
            k = int(rng.integers(1, 32))
            b[i : i + k] = rng.integers(0, 256, size=len(b[i : i + k]), dtype=np.uint8).tobytes()
        elif kind == 2:  # truncate
            del b[int(rng.integers(0, len(b))) :]
        else:  # insert junk
            i = int(rng.integers(0, len(b)))
            b[i:i] = rng.integers(0, 256, size=int(rng.integers(1, 16)), dtype=np.uint8).tobytes()
        yield bytes(b)


def _fuzz(tmp_path, data: bytes, load, seed: int) -> tuple[int, int]:
    path = tmp_path / "mutant"
    refused = 0
    for mutant in _mutations(data, N_MUTATIONS, seed):
        path.write_bytes(mutant)
        try:
            load(path)
        except ValueError:
            refused += 1
        # any other exception escapes and fails the test, naming its type
    return refused, N_MUTATIONS


def test_trajectory_log_mutations_raise_only_value_error(tmp_path):
    t = np.arange(1, 21) * 1e-3
    z2, z4 = np.zeros((20, 2)), np.zeros((20, 4))
    traj = sw.Trajectory(time=t, reference=z2, angles=z2 + 0.1, tip_deflection=z2, currents=z4, tensions=z4,
                         header={"source": "simulation"}, extras={"measurement": z2})  # fmt: skip
    sw.save_trajectory(tmp_path / "good.npz", traj)
    refused, n = _fuzz(tmp_path, (tmp_path / "good.npz").read_bytes(), sw.load_trajectory, seed=1)
    assert refused > 0.5 * n  # most mutations are caught (CRC, header, shapes); none escape


# numpy parses each stored array's .npy header with ast.literal_eval: a fuzzed header holding a
# backslash warns (invalid escape sequence) before numpy refuses it as a ValueError
@pytest.mark.filterwarnings("ignore:invalid escape sequence:DeprecationWarning")
def test_neuro_weight_file_mutations_raise_only_value_error(tmp_path):
    save_neuro_controller(tmp_path / "good.eqx", load_neuro_controller())
    refused, n = _fuzz(
        tmp_path, (tmp_path / "good.eqx").read_bytes(), load_neuro_controller, seed=2
    )
    assert (
        refused > 0.2 * n
    )  # a flipped bit inside a weight still loads (there is no hash); none escape
