"""Controllers by name: the one table that `compare`, the CLI, the sweeps and the tests read.

`make_controller(name, params, dt=...)` builds a controller designed on `params` (default the
nominal `WristParams()`); `CONTROLLER_NAMES` lists the names in the order the comparison prints
them, and `controller_help(name)` says what each one is. A new controller registered here with
`register_controller` is compared, swept and tested (`tests/helpers.py`) without further edits.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

from .._params import WristParams
from ._adaptive import load_shipped_network
from ._designs import (
    ADAPTIVE_FF_DESIGNS,
    LQG_DESIGNS,
    MODEL_DESIGNS,
    MRAC_DESIGNS,
    PID_DESIGNS,
    SMC_DESIGNS,
    SMC_REFERENCE_OMEGA,
    design_for,
)
from ._lqg import LQG
from ._model_based import ModelBased
from ._mrac import MRAC
from ._pid import PID
from ._point import PointOutput
from ._smc import SlidingMode
from ._stiffness import AdaptiveFeedforward
from ._trajectory import SmoothedReference
from .base import AbstractController, resolve_params

__all__ = [
    "CONTROLLER_NAMES",
    "controller_help",
    "controller_names",
    "make_controller",
    "register_controller",
]


class _Entry(NamedTuple):
    factory: Callable[[WristParams, float], AbstractController]
    help: str


_REGISTRY: dict[str, _Entry] = {}


def register_controller(
    name: str, factory: Callable[[WristParams, float], AbstractController], help: str
) -> None:
    """Add `name` -> `factory(params, dt)` to the registry (`ValueError` if taken)."""
    if not isinstance(name, str) or not name.isidentifier():
        raise ValueError(f"controller name must be an identifier, got {name!r}")
    if name in _REGISTRY:
        raise ValueError(f"controller {name!r} is already registered")
    _REGISTRY[name] = _Entry(factory, help)


def _shipped(name: str):
    return lambda params, dt: load_shipped_network(name, params, dt)


def _feedforward(adapt: bool):
    """`nn_e2e` in the feed-forward loop of its loop's shipped design, its model estimated
    online (`adapt`) or the nominal one (the same loop with adaptation off)."""

    def make(params: WristParams, dt: float) -> AbstractController:
        nn = load_shipped_network("nn_e2e", params, dt)
        design = design_for(ADAPTIVE_FF_DESIGNS, dt) or {}
        return AdaptiveFeedforward(nn, params, adapt=adapt, **design)

    return make


def _pid(params: WristParams, dt: float) -> AbstractController:
    gains = design_for(PID_DESIGNS, dt)
    if gains is None:
        return PID(params, dt=dt)
    gains = dict(gains)
    offset = gains.pop("offset", None)  # a design on a point of the hand (the rig's)
    pid = PID(params, dt=dt, **gains)
    return pid if offset is None else PointOutput(pid, offset)


def _smc(params: WristParams, dt: float) -> AbstractController:
    design = design_for(SMC_DESIGNS, dt)
    smc = SlidingMode(params, dt=dt) if design is None else SlidingMode(params, dt=dt, **design)
    omega = design_for(SMC_REFERENCE_OMEGA, dt)
    return smc if omega is None else SmoothedReference(smc, omega=omega)


def _lqg(params: WristParams, dt: float) -> AbstractController:
    design = design_for(LQG_DESIGNS, dt)
    if design is None:
        raise ValueError(
            f"lqg has shipped designs for dt in {sorted(LQG_DESIGNS)} s only, not {dt} s "
            "(softwrist._design.design_lqg makes one for another loop)"
        )
    return LQG(params, dt=dt, **design)


register_controller(
    "pid",
    _pid,
    "PID designed on the full model for this loop (1 kHz or the rig's), else pole placement",
)
register_controller(
    "nn",
    _shipped("nn_lm"),
    "the paper's neuro-controller: PID data + Levenberg-Marquardt (= nn_lm)",
)
register_controller(
    "nn_lm", _shipped("nn_lm"), "shipped network trained by Levenberg-Marquardt on PID data"
)
register_controller(
    "nn_e2e", _shipped("nn_e2e"), "shipped network trained end to end through the plant"
)
register_controller(
    "nn_ff",
    _feedforward(adapt=False),
    "nn_e2e on a smooth trajectory plus the nominal first-mode model's feed-forward",
)
register_controller(
    "nn_adaptive",
    _feedforward(adapt=True),
    "nn_ff with the feed-forward's model (springs, inertia) estimated online",
)
register_controller(
    "smc",
    _smc,
    "sliding mode, integral surface, boundary layer (at the rig's loop on a smoothed reference)",
)
register_controller(
    "mrac",
    lambda p, dt: MRAC(p, dt=dt, **(design_for(MRAC_DESIGNS, dt) or {})),
    "model-reference adaptive control (Lyapunov law)",
)
register_controller(
    "model",
    lambda p, dt: ModelBased(p, dt=dt, **(design_for(MODEL_DESIGNS, dt) or {})),
    "model-based: inverse statics + feedback",
)
register_controller(
    "lqg",
    _lqg,
    "model-based: LQR with integral action and a Kalman filter on the full modal model",
)


def controller_names() -> tuple[str, ...]:
    """Every registered name, in registration order (the built-ins are `CONTROLLER_NAMES`)."""
    return tuple(_REGISTRY)


#: the built-in controllers, in the order the comparison prints them.
CONTROLLER_NAMES = controller_names()


def controller_help(name: str) -> str:
    """One line on what controller `name` is."""
    return _entry(name).help


def _entry(name: str) -> _Entry:
    try:
        return _REGISTRY[name]
    except (KeyError, TypeError):
        raise ValueError(f"controller must be one of {controller_names()}, got {name!r}") from None


def make_controller(
    name: str, params: WristParams | None = None, *, dt: float = 1e-3
) -> AbstractController:
    """Controller `name` (see `CONTROLLER_NAMES` / `controller_help`) designed on `params`
    (default nominal) for the control period `dt` (s). **Raises** `ValueError` for an unknown
    name or a shipped network made for another `dt`."""
    entry = _entry(name)
    return entry.factory(resolve_params(params), dt)
