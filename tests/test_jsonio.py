"""sim/jsonio.py: the one JSON encoding of run outputs is valid JSON and loses no number."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from sim import jsonio


def test_numpy_paths_and_non_finite_values():
    v = {
        1: np.float64(0.1),
        "nan": float("nan"),
        "inf": np.float32(np.inf),
        "a": np.arange(3, dtype=np.int16),
        "m": np.eye(2),
        "p": Path("out") / "x",
        "b": np.bool_(False),
        "t": (np.int64(2**40), None),
    }
    back = json.loads(jsonio.dumps(v, sort_keys=True))
    assert back == {
        "1": 0.1,
        "nan": None,
        "inf": None,
        "a": [0, 1, 2],
        "m": [[1.0, 0.0], [0.0, 1.0]],
        "p": str(Path("out") / "x"),
        "b": False,
        "t": [2**40, None],
    }
    assert isinstance(back["b"], bool) and isinstance(back["t"][0], int)


def test_float32_round_trips_through_its_double_value():
    x = np.float32(0.1)
    assert json.loads(jsonio.dumps([x]))[0] == float(x) and not math.isclose(float(x), 0.1, rel_tol=1e-12)


def test_unencodable_object_is_an_error():
    with pytest.raises(TypeError):
        jsonio.dumps({"x": object()})
