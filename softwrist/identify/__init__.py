"""Stiffness identification from trajectory logs: `softwrist identify`, `softwrist excite`.

**Workflow** (calibrate -> excite -> identify -> train -> export -> run):

    softwrist rig calibrate ...                        # camera intrinsics and marker (rig docs)
    softwrist excite --out plan.npz --dt 0.01 --f-high 20   # chirps and steps for the 100 Hz loop
    softwrist rig run --plan plan.npz --log run.npz    # the rig plays the plan, logs the marker
    softwrist rig sim --plan plan.npz --log hil.npz    # or the firmware in simavr (HIL log)
    softwrist identify run.npz --out identified.json --json          # global scale + damping
    softwrist identify run.npz --per-spring --json     # five springs, or why not (report)
    softwrist train --method e2e --params identified.json --out my_weights/
    softwrist export ... ; softwrist rig run ...       # the network trained on this wrist

For testing without hardware, `softwrist excite --out plan.npz --simulate run.npz
--stiffness-scale 0.8 --noise-std 5e-4` writes the log a simulated wrist would give, and
`softwrist simulate ... --noise-std M --save LOG` (writer: [`save_measured_log`][]) logs any
simulated episode with camera-like noise. (`rig run --plan` reads the plan with the rig's own
`softwrist_rig.plan.load_plan`, which needs no JAX; `train --params` reads `load_params_json`.)

See `_fit` (model, Levenberg-Marquardt, covariance, profile likelihood, identifiability),
`_logs` (what a log must hold; the noisy-log writer behind `simulate --noise-std`), `_excite`
(excitation plans) and `_params_json` (the parameter file of `identify --out` / `train --params`).
"""

from ._command import add_arguments as add_arguments
from ._command import add_excite_arguments as add_excite_arguments
from ._command import identify_logs as identify_logs
from ._command import run as run
from ._command import run_excite as run_excite
from ._excite import excitation_plan as excitation_plan
from ._excite import load_plan as load_plan
from ._excite import save_plan as save_plan
from ._excite import simulate_plan as simulate_plan
from ._fit import Identification as Identification
from ._fit import identifiability as identifiability
from ._fit import identify as identify
from ._fit import profile_interval as profile_interval
from ._logs import hil_log_data as hil_log_data
from ._logs import log_data as log_data
from ._logs import measured_log as measured_log
from ._logs import read_logs as read_logs
from ._logs import rig_log_data as rig_log_data
from ._logs import save_measured_log as save_measured_log
from ._params_json import load_params_json as load_params_json
from ._params_json import save_params_json as save_params_json
