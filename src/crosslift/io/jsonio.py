"""JSON records (metrics, diagnostics, manifests): numpy values written as plain JSON, atomically."""

from __future__ import annotations

import json

import numpy as np

from crosslift.io.atomic import atomic_write


def json_default(o):
    """``json.dump`` fallback: numpy scalars and arrays as numbers and lists, the rest as text."""
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def write_json(path, obj) -> None:
    with atomic_write(path) as fh:
        json.dump(obj, fh, indent=2, default=json_default)
