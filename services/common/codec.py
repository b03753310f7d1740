"""The one array codec of the system: numpy <-> wire, in JSON and in a binary encoding.

JSON form of an array (Open Inference Protocol v2 style): ``{"datatype": "FP32", "shape": [N, 3],
"data": [...flat, row-major...]}``. Binary form of a whole document: a safetensors file whose
arrays are the document's arrays and whose metadata key ``ifr.json`` holds the rest of the
document as JSON, each array replaced by ``{"$array": name}``. Any safetensors reader can open it;
there is no pickle anywhere. Routes and clients convert here and nowhere else.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from typing import Annotated, Any

import numpy as np
from pydantic import PlainSerializer, PlainValidator, WithJsonSchema
from safetensors.numpy import load as st_load
from safetensors.numpy import save as st_save

BINARY_MEDIA_TYPE = "application/x-safetensors"
JSON_MEDIA_TYPE = "application/json"
_META_KEY = "ifr.json"

DATATYPES: dict[str, np.dtype] = {
    "BOOL": np.dtype(np.bool_),
    "UINT8": np.dtype(np.uint8),
    "INT32": np.dtype(np.int32),
    "INT64": np.dtype(np.int64),
    "FP16": np.dtype(np.float16),
    "FP32": np.dtype(np.float32),
    "FP64": np.dtype(np.float64),
}
_NAMES = {dt: name for name, dt in DATATYPES.items()}


class CodecError(ValueError):
    """An array or binary document that cannot be decoded; the message says why."""


def datatype_of(array: np.ndarray) -> str:
    try:
        return _NAMES[array.dtype]
    except KeyError:
        raise CodecError(f"dtype {array.dtype} cannot travel; use one of {sorted(DATATYPES)}") from None


def array_to_wire(array: np.ndarray) -> dict[str, Any]:
    """numpy -> the JSON form. Python scalars only, so any JSON encoder can carry it."""
    return {"datatype": datatype_of(array), "shape": list(array.shape), "data": array.ravel().tolist()}


def wire_to_array(value: Any) -> np.ndarray:
    """The JSON form (or an ndarray already decoded from binary) -> a checked numpy array.

    Floating arrays must be finite: NaN and infinity are rejected here so they never reach a network.
    """
    if isinstance(value, np.ndarray):
        array = value
    elif isinstance(value, Mapping):
        array = _from_mapping(value)
    else:
        raise CodecError("expected an array object {datatype, shape, data}")
    if array.dtype.kind == "f" and array.size and not np.isfinite(array).all():
        raise CodecError("array holds NaN or infinite values")
    return array


def _from_mapping(value: Mapping[str, Any]) -> np.ndarray:
    missing = {"datatype", "shape", "data"} - set(value)
    if missing:
        raise CodecError(f"array object lacks {sorted(missing)}")
    datatype, shape, data = value["datatype"], value["shape"], value["data"]
    if not isinstance(datatype, str) or datatype not in DATATYPES:
        raise CodecError(f"unknown datatype {datatype!r}; use one of {sorted(DATATYPES)}")
    if not isinstance(shape, list) or not all(type(d) is int and d >= 0 for d in shape):
        raise CodecError("shape must be a list of non-negative integers")
    if not isinstance(data, list):
        raise CodecError("data must be a flat list")
    expected = math.prod(shape)
    if len(data) != expected:
        raise CodecError(f"data has {len(data)} values, shape {shape} needs {expected}")
    return _typed(data, DATATYPES[datatype], datatype).reshape(shape)


# which JSON value kinds each datatype takes, as numpy kinds of the list parsed without a dtype:
# no silent coercion of strings or booleans into numbers, nor of numbers into booleans
_ACCEPTED_KINDS = {"b": "b", "u": "iu", "i": "iu", "f": "iuf"}


def _typed(data: list[Any], dtype: np.dtype, datatype: str) -> np.ndarray:
    """The flat list as ``dtype``, or CodecError when a value is of the wrong kind or out of range."""
    if not data:
        return np.zeros(0, dtype)
    try:
        raw = np.asarray(data)
    except (TypeError, ValueError, OverflowError, RecursionError):
        raise CodecError(f"data of a {datatype} array must be a flat list of numbers") from None
    if raw.ndim != 1 or raw.dtype.kind not in _ACCEPTED_KINDS[dtype.kind]:
        if raw.dtype.kind == "O" and all(type(v) is int for v in data):
            raise CodecError(f"data holds an integer out of the range of {datatype}")
        raise CodecError(f"data of a {datatype} array must be a flat list of {_kind_name(dtype)}")
    if dtype.kind in "iu":
        info = np.iinfo(dtype)
        if raw.min() < info.min or raw.max() > info.max:
            raise CodecError(f"data holds a value outside [{info.min}, {info.max}], the range of {datatype}")
    elif dtype.kind == "f":
        top = float(np.abs(raw).max())
        if math.isfinite(top) and top > float(np.finfo(dtype).max):
            raise CodecError(f"data holds a value beyond the range of {datatype}")
    return raw.astype(dtype)


def _kind_name(dtype: np.dtype) -> str:
    return {"b": "booleans", "f": "numbers"}.get(dtype.kind, "integers")


_ARRAY_SCHEMA = {
    "type": "object",
    "description": "A typed array: row-major flat data with its shape (Open Inference Protocol v2). "
    f"In the binary encoding ({BINARY_MEDIA_TYPE}) it is a safetensors tensor instead.",
    "required": ["datatype", "shape", "data"],
    "properties": {
        "datatype": {"type": "string", "enum": sorted(DATATYPES)},
        "shape": {"type": "array", "items": {"type": "integer", "minimum": 0}},
        "data": {"type": "array", "items": {"type": ["number", "boolean"]}},
    },
}


def _validate(value: Any) -> np.ndarray:
    try:
        return wire_to_array(value)
    except CodecError as exc:
        # pydantic turns a ValueError into a 422 naming the field
        raise ValueError(str(exc)) from None


Array = Annotated[
    np.ndarray,
    PlainValidator(_validate),
    PlainSerializer(array_to_wire, when_used="json"),
    WithJsonSchema(_ARRAY_SCHEMA),
]
"""A pydantic field type: accepts the JSON form or an ndarray, holds an ndarray, emits the JSON form."""


def pack(document: Mapping[str, Any]) -> bytes:
    """A document (nested dicts/lists, ndarrays anywhere) -> the binary encoding."""
    arrays: dict[str, np.ndarray] = {}

    def strip(node: Any) -> Any:
        if isinstance(node, np.ndarray):
            name = f"a{len(arrays)}"
            datatype_of(node)
            arrays[name] = np.ascontiguousarray(node)
            return {"$array": name}
        if isinstance(node, Mapping):
            return {k: strip(v) for k, v in node.items()}
        if isinstance(node, list | tuple):
            return [strip(v) for v in node]
        if isinstance(node, np.generic):
            return node.item()
        return node

    skeleton = strip(document)
    return st_save(arrays, metadata={_META_KEY: json.dumps(skeleton, allow_nan=False)})


def unpack(payload: bytes) -> dict[str, Any]:
    """The binary encoding -> the document, with ndarrays back in their places."""
    try:
        arrays = st_load(payload)
        header_len = int.from_bytes(payload[:8], "little")
        header = json.loads(payload[8 : 8 + header_len])
        skeleton = json.loads(header["__metadata__"][_META_KEY])
    except Exception as exc:  # safetensors raises its own error types; all mean "not our encoding"
        raise CodecError(f"body is not a valid {BINARY_MEDIA_TYPE} document: {exc}") from None

    def restore(node: Any) -> Any:
        if isinstance(node, dict):
            if set(node) == {"$array"}:
                try:
                    return arrays[node["$array"]]
                except (KeyError, TypeError):
                    raise CodecError(f"document names missing array {node['$array']!r}") from None
            return {k: restore(v) for k, v in node.items()}
        if isinstance(node, list):
            return [restore(v) for v in node]
        return node

    try:
        result = restore(skeleton)
    except RecursionError:
        raise CodecError("binary document is nested too deeply") from None
    if not isinstance(result, dict):
        raise CodecError("binary document must hold an object")
    return result
