"""Naming conventions shared by the simulator, the controllers, the CLI and the rig.

One place for the names that several modules must agree on. The rig package
(`softwrist_rig._conventions`) keeps its own copy, because it must not import `softwrist`;
`tests/test_conventions.py` checks that the two agree.

- **Directions.** Plane 0 is radial (+) / ulnar (-) deviation, plane 1 extension (+) / flexion
  (-); the paper's tendon pairs 1+2 radial, 4+5 ulnar, 1+4 extension, 2+5 flexion.
- **Feature order** of the neuro-controller's inputs and of the rig's weight files: the
  deflection error (m), its clamped integral (m s) and its filtered derivative (m/s).
"""

from __future__ import annotations

from types import MappingProxyType

__all__ = [
    "DIRECTIONS",
    "FEATURE_ORDER",
    "FEATURE_SETS",
    "OPPOSITE_DIRECTIONS",
    "direction_plane",
]

#: direction name -> (plane, sign) of the bending angle.
DIRECTIONS: MappingProxyType[str, tuple[int, int]] = MappingProxyType(
    {"radial": (0, 1), "ulnar": (0, -1), "extension": (1, 1), "flexion": (1, -1)}
)
#: the antagonist of each direction (a push "against the motion" acts this way).
OPPOSITE_DIRECTIONS: MappingProxyType[str, str] = MappingProxyType(
    {"radial": "ulnar", "ulnar": "radial", "extension": "flexion", "flexion": "extension"}
)
#: input features of a network, in input order.
FEATURE_ORDER: tuple[str, ...] = ("error", "integral", "derivative")
#: the neuro-controller's named input sets (`features=`) -> the features they use, in order:
#: `"error"` is the paper's error-only input, `"pid"` our (e, integral, derivative).
FEATURE_SETS: MappingProxyType[str, tuple[str, ...]] = MappingProxyType(
    {"error": FEATURE_ORDER[:1], "pid": FEATURE_ORDER}
)


def direction_plane(direction: str) -> tuple[int, int]:
    """`(plane, sign)` of `direction`; `ValueError` naming the valid ones otherwise."""
    try:
        return DIRECTIONS[direction]
    except (KeyError, TypeError):
        raise ValueError(
            f"direction must be one of {sorted(DIRECTIONS)}, got {direction!r}"
        ) from None
