"""softwrist: a differentiable tendon-driven soft continuum wrist and its neuro-controller.

Public API; implementation lives in private modules.
"""

from . import beam as beam
from . import controllers as controllers
from . import metrics as metrics
from ._compare import run_comparison as run_comparison
from ._params import FOREARM_ORIENTATIONS as FOREARM_ORIENTATIONS
from ._params import PRESETS as PRESETS
from ._params import TENDON_NAMES as TENDON_NAMES
from ._params import WristParams as WristParams
from ._params import gravity_vector as gravity_vector
from ._params import helical_spring_beam as helical_spring_beam
from ._params import spring_design_check as spring_design_check
from ._params import segment_properties as segment_properties
from ._plant import WristOutputs as WristOutputs
from ._plant import WristPlant as WristPlant
from ._plant import WristState as WristState
from ._plant import angles_from_rotations as angles_from_rotations
from ._plant import currents_for as currents_for
from ._plant import gravity_sag as gravity_sag
from ._plant import holding_currents as holding_currents
from ._plant import rotations_from_angles as rotations_from_angles
from ._simulate import DIRECTIONS as DIRECTIONS
from ._simulate import MOTIONS as MOTIONS
from ._simulate import Scenario as Scenario
from ._simulate import SimulationResult as SimulationResult
from ._simulate import make_scenario as make_scenario
from ._simulate import motion_reference as motion_reference
from ._simulate import pulse_wrench as pulse_wrench
from ._simulate import ramp_reference as ramp_reference
from ._simulate import reference_deflection as reference_deflection
from ._simulate import rig_scenario as rig_scenario
from ._simulate import simulate as simulate
from ._simulate import simulate_many as simulate_many
from ._simulate import sinusoid_reference as sinusoid_reference
from ._simulate import stack_scenarios as stack_scenarios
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

__version__ = "0.1.0"
