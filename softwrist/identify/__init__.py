"""Stiffness identification from trajectory logs: `softwrist identify`, `softwrist excite`.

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
from ._logs import log_data as log_data
from ._logs import measured_log as measured_log
from ._logs import read_logs as read_logs
from ._logs import save_measured_log as save_measured_log
from ._params_json import load_params_json as load_params_json
from ._params_json import save_params_json as save_params_json
