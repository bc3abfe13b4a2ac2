"""Wrist parameters as a JSON file: what `softwrist identify --out` writes and
`softwrist train --params` reads.

**File** (UTF-8 JSON object): `{"format": "softwrist-params", "version": 1, "params": {field:
number or list}, "metadata": {...}}`. `params` may name any subset of the fields of
[`softwrist.WristParams`][] (SI units, as there); the others keep their defaults. An unknown
field, a wrong shape or a value the constructor refuses raises `ValueError` naming the field.
Written atomically.
"""

from __future__ import annotations

import json
import os

import numpy as np

from .._atomic import atomic_open
from .._params import WristParams

PARAMS_FORMAT = "softwrist-params"
PARAMS_VERSION = 1


def save_params_json(
    path: str | os.PathLike, params: WristParams, *, metadata: dict | None = None
) -> None:
    """Write every field of `params` (and free JSON `metadata`) to `path` atomically."""
    fields = {n: np.asarray(getattr(params, n)).tolist() for n in params.__dataclass_fields__}
    doc = {
        "format": PARAMS_FORMAT,
        "version": PARAMS_VERSION,
        "params": fields,
        "metadata": metadata or {},
    }
    with atomic_open(path, "w") as f:
        json.dump(doc, f, indent=2, allow_nan=False)
        f.write("\n")


def load_params_json(path: str | os.PathLike) -> WristParams:
    """Read a parameter file (module docstring) into a validated `WristParams`."""
    path = os.fspath(path)
    try:
        with open(path, encoding="utf-8") as f:
            doc = json.load(f)
    except FileNotFoundError:
        raise ValueError(f"{path}: no such file") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"{path}: not UTF-8 JSON ({e})") from None
    if not isinstance(doc, dict) or doc.get("format") != PARAMS_FORMAT:
        raise ValueError(f"{path}: format: not a {PARAMS_FORMAT!r} file")
    if doc.get("version") != PARAMS_VERSION:
        raise ValueError(
            f"{path}: version: {doc.get('version')!r}, this softwrist reads {PARAMS_VERSION}"
        )
    unknown = sorted(set(doc) - {"format", "version", "params", "metadata"})
    if unknown:
        raise ValueError(f"{path}: {unknown[0]}: unknown key")
    fields = doc.get("params")
    if not isinstance(fields, dict):
        raise ValueError(f"{path}: params: must be an object of WristParams fields")
    known = WristParams.__dataclass_fields__
    values = {}
    for name, v in fields.items():
        if name not in known:
            raise ValueError(f"{path}: params.{name}: not a WristParams field")
        try:
            values[name] = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(
                f"{path}: params.{name}: must be a number or a list of numbers"
            ) from None
    try:
        return WristParams().replace(**values)
    except ValueError as e:
        raise ValueError(f"{path}: params: {e}") from None
