"""The one JSON policy (sim.jsonio): NaN null, +-inf strings, arrays with their shapes."""

import json
import math

import numpy as np
import pytest

from sim.jsonio import dumps, to_json


def test_non_finite_floats_and_numpy_types_follow_the_policy():
    raw = {
        "a": np.float64("nan"),
        "b": [np.int64(3), float("inf"), -math.inf],
        "c": np.array([1.5, 2.0]),
        "d": (np.bool_(True), "x"),
        4: None,
    }
    assert to_json(raw) == {
        "a": None,
        "b": [3, "inf", "-inf"],
        "c": [1.5, 2.0],
        "d": [True, "x"],
        "4": None,
    }
    json.loads(dumps(raw))  # allow_nan=False: the text is strict JSON


def test_arrays_keep_their_shape_and_non_finite_entries_their_place():
    x = np.arange(24, dtype=float).reshape(2, 3, 4)
    x[1, 2, 3] = np.inf
    x[0, 0, 1] = np.nan
    back = json.loads(dumps({"x": x}))["x"]
    assert np.shape(back) == (2, 3, 4)
    assert back[1][2][3] == "inf" and back[0][0][1] is None and back[1][0][2] == 14.0


def test_complex_values_are_refused():
    with pytest.raises(TypeError, match="complex"):
        to_json(np.array([1 + 1j]))
