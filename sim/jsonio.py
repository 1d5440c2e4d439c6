"""The one JSON encoding of run outputs (metrics.json, results.json, wcet.json, ...): numpy
scalars and arrays become numbers and lists, non-finite floats become null (valid JSON), paths
become strings, objects with to_dict() their dict."""

from __future__ import annotations

import json
import math
from pathlib import PurePath

import numpy as np


def jsonable(v):
    """v with every value JSON can hold."""
    if isinstance(v, dict):
        return {str(k): jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return jsonable(v.tolist())
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (np.floating, float)):
        return None if not math.isfinite(float(v)) else float(v)
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, PurePath):
        return str(v)
    if hasattr(v, "to_dict"):
        return jsonable(v.to_dict())
    return v


def dumps(v, **kwargs) -> str:
    """json.dumps of jsonable(v) (strict: a value JSON cannot hold is an error)."""
    return json.dumps(jsonable(v), allow_nan=False, **kwargs)
