"""msgpack with numpy arrays: the frame encoding of the websocket protocols, in the wire form openpi's
``msgpack_numpy`` uses, so a client written against that library decodes our frames and we decode its.

An array is a map ``{"__ndarray__": true, "data": <bytes, C order>, "dtype": "<f4", "shape": [...]}``;
a numpy scalar is ``{"__npgeneric__": true, "data": <bytes>, "dtype": ...}``. Keys may arrive as str or
bytes (openpi packs them as bytes). Decoding is bounded: a frame's size, only plain numeric and bool
dtypes (never object arrays, which would need pickle), and a data length that matches dtype and shape.
"""

from __future__ import annotations

from typing import Any

import msgpack
import numpy as np

MEDIA_TYPE = "application/x-msgpack-numpy"
MAX_FRAME_BYTES = 64 * 1024 * 1024  # a 128-object scene of 2,048-point clouds is ~3 MB
_KINDS = frozenset("biuf")  # bool, signed, unsigned, float


class FrameError(ValueError):
    """A frame that is not msgpack-numpy, or holds an array it may not (the message says which)."""


def _encode(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind not in _KINDS:
            raise TypeError(f"arrays of dtype {obj.dtype} are not sent")
        return {b"__ndarray__": True, b"data": np.ascontiguousarray(obj).tobytes(), b"dtype": obj.dtype.str,
                b"shape": list(obj.shape)}  # fmt: skip
    if isinstance(obj, np.generic):
        return {b"__npgeneric__": True, b"data": obj.tobytes(), b"dtype": obj.dtype.str}
    raise TypeError(f"cannot encode {type(obj).__name__}")


def _get(obj: dict, name: str) -> Any:
    return obj.get(name, obj.get(name.encode()))


def _dtype(value: Any) -> np.dtype:
    text = value.decode() if isinstance(value, bytes) else value
    try:
        dtype = np.dtype(text)
    except (TypeError, ValueError):
        raise FrameError(f"unknown dtype {text!r}") from None
    if dtype.kind not in _KINDS:
        raise FrameError(f"dtype {text!r} is not accepted (bool, integer and float arrays only)")
    return dtype


def _decode(obj: dict) -> Any:
    if _get(obj, "__ndarray__") is True:
        dtype, data, shape = _dtype(_get(obj, "dtype")), _get(obj, "data"), _get(obj, "shape")
        if not isinstance(data, bytes) or not isinstance(shape, list | tuple):
            raise FrameError("an __ndarray__ needs bytes 'data' and a list 'shape'")
        if not all(isinstance(d, int) and d >= 0 for d in shape):
            raise FrameError(f"bad array shape {shape!r}")
        if int(np.prod(shape, dtype=np.int64)) * dtype.itemsize != len(data):
            raise FrameError(f"array data of {len(data)} bytes does not fit shape {list(shape)} of {dtype.str}")
        return np.frombuffer(data, dtype=dtype).reshape(shape)
    if _get(obj, "__npgeneric__") is True:
        dtype, data = _dtype(_get(obj, "dtype")), _get(obj, "data")
        if not isinstance(data, bytes) or len(data) != dtype.itemsize:
            raise FrameError("an __npgeneric__ needs 'data' of its dtype's size")
        return np.frombuffer(data, dtype=dtype)[0]
    return obj


def packb(obj: Any) -> bytes:
    return msgpack.packb(obj, default=_encode, use_bin_type=True)


def unpackb(frame: bytes, max_bytes: int = MAX_FRAME_BYTES) -> Any:
    """The document of one frame; FrameError for anything else (with the reason)."""
    if len(frame) > max_bytes:
        raise FrameError(f"frame of {len(frame)} bytes is over the limit of {max_bytes}")
    try:
        return msgpack.unpackb(frame, object_hook=_decode, raw=False, strict_map_key=False)
    except FrameError:
        raise
    except (ValueError, TypeError, msgpack.ExtraData, msgpack.FormatError, msgpack.StackError) as exc:
        raise FrameError(f"not a msgpack frame: {exc.__class__.__name__}: {exc}"[:300]) from None


def plain(document: Any) -> Any:
    """``document`` with bytes map keys as str (openpi's clients send bytes keys): what a schema reads."""
    if isinstance(document, dict):
        return {(k.decode() if isinstance(k, bytes) else k): plain(v) for k, v in document.items()}
    if isinstance(document, list):
        return [plain(v) for v in document]
    return document
