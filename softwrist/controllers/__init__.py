"""Controllers for the wrist: PID, the neuro-controllers, sliding mode, MRAC, model-based, LQG.

Each is a final `eqx.Module` implementing [`AbstractController`][]: `init() -> state`,
`step(state, observation) -> (signed plane currents (2,) A, state)`, at the control period
`dt` (s). The filtered-feedback laws share [`AbstractFilteredController`][] (error and rate
filters, current limit); the networks share [`TanhMLP`][]. Build one by name with
[`make_controller`][]. See `softwrist.controllers.base` for the conventions.
"""

from ._adaptive import AdaptiveLawState as AdaptiveLawState
from ._adaptive import AdaptiveNeuroController as AdaptiveNeuroController
from ._adaptive import load_shipped_network as load_shipped_network
from ._lqg import LQG as LQG
from ._mlp import TanhMLP as TanhMLP
from ._mlp import with_products as with_products
from ._model_based import ModelBased as ModelBased
from ._mrac import MRAC as MRAC
from ._neuro import NeuroController as NeuroController
from ._neuro import load_neuro_controller as load_neuro_controller
from ._neuro import save_neuro_controller as save_neuro_controller
from ._pid import PID as PID
from ._point import PointOutput as PointOutput
from ._point import point_observation as point_observation
from ._registry import CONTROLLER_NAMES as CONTROLLER_NAMES
from ._registry import controller_help as controller_help
from ._registry import controller_names as controller_names
from ._registry import make_controller as make_controller
from ._registry import register_controller as register_controller
from ._smc import SlidingMode as SlidingMode
from ._stiffness import AdaptiveFeedforward as AdaptiveFeedforward
from ._stiffness import AdaptiveFeedforwardState as AdaptiveFeedforwardState
from ._trajectory import FEEDFORWARD_REFERENCE as FEEDFORWARD_REFERENCE
from ._trajectory import SmoothedReference as SmoothedReference
from ._trajectory import SmoothedState as SmoothedState
from .base import AbstractController as AbstractController
from .base import AbstractFilteredController as AbstractFilteredController
from .base import FilteredState as FilteredState
from .base import Observation as Observation
from .base import SecondOrderModel as SecondOrderModel
from .base import nominal_model as nominal_model
