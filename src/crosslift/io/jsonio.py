"""JSON records (metrics, diagnostics, manifests): numpy values written as plain JSON, atomically."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from crosslift.io.atomic import atomic_write
from crosslift.io.paths import StrPath


def json_default(o: Any) -> Any:
    """``json.dump`` fallback: numpy scalars and arrays as numbers and lists, the rest as text."""
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def write_json(path: StrPath, obj: Any) -> None:
    with atomic_write(path) as fh:
        json.dump(obj, fh, indent=2, default=json_default)
