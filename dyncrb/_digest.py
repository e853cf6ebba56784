"""Content digests of numerical inputs (checkpoint and cache keys)."""

from __future__ import annotations

import hashlib
from collections.abc import Iterable
from typing import Any

import numpy as np


def array_digest(arrays: Iterable[Any], extra: Any = ()) -> str:
    """SHA-1 (hex) of arrays, each by its dtype, shape and bytes (C order), then of
    ``repr(extra)``: equal inputs give equal keys, whatever their memory layout."""
    h = hashlib.sha1()
    for a in arrays:
        arr = np.ascontiguousarray(np.asarray(a))
        h.update(str((arr.dtype.str, arr.shape)).encode())
        h.update(arr.tobytes())
    h.update(repr(extra).encode())
    return h.hexdigest()


__all__ = ["array_digest"]
