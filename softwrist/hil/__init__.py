"""Hardware-in-the-loop: the rig's host software and real firmware (in simavr) around the JAX
plant. `run_hil` is the run; the bridge (`EmulatedWrist`, `EmulatedCamera`) carries the plant's
explicit state between firmware status reads; the scene and controllers are the rig's."""

from ._bench import bench_hil_emulation as bench_hil_emulation
from ._bench import bench_rig_host_path as bench_rig_host_path
from ._bridge import PLANT_DT as PLANT_DT
from ._bridge import BridgeState as BridgeState
from ._bridge import EmulatedCamera as EmulatedCamera
from ._bridge import EmulatedWrist as EmulatedWrist
from ._bridge import tension_from_steps as tension_from_steps
from ._controllers import HIL_RATE_HZ as HIL_RATE_HZ
from ._controllers import SpecController as SpecController
from ._controllers import holding_integral as holding_integral
from ._controllers import tanh_pid_spec as tanh_pid_spec
from ._run import DIVERGED_RAD as DIVERGED_RAD
from ._run import HIL_HOLD_S as HIL_HOLD_S
from ._run import HIL_NOISE_FRAMES as HIL_NOISE_FRAMES
from ._run import HILDiverged as HILDiverged
from ._run import HILUnavailable as HILUnavailable
from ._run import hil_available as hil_available
from ._run import run_hil as run_hil
from ._scene import DEFAULT_INTRINSICS as DEFAULT_INTRINSICS
from ._scene import MARKER_ID as MARKER_ID
from ._scene import MARKER_LENGTH_M as MARKER_LENGTH_M
from ._scene import MARKER_OFFSET_M as MARKER_OFFSET_M
from ._scene import TRACKERS as TRACKERS
from ._scene import ZERO_POSE as ZERO_POSE
from ._scene import make_tracker as make_tracker
from ._scene import scene as scene
