"""softwrist: a differentiable tendon-driven soft continuum wrist and its neuro-controller.

Public API; implementation lives in private modules.
"""

from . import beam as beam
from . import controllers as controllers
from . import identify as identify
from . import metrics as metrics
from . import sweep as sweep
from . import training as training
from ._atomic import atomic_open as atomic_open
from ._compare import SCENARIO_NAMES as SCENARIO_NAMES
from ._compare import comparison_scenarios as comparison_scenarios
from ._compare import format_table as format_table
from ._compare import run_comparison as run_comparison
from ._conventions import DIRECTIONS as DIRECTIONS
from ._conventions import FEATURE_ORDER as FEATURE_ORDER
from ._conventions import OPPOSITE_DIRECTIONS as OPPOSITE_DIRECTIONS
from ._episode import METRIC_KEYS as METRIC_KEYS
from ._episode import episode_metrics as episode_metrics
from ._export import controller_to_spec as controller_to_spec
from ._export import export_controller as export_controller
from ._export import spec_to_controller as spec_to_controller
from ._params import FOREARM_ORIENTATIONS as FOREARM_ORIENTATIONS
from ._params import PRESETS as PRESETS
from ._params import TENDON_NAMES as TENDON_NAMES
from ._params import WristParams as WristParams
from ._params import gravity_vector as gravity_vector
from ._params import helical_spring_beam as helical_spring_beam
from ._params import segment_properties as segment_properties
from ._params import spring_design_check as spring_design_check
from ._plant import WristOutputs as WristOutputs
from ._plant import WristPlant as WristPlant
from ._plant import WristState as WristState
from ._plant import angles_from_rotations as angles_from_rotations
from ._plant import currents_for as currents_for
from ._plant import gravity_sag as gravity_sag
from ._plant import holding_currents as holding_currents
from ._plant import rotations_from_angles as rotations_from_angles
from ._simulate import DIVERGED_ANGLE_RAD as DIVERGED_ANGLE_RAD
from ._simulate import MOTIONS as MOTIONS
from ._simulate import RESULTS as RESULTS
from ._simulate import Scenario as Scenario
from ._simulate import SimulationFailed as SimulationFailed
from ._simulate import SimulationResult as SimulationResult
from ._simulate import make_scenario as make_scenario
from ._simulate import motion_reference as motion_reference
from ._simulate import pulse_wrench as pulse_wrench
from ._simulate import ramp_reference as ramp_reference
from ._simulate import reference_deflection as reference_deflection
from ._simulate import rig_scenario as rig_scenario
from ._simulate import simulate as simulate
from ._simulate import simulate_many as simulate_many
from ._simulate import simulate_open_loop as simulate_open_loop
from ._simulate import sinusoid_reference as sinusoid_reference
from ._simulate import stack_scenarios as stack_scenarios
from ._simulate import status_names as status_names
from ._simulate import step_reference as step_reference
from ._tendon import moments_from_tension as moments_from_tension
from ._tendon import plane_to_motor as plane_to_motor
from ._tendon import tension_from_current as tension_from_current
from ._tendon import tension_from_position as tension_from_position
from ._trajlog import TRAJECTORY_FORMAT as TRAJECTORY_FORMAT
from ._trajlog import TRAJECTORY_FORMAT_VERSION as TRAJECTORY_FORMAT_VERSION
from ._trajlog import Trajectory as Trajectory
from ._trajlog import load_trajectory as load_trajectory
from ._trajlog import save_trajectory as save_trajectory
from .controllers import CONTROLLER_NAMES as CONTROLLER_NAMES
from .controllers import make_controller as make_controller
from .identify import load_params_json as load_params_json
from .identify import save_params_json as save_params_json
from .sweep import run_sweep as run_sweep
from .training import fit_lm as fit_lm
from .training import make_pid_dataset as make_pid_dataset
from .training import train_e2e as train_e2e

__version__ = "0.1.0"
