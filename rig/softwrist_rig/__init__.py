"""Runtime for the physical softwrist rig: numpy, pyserial and OpenCV only (never JAX).

Submodules:

- ``protocol`` (COBS framing, CRC-32, commands; spec in rig/PROTOCOL.md), ``link`` (serial link
  with handshake, timeouts, set-up heartbeat, and a fake firmware for tests), ``null_link``
  (the dry run), ``emulator`` (the real firmware in simavr on a pseudo-terminal);
- ``tracking`` (ArUco marker pose -> wrist bending angles; rig/TRACKING.md), ``roi_tracker``
  (search round the last detection), ``kinematics`` (constant-curvature wrist: deflection of a
  bend, marker pose of a wrist state, the face-on fit), ``scene`` (default intrinsics, marker
  geometry, tracker factory), ``calibration`` (camera intrinsics), ``synthetic`` and
  ``synthetic_camera`` (rendered images);
- ``weights`` (the softwrist-mlp file format; rig/WEIGHTS.md), ``controller`` (numpy MLP
  runtime), ``stepper`` (tendon tension -> stepper targets, position window, rig config);
- ``runtime`` (the fixed-rate camera -> controller -> motors loop).

``_conventions`` holds the direction table and feature order shared with ``softwrist``.
"""

__version__ = "0.2.0"
