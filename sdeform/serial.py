"""Plain-data encodings of arrays and curves, for commands and session files."""

from __future__ import annotations

import math

import numpy as np

from .errors import SessionError

#: dtypes a session may hold, little-endian, as numpy spells them.
ALLOWED_DTYPES = {"<f8", "<f4", "<i8", "<i4", "|i1", "|u1", "|b1"}


def encode_array(a) -> dict:
    """A msgpack-ready dict: dtype string, shape list, raw little-endian bytes."""
    arr = np.asarray(a)
    le = arr.astype(arr.dtype.newbyteorder("<"), copy=False)
    return {"dtype": le.dtype.str, "shape": list(arr.shape), "data": np.ascontiguousarray(le).tobytes()}


def decode_array(d, what: str, dtype: str | None = None, ndim: int | None = None,
                 max_items: int = 1 << 31) -> np.ndarray:
    """The array in ``d``, checked; SessionError naming ``what`` on any fault."""
    if not isinstance(d, dict) or set(d) != {"dtype", "shape", "data"}:
        raise SessionError(f"{what}: not an encoded array")
    dt, shape, data = d["dtype"], d["shape"], d["data"]
    if not isinstance(dt, str) or dt not in ALLOWED_DTYPES:
        raise SessionError(f"{what}: dtype {dt!r} is not allowed")
    if dtype is not None and dt != dtype:
        raise SessionError(f"{what}: dtype {dt} where {dtype} was expected")
    if not isinstance(shape, list) or not all(isinstance(s, int) and 0 <= s < (1 << 40) for s in shape):
        raise SessionError(f"{what}: bad shape {shape!r}")
    if ndim is not None and len(shape) != ndim:
        raise SessionError(f"{what}: {len(shape)} dimensions where {ndim} were expected")
    count = math.prod(shape)  # exact Python ints: no overflow, 20x faster than np.prod(dtype=object)
    if count > max_items:
        raise SessionError(f"{what}: declares {count} items, more than allowed ({max_items})")
    if not isinstance(data, (bytes, bytearray)):
        raise SessionError(f"{what}: data is not bytes")
    itemsize = np.dtype(dt).itemsize
    if len(data) != count * itemsize:
        raise SessionError(f"{what}: {len(data)} bytes of data for {count} items of {itemsize} bytes")
    arr = np.frombuffer(data, dtype=np.dtype(dt)).reshape(shape)
    return arr.astype(arr.dtype.newbyteorder("="), copy=True)
