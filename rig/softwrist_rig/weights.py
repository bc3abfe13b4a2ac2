"""Neuro-controller weights: the ``softwrist-mlp`` specification and its three file encodings.

The controller is a small MLP that maps one bending plane's feature vector to that plane's
signed motor-current command (A); the same weights serve both planes (paper section 4: 3 hidden
layers of 5, 7, 10 tansig neurons).  Features are computed per plane from the error ``e_k`` (m,
reference minus measurement) of the point the network regulates, every tick of length ``dt``
(s): disc 5's deflection, or, with ``point_offset`` a > 0, the point a metres beyond disc 5 on
the hand's axis, ``e = (r_5 - y_5) + a (theta_r - theta)`` (``theta`` the bending angles)::

    I_k = clip(I_{k-1} + e_k dt, -I_max, I_max)                     (I_{-1} = 0)
    D_k = a D_{k-1} + (1 - a) (e_k - e_{k-1}) / dt,  a = exp(-dt / tau_d)   (D_{-1} = 0, e_{-1} = e_0)
    x_k = [e_k / s_e, I_k / s_I, D_k / s_D]  restricted to ``features``
    u_k = output_scale * act_L(W_L ... act_1(W_1 x_k + b_1) ... + b_L)

The format (``rig/WEIGHTS.md``) is versioned (version 1: disc 5; version 2: a point beyond it)
and self-describing, with a SHA-256 over a canonical byte encoding of its content, in three
encodings: ``json`` (exact float64 via ``repr``), ``npz`` (no pickle) and ``c-header`` (float32
C99 for avr-gcc, with the exact JSON embedded in a comment so the file also loads back
exactly).

Nothing here imports JAX or ``softwrist``; the training side writes the same format.  The
numpy runtime that evaluates a spec is :mod:`softwrist_rig.controller`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import itertools
import json
import math
import os
import re
import string
import struct
import zipfile
import zlib
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path

import numpy as np

from ._atomic import atomic_open
from ._conventions import FEATURE_ORDER

__all__ = [
    "ACTIVATIONS",
    "ENCODINGS",
    "FEATURES",
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "PLANE_MAPPING",
    "MLPSpec",
    "canonical_bytes",
    "encode",
    "load_weights",
    "random_spec",
    "save_weights",
    "spec_hash",
]

FORMAT_NAME = "softwrist-mlp"
#: The version a spec with ``point_offset == 0`` (disc 5) is written as.  A spec with
#: ``point_offset > 0`` is written as version 2, which has the one field more.
FORMAT_VERSION = 1
_POINT_VERSION = 2
_MAX_POINT_OFFSET = 0.5  # m
#: Feature names, in the order of the equations above (the rig's copy of the convention).
FEATURES = FEATURE_ORDER
#: Supported activation names (per layer; the last one is scaled by ``output_scale``).
ACTIVATIONS = ("tanh", "identity")
#: Default plane -> motor note, as the rig and the plant (softwrist._tendon) wire it.
PLANE_MAPPING = (
    "same weights for both planes; plane 0 = radial(+)/ulnar(-), plane 1 = extension(+)/"
    "flexion(-); motors (1, 2, 4, 5): plane 0 > 0 pulls 1+2, < 0 pulls 4+5; plane 1 > 0 pulls "
    "1+4, < 0 pulls 2+5; each motor of the active pair gets |u| (A), contributions add"
)
ENCODINGS = ("json", "npz", "c-header")

_TOP_KEYS = (
    "format",
    "version",
    "layers",
    "output_scale",
    "features",
    "input_scales",
    "dt",
    "tau_d",
    "integral_limit",
    "plane_mapping",
    "metadata",
    "sha256",
)
_SCALARS = ("output_scale", "dt", "tau_d", "integral_limit")
_POINT_KEY = "point_offset"  # version 2 only: a scalar after integral_limit
_C_BEGIN = "softwrist-mlp-json-begin"
_C_END = "softwrist-mlp-json-end"
_C_FILE_HASH = "softwrist-mlp-file-sha256"


# ---------------------------------------------------------------------------------------------
# The specification


def _float_array(x, name: str, ndim: int) -> np.ndarray:
    try:
        a = np.array(x, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name} must be numeric, got {x!r:.80}") from e
    if a.ndim != ndim:
        raise ValueError(f"{name} must be {ndim}-D, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        bad = "NaN" if np.any(np.isnan(a)) else "inf"
        raise ValueError(f"{name} contains {bad} (all values must be finite)")
    a.setflags(write=False)
    return a


def _positive(x, name: str) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name} must be a number, got {x!r:.80}") from e
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v}")
    if v <= 0:
        raise ValueError(f"{name} must be > 0, got {v}")
    return v


def _point_offset(x) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError) as e:
        raise ValueError(f"point_offset must be a number of metres, got {x!r:.80}") from e
    if not (math.isfinite(v) and 0 <= v <= _MAX_POINT_OFFSET):
        raise ValueError(
            f"point_offset must be a finite distance in [0, {_MAX_POINT_OFFSET}] m, got {v}"
        )
    return v + 0.0  # -0.0 -> 0.0: both are disc 5 (version 1)


@dataclasses.dataclass(frozen=True, eq=False)
class MLPSpec:
    """Weights and feature definition of the plane controller (immutable, float64).

    **Fields:**

    - `weights`: per layer, an (out, in) array; layer 0 takes `len(features)` inputs.
    - `biases`: per layer, an (out,) array.
    - `activations`: per layer, a name from :data:`ACTIVATIONS`.
    - `output_scale`: A; the last layer's activation is multiplied by it (the current limit).
    - `features`: names from :data:`FEATURES`, in input order (n_in = their number).
    - `input_scales`: (n_in,) divisors of the features: error in m, integral in m s,
      derivative in m/s.
    - `dt`: control period, s.  `tau_d`: derivative filter time constant, s.
    - `integral_limit`: I_max, m s (anti-windup clip of the integral).
    - `plane_mapping`: free-text note on how plane commands reach the motors.
    - `metadata`: free JSON-serialisable dict (provenance: training run, git commit, date...).
    - `point_offset`: m, in [0, 0.5]; the network regulates the point this far beyond disc 5
      on the hand's axis: its error is ``(r_5 - y_5) + point_offset (theta_r - theta)`` per
      plane (``theta``, ``theta_r`` the bending angles seen and asked for, rad).  Default 0:
      disc 5's deflection error, written as format version 1; > 0 is written as version 2.

    Raises ``ValueError`` naming the field or layer when anything is inconsistent.
    """

    weights: tuple[np.ndarray, ...]
    biases: tuple[np.ndarray, ...]
    activations: tuple[str, ...]
    output_scale: float
    features: tuple[str, ...]
    input_scales: np.ndarray
    dt: float
    tau_d: float
    integral_limit: float
    plane_mapping: str = PLANE_MAPPING
    metadata: Mapping = dataclasses.field(default_factory=dict)
    point_offset: float = 0.0

    def __post_init__(self):
        feats = tuple(self.features)
        if not feats:
            raise ValueError("features must name at least one input")
        for f in feats:
            if f not in FEATURES:
                raise ValueError(f"unknown feature {f!r}; choose from {FEATURES}")
        if len(set(feats)) != len(feats):
            raise ValueError(f"features must not repeat, got {feats}")
        n_in = len(feats)
        ws, bs, acts = list(self.weights), list(self.biases), list(self.activations)
        if not ws:
            raise ValueError("the network needs at least one layer")
        if not len(ws) == len(bs) == len(acts):
            raise ValueError(
                f"{len(ws)} weight matrices, {len(bs)} bias vectors and {len(acts)} activations: "
                "need one of each per layer"
            )
        weights, biases = [], []
        n_prev = n_in
        for i, (w, b, act) in enumerate(zip(ws, bs, acts)):
            w = _float_array(w, f"layer {i} weight", 2)
            b = _float_array(b, f"layer {i} bias", 1)
            if w.shape[1] != n_prev:
                src = f"the {n_in} features" if i == 0 else f"the {n_prev} outputs of layer {i - 1}"
                raise ValueError(
                    f"layer {i}: weight shape {w.shape} (out, in) does not take {src} "
                    f"(expected ({w.shape[0]}, {n_prev}))"
                )
            if b.shape != (w.shape[0],):
                raise ValueError(
                    f"layer {i}: bias shape {b.shape} does not match weight shape {w.shape} "
                    f"(expected ({w.shape[0]},))"
                )
            if w.shape[0] == 0:
                raise ValueError(f"layer {i} has no outputs")
            if act not in ACTIVATIONS:
                raise ValueError(
                    f"layer {i}: unknown activation {act!r}; choose from {ACTIVATIONS}"
                )
            weights.append(w)
            biases.append(b)
            n_prev = w.shape[0]
        if n_prev != 1:
            raise ValueError(f"the last layer must have 1 output (one plane command), got {n_prev}")
        scales = _float_array(self.input_scales, "input_scales", 1)
        if scales.shape != (n_in,):
            raise ValueError(
                f"input_scales must have shape ({n_in},) for features {feats}, got {scales.shape}"
            )
        if np.any(scales <= 0):
            raise ValueError(f"input_scales must be > 0, got {scales}")
        if not isinstance(self.plane_mapping, str):
            raise ValueError("plane_mapping must be a string")
        try:
            meta = json.loads(json.dumps(dict(self.metadata), allow_nan=False))
        except (TypeError, ValueError) as e:
            raise ValueError(f"metadata must be a JSON-serialisable dict without NaN: {e}") from e
        set_ = object.__setattr__
        set_(self, "weights", tuple(weights))
        set_(self, "biases", tuple(biases))
        set_(self, "activations", tuple(str(a) for a in acts))
        set_(self, "features", feats)
        set_(self, "input_scales", scales)
        set_(self, "output_scale", _positive(self.output_scale, "output_scale"))
        set_(self, "dt", _positive(self.dt, "dt"))
        set_(self, "tau_d", _positive(self.tau_d, "tau_d"))
        set_(self, "integral_limit", _positive(self.integral_limit, "integral_limit"))
        set_(self, "metadata", meta)
        set_(self, "point_offset", _point_offset(self.point_offset))

    @property
    def n_in(self) -> int:
        return len(self.features)

    @property
    def layer_sizes(self) -> tuple[int, ...]:
        """(n_in, n_1, ..., 1)."""
        return (self.n_in, *(w.shape[0] for w in self.weights))

    @property
    def derivative_alpha(self) -> float:
        """Filter pole ``a = exp(-dt / tau_d)`` of the derivative feature."""
        return math.exp(-self.dt / self.tau_d)

    @property
    def sha256(self) -> str:
        return spec_hash(self)

    def forward(self, x) -> np.ndarray:
        """Network output in A for inputs `x`: (n_in,) -> (), or (N, n_in) -> (N,); float64."""
        x = np.asarray(x, dtype=np.float64)
        h = x
        for w, b, act in zip(self.weights, self.biases, self.activations):
            h = _act(act, h @ w.T + b)
        return self.output_scale * h[..., 0]

    def replace(self, **changes) -> MLPSpec:
        return dataclasses.replace(self, **changes)


def _act(name: str, z: np.ndarray) -> np.ndarray:
    return np.tanh(z) if name == "tanh" else z


def random_spec(
    n_in: int = 3,
    hidden: Sequence[int] = (5, 7, 10),
    *,
    seed: int = 0,
    output_scale: float = 1.5,
    input_scales: Sequence[float] | None = None,
    dt: float = 0.01,
    tau_d: float = 0.02,
    integral_limit: float = 0.05,
    metadata: Mapping | None = None,
) -> MLPSpec:
    """A spec with Glorot-uniform random weights (tests, examples).

    Defaults: 1.5 A output (the plant's ``current_limit``), 100 Hz, tau_d = 2 dt, I_max = 0.05 m s;
    input scales 0.01 m, 0.01 m s, 0.1 m/s (a 10 mm error is one unit).
    """
    if n_in not in (1, 2, 3):
        raise ValueError(f"n_in must be 1, 2 or 3, got {n_in}")
    rng = np.random.default_rng(seed)
    sizes = (n_in, *hidden, 1)
    ws, bs = [], []
    for a, b in itertools.pairwise(sizes):
        lim = math.sqrt(6.0 / (a + b))
        ws.append(rng.uniform(-lim, lim, (b, a)))
        bs.append(rng.uniform(-0.1, 0.1, b))
    scales = (0.01, 0.01, 0.1)[:n_in] if input_scales is None else input_scales
    return MLPSpec(
        weights=tuple(ws),
        biases=tuple(bs),
        activations=("tanh",) * len(ws),
        output_scale=output_scale,
        features=FEATURES[:n_in],
        input_scales=np.asarray(scales, dtype=np.float64),
        dt=dt,
        tau_d=tau_d,
        integral_limit=integral_limit,
        metadata={"source": "random_spec", "seed": seed} if metadata is None else metadata,
    )


# ---------------------------------------------------------------------------------------------
# Canonical bytes and hash (rig/WEIGHTS.md, "Hash")


def _enc_name(name: str) -> bytes:
    raw = name.encode("utf-8")
    return struct.pack("<I", len(raw)) + raw


def _enc_array(name: str, a) -> bytes:
    a = np.asarray(a, dtype="<f8")  # not ascontiguousarray: it makes scalars 1-D
    return (
        _enc_name(name)
        + b"f"
        + struct.pack("<I", a.ndim)
        + b"".join(struct.pack("<I", n) for n in a.shape)
        + a.tobytes(order="C")
    )


def _enc_str(name: str, s: str) -> bytes:
    return _enc_name(name) + b"s" + _enc_name(s)


def _version(spec: MLPSpec) -> int:
    """The format version `spec` is written as: 1 for disc 5, 2 for a point beyond it."""
    return _POINT_VERSION if spec.point_offset > 0 else FORMAT_VERSION


def canonical_bytes(spec: MLPSpec) -> bytes:
    """The byte string hashed by :func:`spec_hash` (definition in rig/WEIGHTS.md)."""
    parts = [b"softwrist-mlp\x00", struct.pack("<I", _version(spec))]
    parts.append(struct.pack("<I", len(spec.weights)))
    for i, (w, b, act) in enumerate(zip(spec.weights, spec.biases, spec.activations)):
        parts.append(_enc_array(f"layers.{i}.weight", w))
        parts.append(_enc_array(f"layers.{i}.bias", b))
        parts.append(_enc_str(f"layers.{i}.activation", act))
    parts.append(_enc_array("output_scale", spec.output_scale))
    parts.append(struct.pack("<I", len(spec.features)))
    for j, f in enumerate(spec.features):
        parts.append(_enc_str(f"features.{j}", f))
    parts.append(_enc_array("input_scales", spec.input_scales))
    parts.append(_enc_array("dt", spec.dt))
    parts.append(_enc_array("tau_d", spec.tau_d))
    parts.append(_enc_array("integral_limit", spec.integral_limit))
    if _version(spec) == _POINT_VERSION:
        parts.append(_enc_array(_POINT_KEY, spec.point_offset))
    return b"".join(parts)


def spec_hash(spec: MLPSpec) -> str:
    """Lower-case hex SHA-256 of :func:`canonical_bytes`."""
    return hashlib.sha256(canonical_bytes(spec)).hexdigest()


# ---------------------------------------------------------------------------------------------
# Encodings


def _header_dict(spec: MLPSpec) -> dict:
    """The JSON document of a spec (floats are Python floats: ``json`` writes them with repr)."""
    doc = {
        "format": FORMAT_NAME,
        "version": _version(spec),
        "layers": [
            {"weight": w.tolist(), "bias": b.tolist(), "activation": a}
            for w, b, a in zip(spec.weights, spec.biases, spec.activations)
        ],
        "output_scale": spec.output_scale,
        "features": list(spec.features),
        "input_scales": spec.input_scales.tolist(),
        "dt": spec.dt,
        "tau_d": spec.tau_d,
        "integral_limit": spec.integral_limit,
    }
    if _version(spec) == _POINT_VERSION:
        doc[_POINT_KEY] = spec.point_offset
    doc |= {
        "plane_mapping": spec.plane_mapping,
        "metadata": spec.metadata,
        "sha256": spec_hash(spec),
    }
    return doc


def _to_json(spec: MLPSpec) -> bytes:
    # json.dumps writes floats with float.__repr__, the shortest string that round-trips float64.
    return (json.dumps(_header_dict(spec), indent=1, allow_nan=False) + "\n").encode("utf-8")


def _to_npz(spec: MLPSpec) -> bytes:
    arrays = {}
    for i, (w, b) in enumerate(zip(spec.weights, spec.biases)):
        arrays[f"layers.{i}.weight"] = np.asarray(w, "<f8")
        arrays[f"layers.{i}.bias"] = np.asarray(b, "<f8")
    arrays["input_scales"] = np.asarray(spec.input_scales, "<f8")
    for k in _scalars(_version(spec)):
        arrays[k] = np.asarray(getattr(spec, k), "<f8")
    head = _header_dict(spec)
    for k in ("layers", "input_scales", *_scalars(_version(spec))):
        del head[k]
    head["activations"] = list(spec.activations)
    head["n_layers"] = len(spec.weights)
    arrays["header"] = np.frombuffer(json.dumps(head, allow_nan=False).encode("utf-8"), np.uint8)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def _scalars(version: int) -> tuple[str, ...]:
    """The scalar fields of a document of `version` (npz stores each as a 0-d array)."""
    return (*_SCALARS, _POINT_KEY) if version == _POINT_VERSION else _SCALARS


def _c_float(v) -> str:
    f = float(np.float32(v))
    if not math.isfinite(f):
        raise ValueError(f"value {v!r} overflows float32 and cannot go into a C header")
    return f"{f:.8e}f"  # 9 significant digits: exact for float32


def _c_array(name: str, a: np.ndarray) -> str:
    flat = np.asarray(a, np.float64).ravel()
    body = ",\n".join(
        "    " + ", ".join(_c_float(v) for v in flat[i : i + 6]) for i in range(0, flat.size, 6)
    )
    return f"static SWMLP_CONST float {name}[{flat.size}] = {{\n{body}\n}};\n"


_C_FEATURE_EXPR = {"error": "e", "integral": "s->integral", "derivative": "s->deriv"}


def _c_template() -> string.Template:
    """The C header template shipped with the package (``templates/mlp_header.h.in``)."""
    text = (
        resources.files("softwrist_rig").joinpath("templates", "mlp_header.h.in").read_text("ascii")
    )
    return string.Template(text)


def _to_c_header(spec: MLPSpec) -> bytes:
    h = spec_hash(spec)
    sizes = spec.layer_sizes
    # The exact float64 document, so load_weights reads the header back without float32 loss.
    # "*/" cannot occur: JSON may escape "/" as "\\/", which we do for every "/".
    doc = json.dumps(_header_dict(spec), allow_nan=False).replace("/", "\\/")
    scales = "".join(
        f"#define SWMLP_SCALE_{j} {_c_float(s)} /* {f} */\n"
        for j, (f, s) in enumerate(zip(spec.features, spec.input_scales))
    )
    tables = "".join(
        f"/* layer {i}: ({w.shape[0]}, {w.shape[1]}) row-major (out, in) */\n"
        + _c_array(f"swmlp_w{i}", w)
        + _c_array(f"swmlp_b{i}", b)
        for i, (w, b) in enumerate(zip(spec.weights, spec.biases))
    )
    calls, src = [], "x"
    for i, (w, act) in enumerate(zip(spec.weights, spec.activations)):
        dst = "a" if i % 2 == 0 else "b"  # ping-pong between the two work buffers
        calls.append(
            f"    swmlp_dense(swmlp_w{i}, swmlp_b{i}, {src}, {dst}, {w.shape[0]}, {w.shape[1]}, "
            f"{1 if act == 'tanh' else 0});"
        )
        src = dst
    feats = "\n".join(
        f"    x[{j}] = {_C_FEATURE_EXPR[f]} / SWMLP_SCALE_{j};" for j, f in enumerate(spec.features)
    )
    version = _version(spec)
    positive = ["dt", "tau_d", "integral_limit", "output_scale"]
    if version == _POINT_VERSION:
        positive.append(_POINT_KEY)
    for name in positive:
        v = float(np.float32(getattr(spec, name)))
        if not (math.isfinite(v) and v > 0):
            raise ValueError(
                f"{name} = {getattr(spec, name)!r} is {v!r} in float32: the C header needs a "
                "finite value > 0 (the AVR code divides by dt)"
            )
    text = _c_template().substitute(
        format_name=FORMAT_NAME,
        format_version=version,
        sha256=h,
        layer_sizes=" -> ".join(map(str, sizes)),
        activations=", ".join(spec.activations),
        features=", ".join(spec.features),
        output_scale_repr=repr(spec.output_scale),
        json_begin=_C_BEGIN,
        json_doc=doc,
        json_end=_C_END,
        n_in=spec.n_in,
        n_layers=len(spec.weights),
        max_width=max(sizes),
        output_scale=_c_float(spec.output_scale),
        dt=_c_float(spec.dt),
        d_alpha=_c_float(spec.derivative_alpha),
        i_max=_c_float(spec.integral_limit),
        point_define=_c_point_define(spec) if version == _POINT_VERSION else "",
        scale_defines=scales,
        tables=tables,
        forward_calls="\n".join(calls),
        forward_result=src,
        feature_lines=feats,
    )
    body = text.encode("ascii")
    return body + _c_file_hash_line(body)


def _c_point_define(spec: MLPSpec) -> str:
    """A version-2 header's ``SWMLP_POINT_OFFSET``, with what it means for the caller."""
    return (
        "/* Point network (format version 2): the error e that swmlp_features and swmlp_step\n"
        " * take is that of the point SWMLP_POINT_OFFSET beyond disc 5 on the hand's axis,\n"
        " * e = (r5 - y5) + SWMLP_POINT_OFFSET * (theta_r - theta) per plane, m, with y5, r5\n"
        " * disc 5's deflection seen and asked for (m) and theta, theta_r the bending angles\n"
        " * seen and asked for (rad). This header does not form e: its caller must. */\n"
        f"#define SWMLP_POINT_OFFSET {_c_float(spec.point_offset)} /* m */\n"
    )


def _c_file_hash_line(body: bytes) -> bytes:
    """The header's last line: SHA-256 of every byte before it (rig/WEIGHTS.md)."""
    return f"/* {_C_FILE_HASH} {hashlib.sha256(body).hexdigest()} */\n".encode("ascii")


# ---------------------------------------------------------------------------------------------
# Decoding


def _refuse_constant(name: str):
    raise ValueError(f"weights file contains {name} (all values must be finite)")


def _parse_json(text: str) -> dict:
    try:
        doc = json.loads(text, parse_constant=_refuse_constant)
    except json.JSONDecodeError as e:
        raise ValueError(f"not valid JSON: {e}") from e
    if not isinstance(doc, dict):
        raise ValueError(f"expected a JSON object, got {type(doc).__name__}")
    return doc


def _check_format(doc: Mapping) -> int:
    """The document's format version (1 or 2); anything else is refused."""
    fmt = doc.get("format")
    if fmt != FORMAT_NAME:
        raise ValueError(f"wrong format {fmt!r}: expected {FORMAT_NAME!r}")
    ver = doc.get("version")
    if ver not in (FORMAT_VERSION, _POINT_VERSION) or isinstance(ver, bool):
        raise ValueError(
            f"unsupported {FORMAT_NAME} version {ver!r}: this softwrist_rig reads versions "
            f"{FORMAT_VERSION} and {_POINT_VERSION}"
        )
    return int(ver)


def _keys(version: int) -> tuple[str, ...]:
    """The top-level fields of a document of `version` (version 2 adds point_offset)."""
    if version != _POINT_VERSION:
        return _TOP_KEYS
    i = _TOP_KEYS.index("integral_limit") + 1
    return (*_TOP_KEYS[:i], _POINT_KEY, *_TOP_KEYS[i:])


def _stored_point_offset(value, version: int) -> float:
    """A document's point offset: absent in version 1 (0), a number > 0 in version 2."""
    if version != _POINT_VERSION:
        return 0.0
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"point_offset must be a number of metres, got {value!r:.80}")
    v = _point_offset(value)
    if v == 0:
        raise ValueError(
            f"malformed version-{_POINT_VERSION} file: point_offset is 0, but a spec with "
            f"point_offset 0 (disc 5) is written as version {FORMAT_VERSION}, without the field"
        )
    return v


def _require(doc: Mapping, keys: Sequence[str], where: str) -> None:
    missing = [k for k in keys if k not in doc]
    if missing:
        raise ValueError(f"{where}: missing field(s) {', '.join(missing)}")
    extra = sorted(set(doc) - set(keys))
    if extra:
        raise ValueError(f"{where}: unknown field(s) {', '.join(extra)}")


def _check_hash(spec: MLPSpec, stored) -> MLPSpec:
    actual = spec_hash(spec)
    if not isinstance(stored, str) or stored.lower() != actual:
        raise ValueError(
            f"sha256 mismatch: file says {stored!r}, content hashes to {actual!r} "
            "(file corrupted or edited)"
        )
    return spec


def _spec_from_doc(doc: Mapping) -> MLPSpec:
    version = _check_format(doc)
    _require(doc, _keys(version), f"softwrist-mlp version-{version} document")
    point_offset = _stored_point_offset(doc.get(_POINT_KEY), version)
    layers = doc["layers"]
    if not isinstance(layers, list) or not layers:
        raise ValueError("layers must be a non-empty list")
    ws, bs, acts = [], [], []
    for i, layer in enumerate(layers):
        if not isinstance(layer, dict):
            raise ValueError(f"layer {i} must be an object")
        _require(layer, ("weight", "bias", "activation"), f"layer {i}")
        ws.append(_float_array(layer["weight"], f"layer {i} weight", 2))
        bs.append(_float_array(layer["bias"], f"layer {i} bias", 1))
        acts.append(layer["activation"])
    spec = MLPSpec(
        weights=tuple(ws),
        biases=tuple(bs),
        activations=tuple(acts),
        output_scale=doc["output_scale"],
        features=tuple(doc["features"]),
        input_scales=doc["input_scales"],
        dt=doc["dt"],
        tau_d=doc["tau_d"],
        integral_limit=doc["integral_limit"],
        plane_mapping=doc["plane_mapping"],
        metadata=doc["metadata"],
        point_offset=point_offset,
    )
    return _check_hash(spec, doc["sha256"])


# What a corrupted zip archive or .npy member can raise inside zipfile / numpy (measured by
# rig/tests/test_loaders_fuzz.py): all of it means "not a readable npz".
_ZIP_ERRORS = (
    OSError,
    KeyError,
    EOFError,
    IndexError,
    TypeError,
    SyntaxError,
    OverflowError,
    RuntimeError,
    NotImplementedError,
    struct.error,
    zlib.error,
    zipfile.BadZipFile,
)


def _spec_from_npz(data: bytes) -> MLPSpec:
    try:
        z = np.load(io.BytesIO(data), allow_pickle=False)
        arrays = {k: z[k] for k in z.files}
    except ValueError as e:
        raise ValueError(
            f"npz refused (object arrays need pickle, which is not allowed): {e}"
        ) from e
    except _ZIP_ERRORS as e:
        raise ValueError(f"not a readable npz archive: {type(e).__name__}: {e}") from e
    if "header" not in arrays:
        raise ValueError("npz has no 'header' array (not a softwrist-mlp file)")
    head_arr = arrays.pop("header")
    if head_arr.dtype != np.uint8 or head_arr.ndim != 1:
        raise ValueError(
            f"npz 'header' must be a 1-D uint8 array, got {head_arr.dtype} {head_arr.shape}"
        )
    try:
        text = head_arr.tobytes().decode("utf-8")
    except UnicodeDecodeError as e:
        raise ValueError(f"npz header is not UTF-8: {e}") from e
    head = _parse_json(text)
    version = _check_format(head)
    scalar_keys = _scalars(version)
    keys = [k for k in _TOP_KEYS if k not in ("layers", "input_scales", *_SCALARS)]
    _require(head, (*keys, "activations", "n_layers"), f"npz header (version {version})")
    n = head["n_layers"]
    if not isinstance(n, int) or n < 1:
        raise ValueError(f"npz header n_layers must be a positive integer, got {n!r}")
    expected = {f"layers.{i}.{p}" for i in range(n) for p in ("weight", "bias")}
    expected |= {"input_scales", *scalar_keys}
    missing, extra = sorted(expected - set(arrays)), sorted(set(arrays) - expected)
    if missing:
        raise ValueError(f"npz missing array(s) {', '.join(missing)}")
    if extra:
        raise ValueError(f"npz has unknown array(s) {', '.join(extra)}")
    for k, a in arrays.items():
        if a.dtype.kind != "f":
            raise ValueError(f"npz array {k} must be floating point, got {a.dtype}")
    scalars = {}
    for k in scalar_keys:
        if arrays[k].shape != ():
            raise ValueError(f"npz array {k} must be a scalar, got shape {arrays[k].shape}")
        scalars[k] = float(_float_array(arrays[k], k, 0))
    if version == _POINT_VERSION:
        scalars[_POINT_KEY] = _stored_point_offset(scalars[_POINT_KEY], version)
    acts = head["activations"]
    if not isinstance(acts, list) or len(acts) != n:
        raise ValueError(f"npz header activations must list {n} names, got {acts!r}")
    spec = MLPSpec(
        weights=tuple(
            _float_array(arrays[f"layers.{i}.weight"], f"layer {i} weight", 2) for i in range(n)
        ),
        biases=tuple(
            _float_array(arrays[f"layers.{i}.bias"], f"layer {i} bias", 1) for i in range(n)
        ),
        activations=tuple(acts),
        features=tuple(head["features"]),
        input_scales=arrays["input_scales"],
        plane_mapping=head["plane_mapping"],
        metadata=head["metadata"],
        **scalars,
    )
    return _check_hash(spec, head["sha256"])


_C_DOC = re.compile(re.escape(_C_BEGIN) + r"\n(.*?)\n" + re.escape(_C_END), re.DOTALL)
_C_ARRAY = re.compile(r"static SWMLP_CONST float (swmlp_[wb]\d+)\[(\d+)\] = \{([^}]*)\};")


_C_HASH_LINE = re.compile(r"/\* " + re.escape(_C_FILE_HASH) + r" ([0-9a-f]{64}) \*/\n\Z", re.ASCII)
_C_DEFINE = re.compile(r"^#define (SWMLP_\w+) ([^\n]*?)(?: /\*[^\n]*\*/)?$", re.MULTILINE)
_C_FLOAT_DEFINES = (
    "SWMLP_OUTPUT_SCALE",
    "SWMLP_DT",
    "SWMLP_D_ALPHA",
    "SWMLP_I_MAX",
    "SWMLP_POINT_OFFSET",
)


def _check_c_file_hash(data: bytes) -> None:
    """The last line's SHA-256 must cover every byte before it: any edit (defines, tables, C
    code, comments) is refused."""
    cut = data.rfind(b"/* " + _C_FILE_HASH.encode())
    m = _C_HASH_LINE.match(data[cut:].decode("ascii", "replace")) if cut >= 0 else None
    if m is None:
        raise ValueError(
            f"C header lacks its final '{_C_FILE_HASH}' line (truncated, edited, or written by a "
            "softwrist_rig before version 0.2)"
        )
    actual = hashlib.sha256(data[:cut]).hexdigest()
    if m.group(1) != actual:
        raise ValueError(
            f"C header file hash mismatch: its last line says {m.group(1)}, the file hashes to "
            f"{actual} (file corrupted or edited)"
        )


def _check_c_defines(text: str, spec: MLPSpec) -> None:
    """Re-parse every ``#define`` and compare it with what the embedded document implies; the
    float ones must be finite float32 (and SWMLP_DT > 0: the AVR code divides by it)."""
    defines: dict[str, str] = {}
    for name, value in _C_DEFINE.findall(text):
        if name in defines and name not in ("SWMLP_CONST", "SWMLP_RD"):
            raise ValueError(f"C header defines {name} twice")
        defines[name] = value.strip()
    expected = {
        "SWMLP_FORMAT": f'"{FORMAT_NAME}"',
        "SWMLP_FORMAT_VERSION": str(_version(spec)),
        "SWMLP_SHA256": f'"{spec_hash(spec)}"',
        "SWMLP_N_IN": str(spec.n_in),
        "SWMLP_N_LAYERS": str(len(spec.weights)),
        "SWMLP_MAX_WIDTH": str(max(spec.layer_sizes)),
        "SWMLP_OUTPUT_SCALE": _c_float(spec.output_scale),
        "SWMLP_DT": _c_float(spec.dt),
        "SWMLP_D_ALPHA": _c_float(spec.derivative_alpha),
        "SWMLP_I_MAX": _c_float(spec.integral_limit),
    }
    expected |= {f"SWMLP_SCALE_{j}": _c_float(v) for j, v in enumerate(spec.input_scales)}
    if _version(spec) == _POINT_VERSION:
        expected["SWMLP_POINT_OFFSET"] = _c_float(spec.point_offset)
    elif "SWMLP_POINT_OFFSET" in defines:
        raise ValueError(
            f"C header of version {FORMAT_VERSION} (disc 5) defines SWMLP_POINT_OFFSET (edited?)"
        )
    for name, want in expected.items():
        got = defines.get(name)
        if got is None:
            raise ValueError(f"C header lacks #define {name}")
        if name in _C_FLOAT_DEFINES or name.startswith("SWMLP_SCALE_"):
            try:
                v = float(np.float32(got.rstrip("f")))
            except ValueError:
                raise ValueError(f"C header {name} is not a number: {got!r:.40}") from None
            if not math.isfinite(v) or (name == "SWMLP_DT" and v <= 0):
                raise ValueError(f"C header {name} = {got} is not a finite float32 > 0")
        if got != want:
            raise ValueError(
                f"C header {name} is {got!r:.40}, the embedded document gives {want!r} (edited?)"
            )


def _spec_from_c_header(text: str) -> MLPSpec:
    m = _C_DOC.search(text)
    if m is None:
        raise ValueError("C header has no embedded softwrist-mlp JSON block (not generated by us?)")
    spec = _spec_from_doc(_parse_json(m.group(1)))
    # The float32 tables must be the float32 rounding of the embedded float64 document.
    tables = {name: body for name, _, body in _C_ARRAY.findall(text)}
    for i, (w, b) in enumerate(zip(spec.weights, spec.biases)):
        for name, a in ((f"swmlp_w{i}", w), (f"swmlp_b{i}", b)):
            if name not in tables:
                raise ValueError(f"C header lacks table {name}")
            vals = np.array(
                [float(v.strip().rstrip("f")) for v in tables[name].split(",") if v.strip()]
            )
            ref = np.asarray(a, np.float32).ravel().astype(np.float64)
            if vals.shape != ref.shape or not np.array_equal(vals.astype(np.float32), ref):
                raise ValueError(
                    f"C header table {name} does not match the embedded document "
                    f"(layer {i}; file edited?)"
                )
    _check_c_defines(text, spec)
    return spec


def _detect(data: bytes) -> str:
    if data[:4] == b"PK\x03\x04":
        return "npz"
    if data.lstrip()[:1] == b"{":
        return "json"
    if _C_BEGIN.encode() in data:
        return "c-header"
    raise ValueError("not a softwrist-mlp file (neither JSON, npz nor a generated C header)")


def _decode(data: bytes) -> MLPSpec:
    kind = _detect(data)
    if kind == "npz":
        return _spec_from_npz(data)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ValueError(f"{kind} weights file is not UTF-8: {e}") from e
    if kind == "json":
        return _spec_from_doc(_parse_json(text))
    m = _C_DOC.search(text)
    if m is not None:  # a file of another format version may hash its bytes differently: say so
        _check_format(_parse_json(m.group(1)))
    _check_c_file_hash(data)
    return _spec_from_c_header(text)


def encode(spec: MLPSpec, format: str) -> bytes:
    """The file bytes of `spec` in one of :data:`ENCODINGS`."""
    if not isinstance(spec, MLPSpec):
        raise ValueError(f"spec must be an MLPSpec, got {type(spec).__name__}")
    if format == "json":
        return _to_json(spec)
    if format == "npz":
        return _to_npz(spec)
    if format == "c-header":
        return _to_c_header(spec)
    raise ValueError(f"unknown encoding {format!r}; choose from {ENCODINGS}")


def save_weights(path: str | os.PathLike, spec: MLPSpec, format: str | None = None) -> Path:
    """Write `spec` to `path` atomically (temp file in the same folder, fsync, ``os.replace``).

    `format` is one of :data:`ENCODINGS`; ``None`` picks it from the suffix (``.json``,
    ``.npz``, ``.h``).  Returns the path.
    """
    path = Path(path)
    if format is None:
        by_suffix = {".json": "json", ".npz": "npz", ".h": "c-header"}
        if path.suffix not in by_suffix:
            raise ValueError(
                f"cannot tell the encoding from suffix {path.suffix!r}; pass format= one of "
                f"{ENCODINGS}"
            )
        format = by_suffix[path.suffix]
    data = encode(spec, format)
    with atomic_open(path) as f:
        f.write(data)
    return path


def load_weights(path: str | os.PathLike) -> MLPSpec:
    """Read a softwrist-mlp file in any of the three encodings (detected from the content).

    Raises ``ValueError`` for a wrong format name or version, missing or unknown fields,
    inconsistent layer shapes (naming the layer and the shapes), NaN/inf, or a hash mismatch.
    """
    data = Path(path).read_bytes()
    try:
        return _decode(data)
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from e
