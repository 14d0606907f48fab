"""FMU states as bytes: exact round trips, and refusals that say what is wrong."""

from __future__ import annotations

import base64
import json

import numpy as np
import pytest

from fmu_src.state_codec import FORMAT, StateCodecError, state_from_bytes, state_to_bytes


def test_round_trip_is_exact_for_the_values_a_state_holds():
    state = {
        "speed_mps": 1.1, "seed": 7, "on": True, "none": None, "name": "gait",
        "special": (float("inf"), float("-inf")),
        "scalar": np.float64(0.1 + 0.2), "count": np.int64(3), "flag": np.bool_(False),
        "_est": {"mean": np.array([0.1, np.nan, -np.inf, 5e-324]),
                 "cov": np.arange(12.0).reshape(3, 4).T,  # not C-contiguous
                 "k": np.array(5), "events": np.array([0, 1, 0], dtype=np.int8),
                 "mask": np.array([True, False]), "empty": np.zeros((0, 3))},
        "_arrays": (np.ones(2), [1, 2.5], 4),
    }
    back = state_from_bytes(state_to_bytes(state))
    assert back.keys() == state.keys()
    assert back["special"] == state["special"] and isinstance(back["special"], tuple)
    assert back["scalar"] == 0.1 + 0.2 and back["count"] == 3 and back["flag"] is False
    for key, a in state["_est"].items():
        b = back["_est"][key]
        assert b.dtype == a.dtype and b.shape == a.shape, key
        assert a.tobytes() == np.ascontiguousarray(b).tobytes(), key  # bit for bit, NaN too
        assert b.flags.writeable, key  # a restored state may be stepped on
    assert isinstance(back["_arrays"], tuple) and back["_arrays"][1:] == ([1, 2.5], 4)
    assert state_to_bytes(state) == state_to_bytes(state)  # size, then bytes: the same


def _doc(state) -> bytes:
    return json.dumps({"format": FORMAT, "state": state}).encode()


def _array(dtype: str, shape, data: bytes) -> dict:
    return {"__ndarray__": [dtype, shape, base64.b64encode(data).decode()]}


@pytest.mark.parametrize(("data", "match"), [
    (b"\x80\x04\x95 not json", "not a serialized state"),
    (b"[1, 2]", "expected format"),
    (json.dumps({"format": "other/1", "state": {}}).encode(), "expected format 'pipcosim"),
    (_doc({"__eval__": "os.system('x')"}), "unknown tag '__eval__'"),
    (_doc({"a": 1, "b": 2}), "expected a tagged value"),
    (_doc({"__dict__": {"x": _array("|O", [1], b"\0" * 8)}}), "state.x: array of dtype object"),
    (_doc({"__dict__": {"x": _array("<U2", [1], b"\0" * 8)}}), "is not allowed"),
    (_doc(_array("<f8", [3], b"\0" * 16)), "16 bytes do not make an array"),
    (_doc(_array("<f8", [-1], b"")), "is not allowed"),
    (_doc({"__ndarray__": ["<f8", [1]]}), "malformed array"),
    (_doc({"__ndarray__": ["<f8", [1], "***"]}), "malformed array"),
])
def test_bytes_that_are_not_a_state_are_refused(data, match):
    with pytest.raises(StateCodecError, match=match):
        state_from_bytes(data)
    assert issubclass(StateCodecError, ValueError)


@pytest.mark.parametrize(("state", "match"), [
    ({"f": lambda: 0}, "cannot carry a function"),
    ({1: 2.0}, "keys must be strings"),
    ({"a": np.array(["x"])}, "dtype <U1"),
])
def test_a_state_the_format_cannot_carry_is_refused(state, match):
    with pytest.raises(StateCodecError, match=match):
        state_to_bytes(state)


@pytest.mark.parametrize("data", [
    b"[" * 100000 + b"]" * 100000,
    b"[" * 100000,
    ('{"format":"' + FORMAT + '","state":' + "[" * 65 + "]" * 65 + "}").encode(),
])
def test_deep_nesting_is_refused_before_parsing(data):
    with pytest.raises(StateCodecError, match="levels deep"):
        state_from_bytes(data)


def test_brackets_in_strings_are_text_and_depth_is_counted_exactly():
    from fmu_src.state_codec import nesting_depth

    assert nesting_depth(b'[[1, "[[[\\"[[", {"a": []}]]') == 4
    assert nesting_depth(b"1") == 0
    state = {"name": "[[[[" * 100, "x": [[[1]]]}
    assert state_from_bytes(state_to_bytes(state)) == state


@pytest.mark.parametrize(("shape", "data"), [
    ([1e400], ""), ([2**32, 2**32], ""), ([10**30], ""), ([-1], ""), ([True], "AAAAAAAAAAA="),
    ([1] * 40, "AAAAAAAAAAA="), ("abc", ""),
])
def test_malformed_array_shapes_are_refused_before_allocation(shape, data):
    body = '{"__dict__":{"a":{"__ndarray__":["<f8",' + (
        json.dumps(shape) if shape != [1e400] else "[1e400]") + f',"{data}"]}}}}'
    with pytest.raises(StateCodecError):
        state_from_bytes(f'{{"format":"{FORMAT}","state":{body}}}'.encode())
