"""Numpy runtime of the plane controller: the feature filter and the MLP, both planes.

The weights and their file format live in :mod:`softwrist_rig.weights` (``rig/WEIGHTS.md``);
this module evaluates a loaded :class:`~softwrist_rig.weights.MLPSpec` tick by tick.  The old
import path is kept: every public name of ``weights`` is re-exported here, so
``from softwrist_rig.controller import MLPSpec, load_weights`` works as before.

Nothing here imports JAX or ``softwrist``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ._conventions import FEATURE_ORDER
from .weights import (
    ACTIVATIONS,
    ENCODINGS,
    FEATURES,
    FORMAT_NAME,
    FORMAT_VERSION,
    PLANE_MAPPING,
    MLPSpec,
    canonical_bytes,
    encode,
    load_weights,
    random_spec,
    save_weights,
    spec_hash,
)

__all__ = [
    "ACTIVATIONS",
    "ENCODINGS",
    "FEATURES",
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "PLANE_MAPPING",
    "ControllerState",
    "MLPController",
    "MLPSpec",
    "canonical_bytes",
    "encode",
    "load_weights",
    "plane_to_motor",
    "random_spec",
    "save_weights",
    "spec_hash",
]


@dataclasses.dataclass(frozen=True)
class ControllerState:
    """Feature state of both planes: arrays of shape (2,), in the controller's dtype.

    - `e_prev`: previous error, m.  `integral`: I, m s.  `deriv`: filtered D, m/s.
    - `started`: False before the first tick (then e_{-1} = e_0).
    """

    e_prev: np.ndarray
    integral: np.ndarray
    deriv: np.ndarray
    started: bool = False


def plane_to_motor(u) -> np.ndarray:
    """Signed plane commands (2,) in A -> motor currents (4,) >= 0 for motors 1, 2, 4, 5.

    Plane 0 > 0 (radial) pulls motors 1+2, < 0 (ulnar) pulls 4+5; plane 1 > 0 (extension)
    pulls 1+4, < 0 (flexion) pulls 2+5.  Each motor of the active pair gets ``|u|``; a motor
    in both active pairs gets the sum (as ``softwrist._tendon.plane_to_motor``).
    """
    u = np.asarray(u)
    if u.shape != (2,):
        raise ValueError(f"plane commands must have shape (2,), got {u.shape}")
    pos, neg = np.maximum(u, 0), np.maximum(-u, 0)
    return np.array([pos[0] + pos[1], pos[0] + neg[1], neg[0] + pos[1], neg[0] + neg[1]], u.dtype)


class MLPController:
    """Numpy runtime of a :class:`MLPSpec` for both planes, with explicit state.

    ``dtype=np.float32`` evaluates everything (features too) in float32, as the C header does
    on AVR; the default float64 is the reference.

    The error is the caller's to form: disc 5's deflection error, or for a spec with
    ``point_offset`` a > 0 the point's, ``(r_5 - y_5) + a (theta_r - theta)`` (as
    :class:`~softwrist_rig.runtime.RigRuntime` does).

    Usage::

        ctrl = MLPController(load_weights("weights.json"))
        state = ctrl.init()
        u, state = ctrl.step(state, error)   # error (2,) m -> u (2,) A
        currents = ctrl.plane_to_motor(u)    # (4,) A for motors 1, 2, 4, 5
    """

    def __init__(self, spec: MLPSpec, dtype=np.float64):
        if not isinstance(spec, MLPSpec):
            raise ValueError(f"spec must be an MLPSpec, got {type(spec).__name__}")
        dtype = np.dtype(dtype)
        if dtype not in (np.dtype(np.float32), np.dtype(np.float64)):
            raise ValueError(f"dtype must be float32 or float64, got {dtype}")
        self.spec = spec
        self.dtype = dtype
        c = dtype.type
        self._w = [np.asarray(w, dtype) for w in spec.weights]
        self._wt = [np.ascontiguousarray(w.T) for w in self._w]
        self._b = [np.asarray(b, dtype) for b in spec.biases]
        self._tanh = [a == "tanh" for a in spec.activations]
        self._scale = c(spec.output_scale)
        self._dt = c(spec.dt)
        self._alpha = c(spec.derivative_alpha)
        self._one_minus_alpha = c(1) - self._alpha
        self._imax = c(spec.integral_limit)
        self._feat = [FEATURE_ORDER.index(f) for f in spec.features]
        self._in_scales = np.asarray(spec.input_scales, dtype)

    def init(self) -> ControllerState:
        z = np.zeros(2, self.dtype)
        return ControllerState(z, z, z, False)

    def features(
        self, state: ControllerState, error, dt: float | None = None
    ) -> tuple[np.ndarray, ControllerState]:
        """Scaled network inputs (2, n_in) and the new state for errors (2,) in m.

        `dt`: the time since the previous update, s, as measured by the caller; ``None`` (the
        default) is the spec's period, with bit-for-bit the arithmetic of the C header.  After
        a dropout of N ticks the caller passes (N + 1) dt, so the integral grows by e (N + 1) dt
        and the derivative is the slope over that time, not N + 1 times it.
        """
        e = np.asarray(error, dtype=self.dtype)
        if e.shape != (2,):
            raise ValueError(f"error must have shape (2,) (one per plane, m), got {e.shape}")
        if dt is None:
            h, alpha, one_minus_alpha = self._dt, self._alpha, self._one_minus_alpha
        else:
            dt = float(dt)
            if not (math.isfinite(dt) and dt > 0):
                raise ValueError(f"dt must be a finite time > 0 s, got {dt}")
            c = self.dtype.type
            h = c(dt)
            alpha = c(math.exp(-dt / self.spec.tau_d))
            one_minus_alpha = c(1) - alpha
        e_prev = state.e_prev if state.started else e
        i = np.clip(state.integral + e * h, -self._imax, self._imax)
        # Same operation order as the C header: a*D + ((1-a)*(e - e_prev)) / dt.
        d = alpha * state.deriv + one_minus_alpha * (e - e_prev) / h
        raw = np.stack([e, i, d], axis=1)  # (2, 3)
        x = raw[:, self._feat] / self._in_scales
        return x, ControllerState(e, i, d, True)

    def forward(self, x) -> np.ndarray:
        """Plane commands (A) for scaled inputs (..., n_in) -> (...)."""
        h = np.asarray(x, self.dtype)
        for wt, b, t in zip(self._wt, self._b, self._tanh):
            h = h @ wt + b
            if t:
                h = np.tanh(h)
        return self._scale * h[..., 0]

    def step(
        self, state: ControllerState, error, dt: float | None = None
    ) -> tuple[np.ndarray, ControllerState]:
        """One tick: errors (2,) in m -> plane commands (2,) in A, and the new state.

        `dt`: measured time since the previous update, s (see :meth:`features`).
        """
        x, state = self.features(state, error, dt)
        return self.forward(x), state

    @staticmethod
    def plane_to_motor(u) -> np.ndarray:
        """See :func:`plane_to_motor`."""
        return plane_to_motor(u)
