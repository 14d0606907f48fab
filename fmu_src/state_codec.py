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
from typing import Any

import numpy as np

FORMAT = "pipcosim-fmu-state/1"
"""The format name stored with every state (a state of another format is refused)."""

_ARRAY, _TUPLE, _DICT = "__ndarray__", "__tuple__", "__dict__"
_DTYPE_KINDS = "biuf"
"""Array dtypes a state may hold: bool, signed and unsigned integers, floats."""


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
        doc = json.loads(bytes(data).decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise StateCodecError(f"FMU state: not a serialized state ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT or "state" not in doc:
        got = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise StateCodecError(f"FMU state: expected format {FORMAT!r}, got {got!r}")
    return _decode(doc["state"], "state")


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
    try:
        dtype_str, shape, data = body
        dtype = np.dtype(dtype_str)
        shape = tuple(int(n) for n in shape)
        raw = base64.b64decode(data, validate=True)
    except (TypeError, ValueError) as exc:
        raise StateCodecError(f"FMU state: {where}: malformed array ({exc})") from None
    if dtype.kind not in _DTYPE_KINDS or any(n < 0 for n in shape):
        raise StateCodecError(f"FMU state: {where}: array of dtype {dtype} and shape {shape}"
                              " is not allowed")
    if len(raw) != dtype.itemsize * int(np.prod(shape, dtype=np.int64)):
        raise StateCodecError(f"FMU state: {where}: {len(raw)} bytes do not make an array of "
                              f"dtype {dtype} and shape {shape}")
    return np.frombuffer(raw, dtype=dtype).reshape(shape).copy()
