"""Controllers for the wrist: PID, the neuro-controller, sliding mode, MRAC, model-based, LQG.

Each is a final `eqx.Module` implementing [`AbstractController`][]: `init() -> state`,
`step(state, observation) -> (signed plane currents (2,) A, state)`, at the control period
`dt` (s). See `softwrist.controllers.base` for the conventions.
"""

from ._adaptive import AdaptiveNeuroController as AdaptiveNeuroController
from ._adaptive import load_shipped_network as load_shipped_network
from ._lqg import LQG as LQG
from ._model_based import ModelBased as ModelBased
from ._mrac import MRAC as MRAC
from ._neuro import NeuroController as NeuroController
from ._neuro import load_neuro_controller as load_neuro_controller
from ._neuro import save_neuro_controller as save_neuro_controller
from ._pid import PID as PID
from ._smc import SlidingMode as SlidingMode
from .base import AbstractController as AbstractController
from .base import Observation as Observation
from .base import SecondOrderModel as SecondOrderModel
from .base import nominal_model as nominal_model
