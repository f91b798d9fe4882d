"""The records' JSON codec: one convention for non-finite floats, and fast paths that write the same text."""

from __future__ import annotations

import json
import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from alliance.harness.storage import dumps, loads
from alliance.harness.storage._codec import encode, floats_json, info_json


def test_non_finite_floats_are_tagged_and_read_back_as_floats():
    text = dumps({"b": [math.inf, -math.inf], "a": math.nan, "n": np.float64(0.5)}, "value")
    assert text == '{"a":{"$float":"nan"},"b":[{"$float":"inf"},{"$float":"-inf"}],"n":0.5}'
    back = loads(text)
    assert back["b"] == [math.inf, -math.inf] and math.isnan(back["a"]) and back["n"] == 0.5
    json.loads(text)  # strict JSON: no Infinity or NaN literals


def test_a_file_for_people_is_indented_and_still_tagged():
    text = dumps({"distance": math.inf, "params": {"x": 1.0}}, "output", indent=2)
    assert text.splitlines()[1] == '  "distance": {'
    assert loads(text) == {"distance": math.inf, "params": {"x": 1.0}}


finite = st.floats(allow_nan=False, allow_infinity=False)
any_float = st.floats()
plain = st.one_of(st.none(), st.booleans(), st.integers(-(2**70), 2**70), st.text(max_size=5), any_float)


@given(st.lists(any_float, max_size=8))
def test_the_fast_float_list_writes_what_the_general_encoder_writes(values):
    assert floats_json(tuple(values), "point") == dumps(tuple(values), "point")


@given(st.dictionaries(st.text(max_size=5), plain, max_size=6))
def test_the_fast_info_path_writes_what_the_general_encoder_writes(info):
    text, back = info_json(info)
    assert text == dumps(info, "info")
    assert json.dumps(back, sort_keys=True, default=str) == json.dumps(loads(text), sort_keys=True, default=str)
    assert text == json.dumps(encode(info, "info"), sort_keys=True, separators=(",", ":"))
