"""Conventions the rig shares with the ``softwrist`` model: bending directions and features.

This is the rig's own copy (``softwrist_rig`` imports nothing of ``softwrist``); the model keeps
the same table in ``softwrist/_conventions.py`` and a test there checks that both agree.

- Plane 0 is radial (+) / ulnar (-) deviation, plane 1 extension (+) / flexion (-)
  (rig/TRACKING.md, "Frames"; the plant's ``softwrist._tendon`` wires the motors the same way).
- The controller's feature vector is ``[error, integral, derivative]`` of the error of the
  point it regulates (disc 5's deflection, or a point beyond it on the hand: ``point_offset``),
  in that order (rig/WEIGHTS.md); a network uses a prefix-free subset in this order.
"""

from __future__ import annotations

from types import MappingProxyType

__all__ = ["DIRECTIONS", "FEATURE_ORDER", "OPPOSITE_DIRECTIONS"]

#: Direction name -> (bending plane, sign of the angle in that plane).
DIRECTIONS = MappingProxyType(
    {
        "radial": (0, 1),
        "ulnar": (0, -1),
        "extension": (1, 1),
        "flexion": (1, -1),
    }
)

#: Direction name -> the direction of the same plane with the other sign.
OPPOSITE_DIRECTIONS = MappingProxyType(
    {
        "radial": "ulnar",
        "ulnar": "radial",
        "extension": "flexion",
        "flexion": "extension",
    }
)

#: Names of the controller's input features, in input order.
FEATURE_ORDER = ("error", "integral", "derivative")
