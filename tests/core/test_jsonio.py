"""The one JSON encoder: non-finite values are written as null everywhere, strictly valid JSON."""

from __future__ import annotations

import json
import math
from enum import Enum

import numpy as np
import pytest

from swarmchoreo.core.jsonio import dumps, jsonable


class Mode(Enum):
    FULL = "full"


def test_non_finite_values_become_null_at_any_depth() -> None:
    doc = {
        "a": math.inf,
        "b": [math.nan, np.float64(-np.inf), 1.5],
        "c": np.array([[1.0, np.nan]]),
        "d": (np.int64(3), np.bool_(True)),
        2: Mode.FULL,
    }
    assert dumps(doc, indent=None) == (
        '{"a": null, "b": [null, null, 1.5], "c": [[1.0, null]], "d": [3, true], "2": "full"}'
    )
    assert json.loads(dumps(doc))["b"] == [None, None, 1.5]


def test_compact_and_sorted() -> None:
    assert dumps({"b": 1, "a": [1, 2]}, compact=True, sort_keys=True) == '{"a":[1,2],"b":1}'


def test_flight_data_refuses_non_finite_values_instead_of_nulls() -> None:
    with pytest.raises(ValueError, match=r"non-finite value at \$\.drones\[1\]\.z"):
        dumps({"drones": [{"z": 1.0}, {"z": np.float32("nan")}]}, require_finite=True)


def test_every_report_uses_the_one_encoder() -> None:
    import swarmchoreo.choreography.proof as proof
    import swarmchoreo.sim.tracking as tracking

    assert proof._jsonable is jsonable
    assert tracking._jsonable is jsonable
