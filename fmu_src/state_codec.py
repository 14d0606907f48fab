"""FMU states as bytes (``fmi2SerializeFMUstate``): JSON with tagged numpy arrays, no pickle.

A state of the project's FMUs (``_get_fmu_state``) is a dict of plain values, tuples, dicts
and numpy arrays. :func:`state_to_bytes` writes it as UTF-8 JSON in which an array is its dtype,
shape and raw bytes (base64) and a tuple is tagged, so :func:`state_from_bytes` gives back the
same values bit for bit. The bytes come from the host (a saved operating point, a file): they
are parsed, never executed, and anything but that structure is refused with a ValueError that
says what is wrong.
"""

from __future__ import annotations

import base64
import json
import math
import re
from typing import Any

import numpy as np

FORMAT = "pipcosim-fmu-state/1"
"""The format name stored with every state (a state of another format is refused)."""

_ARRAY, _TUPLE, _DICT = "__ndarray__", "__tuple__", "__dict__"
_DTYPE_KINDS = "biuf"
"""Array dtypes a state may hold: bool, signed and unsigned integers, floats."""


MAX_DEPTH = 64
"""Deepest nesting of JSON arrays / objects a state may have (the project's states nest 5
deep); checked before the JSON is parsed, so neither the parser nor the decoder can recurse
without bound."""
MAX_NDIM = 32
"""Most dimensions a state's array may have (numpy's own limit is 64)."""

_JSON_STRING = re.compile(rb'"[^"\\]*(?:\\.[^"\\]*)*"?', re.DOTALL)
"""A JSON string literal, the closing quote optional: the match never fails once it has
started, so removing every literal takes linear time whatever the bytes."""
_NOT_BRACKETS = bytes(b for b in range(256) if b not in b"[]{}")


class StateCodecError(ValueError):
    """Bytes that are not a serialized FMU state of this format."""


def state_to_bytes(state: Any) -> bytes:
    """Serialize a state of plain values, tuples, lists, dicts (str keys) and numpy arrays.

    Raises
    ------
    StateCodecError
        If the state holds anything else (an object the format cannot carry).
    """
    return json.dumps({"format": FORMAT, "state": _encode(state)},
                      separators=(",", ":")).encode("utf-8")


def state_from_bytes(data: bytes) -> Any:
    """The state :func:`state_to_bytes` wrote, with arrays and tuples restored exactly.

    Raises
    ------
    StateCodecError
        If ``data`` is not such a state (not JSON, another format, a malformed array).
    """
    try:
        raw = bytes(data)
        _check_depth(raw)
        doc = json.loads(raw.decode("utf-8"))
    except StateCodecError:
        raise
    except Exception as exc:  # noqa: BLE001 - any parse failure is a refused state
        raise StateCodecError(f"FMU state: not a serialized state ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT or "state" not in doc:
        got = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise StateCodecError(f"FMU state: expected format {FORMAT!r}, got {got!r:.80}")
    try:
        return _decode(doc["state"], "state")
    except StateCodecError:
        raise
    except Exception as exc:  # noqa: BLE001 - e.g. MemoryError: refused, never raised on
        raise StateCodecError(f"FMU state: cannot decode ({exc!r:.200})") from None


def nesting_depth(data: bytes) -> int:
    """Deepest nesting of JSON arrays and objects in ``data``, without parsing it.

    String literals are removed first, read as the JSON parser reads them (a bracket in a
    string is text); every remaining ``[`` or ``{`` opens a level and every ``]`` or ``}``
    closes one. On the valid prefix of the text, the only part the parser reads before it
    stops, this is exactly the parser's nesting, so text whose depth is within
    :data:`MAX_DEPTH` cannot make the parser (or the decoder) recurse deeper. Linear time, no
    recursion.

    Parameters
    ----------
    data : bytes
        UTF-8 JSON text.

    Returns
    -------
    int
        The maximum depth (0 for a scalar).
    """
    brackets = _JSON_STRING.sub(b"", data).translate(None, _NOT_BRACKETS)
    if not brackets:
        return 0
    codes = np.frombuffer(brackets, dtype=np.uint8)
    opens = (codes == ord("[")) | (codes == ord("{"))
    depth = np.cumsum(np.where(opens, 1, -1).astype(np.int32), dtype=np.int64)
    return int(depth.max(initial=0))


def _check_depth(data: bytes) -> None:
    depth = nesting_depth(data)
    if depth > MAX_DEPTH:
        raise StateCodecError(f"FMU state: nested {depth} levels deep, expected at most "
                              f"{MAX_DEPTH}")


def _encode(value: Any) -> Any:
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in _DTYPE_KINDS:
            raise StateCodecError(f"FMU state: cannot carry an array of dtype {value.dtype}")
        data = np.ascontiguousarray(value).tobytes()
        return {_ARRAY: [value.dtype.str, list(value.shape),
                         base64.b64encode(data).decode("ascii")]}
    if isinstance(value, tuple):
        return {_TUPLE: [_encode(v) for v in value]}
    if isinstance(value, list):
        return [_encode(v) for v in value]
    if isinstance(value, dict):
        if not all(isinstance(k, str) for k in value):
            raise StateCodecError("FMU state: dict keys must be strings")
        return {_DICT: {k: _encode(v) for k, v in value.items()}}
    raise StateCodecError(f"FMU state: cannot carry a {type(value).__name__}")


def _decode(value: Any, where: str) -> Any:
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, list):
        return [_decode(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if not (isinstance(value, dict) and len(value) == 1):
        raise StateCodecError(f"FMU state: {where}: expected a tagged value, got {value!r:.80}")
    (tag, body), = value.items()
    if tag == _TUPLE and isinstance(body, list):
        return tuple(_decode(v, f"{where}[{i}]") for i, v in enumerate(body))
    if tag == _DICT and isinstance(body, dict):
        return {k: _decode(v, f"{where}.{k}") for k, v in body.items()}
    if tag == _ARRAY:
        return _decode_array(body, where)
    raise StateCodecError(f"FMU state: {where}: unknown tag {tag!r}")


def _decode_array(body: Any, where: str) -> np.ndarray:
    """An array from ``[dtype, shape, base64 data]``; its declared size (Python ints, no
    overflow) must match the data's before the array is made (the decoded data is never
    larger than the bytes the host gave)."""
    if not (isinstance(body, list) and len(body) == 3 and isinstance(body[0], str)
            and isinstance(body[1], list) and isinstance(body[2], str)):
        raise StateCodecError(f"FMU state: {where}: malformed array, expected [dtype string, "
                              f"shape list, base64 string], got {body!r:.80}")
    dtype_str, shape, data = body
    if len(shape) > MAX_NDIM or not all(
            type(n) is int and n >= 0 for n in shape):
        raise StateCodecError(f"FMU state: {where}: array shape {shape!r:.80} is not allowed "
                              f"(at most {MAX_NDIM} integers >= 0)")
    try:
        dtype = np.dtype(dtype_str)
    except Exception as exc:  # noqa: BLE001 - numpy raises TypeError or ValueError
        raise StateCodecError(f"FMU state: {where}: malformed array dtype ({exc})") from None
    if dtype.kind not in _DTYPE_KINDS or dtype.itemsize == 0:
        raise StateCodecError(f"FMU state: {where}: array of dtype {dtype} and shape "
                              f"{tuple(shape)} is not allowed")
    n_bytes = dtype.itemsize * math.prod(shape)  # Python ints: no overflow
    try:
        raw = base64.b64decode(data, validate=True)
    except ValueError as exc:
        raise StateCodecError(f"FMU state: {where}: malformed array data ({exc})") from None
    if len(raw) != n_bytes:
        raise StateCodecError(f"FMU state: {where}: {len(raw)} bytes do not make an array of "
                              f"dtype {dtype} and shape {tuple(shape)}")
    return np.frombuffer(raw, dtype=dtype).reshape(shape).copy()
