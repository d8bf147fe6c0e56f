"""Messages between the grader and a worker: a JSON header plus raw ``.npy`` blobs, never pickle.

The worker runs student code, so everything it sends is untrusted. Decoding here only ever calls ``json.loads`` and
``numpy.load(..., allow_pickle=False)``, neither of which can execute code, and refuses messages above a size cap.

Frame layout (all lengths big-endian uint64)::

    [total length N][header length H][H bytes of JSON][N - 8 - H bytes: the blobs back to back]

The JSON value may contain ``{"__nd__": k}`` placeholders for the k-th blob (an ``.npy`` file image).

Above the frames, two small vocabularies of tagged values live here too: the results (``Torch``, ``Opaque``,
``unplain``, undoing ``probes.plain``) and the arguments (``rng``, ``dataset``, ``tensor``, ``exact_sampler``, read by
``probes.build``). ``sandbox`` re-exports them for the tests.
"""

from __future__ import annotations

import io
import json
import math
import struct
from dataclasses import dataclass
from typing import Any

import numpy as np

#: Largest message the grader accepts from a worker (a logit table of a big gridworld is well under 1 MB).
MAX_MESSAGE_BYTES = 64 * 1024 * 1024
_U64 = struct.Struct(">Q")


class WireError(Exception):
    """A message that is malformed, too large, or holds something other than JSON and plain arrays."""


def _encode_value(value: Any, blobs: list[bytes], depth: int = 0) -> Any:
    if depth > 50:
        raise WireError("value nested too deeply")
    if isinstance(value, np.ndarray):
        if value.dtype.hasobject:
            raise WireError("object arrays cannot be sent")
        buf = io.BytesIO()
        np.save(buf, np.ascontiguousarray(value), allow_pickle=False)
        blobs.append(buf.getvalue())
        return {"__nd__": len(blobs) - 1}
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        if math.isfinite(value):
            return value
        return {"__float__": repr(value)}
    if value is None or isinstance(value, str):
        return value
    if isinstance(value, (list, tuple)):
        return [_encode_value(v, blobs, depth + 1) for v in value]
    if isinstance(value, dict):
        return {str(k): _encode_value(v, blobs, depth + 1) for k, v in value.items()}
    raise WireError(f"cannot send a value of type {type(value).__name__}")


def encode(value: Any) -> bytes:
    """Encode ``value`` (JSON-able data and numpy arrays, nested in lists/dicts) as one frame."""
    blobs: list[bytes] = []
    encoded = _encode_value(value, blobs)
    header = json.dumps({"v": encoded, "blobs": [len(b) for b in blobs]}, allow_nan=False).encode()
    body = _U64.pack(len(header)) + header + b"".join(blobs)
    return _U64.pack(len(body)) + body


def _decode_value(value: Any, arrays: list[np.ndarray], depth: int = 0) -> Any:
    if depth > 60:
        raise WireError("value nested too deeply")
    if isinstance(value, dict):
        if set(value) == {"__nd__"}:
            k = value["__nd__"]
            if not isinstance(k, int) or not 0 <= k < len(arrays):
                raise WireError("bad array reference")
            return arrays[k]
        if set(value) == {"__float__"}:
            text = value["__float__"]
            if text not in ("nan", "inf", "-inf"):
                raise WireError("bad float")
            return float(text)
        return {k: _decode_value(v, arrays, depth + 1) for k, v in value.items()}
    if isinstance(value, list):
        return [_decode_value(v, arrays, depth + 1) for v in value]
    return value


def decode_body(body: bytes) -> Any:
    """Decode the body of one frame (everything after the total length) without running any code."""
    if len(body) < 8:
        raise WireError("truncated message")
    (hlen,) = _U64.unpack(body[:8])
    if hlen > len(body) - 8:
        raise WireError("truncated header")
    try:
        header = json.loads(body[8 : 8 + hlen].decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise WireError(f"header is not JSON: {err}") from None
    if not isinstance(header, dict) or not isinstance(header.get("blobs"), list):
        raise WireError("bad header")
    arrays = []
    pos = 8 + hlen
    for n in header["blobs"]:
        if not isinstance(n, int) or n < 0 or pos + n > len(body):
            raise WireError("bad blob length")
        try:
            arr = np.load(io.BytesIO(body[pos : pos + n]), allow_pickle=False)
        except Exception as err:  # noqa: BLE001 - any failure is a malformed message
            raise WireError(f"blob is not a plain .npy array: {err}") from None
        if not isinstance(arr, np.ndarray) or arr.dtype.hasobject:
            raise WireError("blob is not a plain array")
        arrays.append(arr)
        pos += n
    return _decode_value(header.get("v"), arrays)


def read_length(prefix: bytes) -> int:
    (n,) = _U64.unpack(prefix)
    return n


# -- results: ``probes.plain`` (in the worker) turns values into tagged plain data; ``unplain`` undoes it here -------
@dataclass
class Torch:
    """A torch tensor the student returned, as an array; ``requires_grad`` as it was."""

    array: np.ndarray
    requires_grad: bool


@dataclass
class Opaque:
    """A value of a type that cannot leave the worker (a torch module, a custom class): only its type name."""

    type_name: str


def _unplain(value: Any) -> Any:
    if isinstance(value, dict):
        if "__seq__" in value and "items" in value:
            items = [_unplain(v) for v in value["items"]]
            return tuple(items) if value["__seq__"] == "tuple" else items
        if "__dict__" in value and len(value) == 1 and isinstance(value["__dict__"], dict):
            return {k: _unplain(v) for k, v in value["__dict__"].items()}
        if "__torch__" in value:
            arr = value["__torch__"]
            return Torch(arr if isinstance(arr, np.ndarray) else np.asarray(np.nan), bool(value.get("requires_grad")))
        if "__object__" in value:
            return Opaque(str(value["__object__"])[:100])
        return {k: _unplain(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_unplain(v) for v in value]
    return value


def unplain(value: Any) -> Any:
    """Undo ``probes.plain`` on decoded data (tuples, dicts, tensors and opaque objects)."""
    return _unplain(value)


# -- arguments: tags the grader makes here and ``probes.build`` turns into objects in the worker ---------------------
def rng(seed: int) -> dict:
    """A ``numpy.random.default_rng(seed)`` made in the worker."""
    return {"__rng__": int(seed)}


def dataset(ds: Any) -> dict:
    """A ``gridworlds.Dataset`` (or anything with ``states``/``actions``) rebuilt in the worker."""
    goals = getattr(ds, "goals", None)
    return {
        "__dataset__": {
            "states": np.asarray(ds.states, dtype=np.int64),
            "actions": np.asarray(ds.actions, dtype=np.int64),
            "n_states": int(ds.n_states),
            "n_actions": int(ds.n_actions),
            "goals": None if goals is None else np.asarray(goals, dtype=np.int64),
        }
    }


def tensor(array: np.ndarray, grad: bool = False) -> dict:
    return {"__tensor__": np.asarray(array), "grad": grad}


def exact_sampler(P: np.ndarray, pi: np.ndarray, gamma: float, seed: int = 0) -> dict:
    """The reference-free positive-pair sampler of ``probes._exact_sampler`` (futures drawn from the exact M)."""
    return {"__exact_sampler__": {"P": np.asarray(P), "pi": np.asarray(pi), "gamma": float(gamma), "seed": int(seed)}}
