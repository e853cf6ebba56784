"""JSON-ready values for the ``summary.json`` files (no NaN or infinity, no numpy scalars)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def clean_json(x: Any) -> Any:
    """``x`` with dict keys as strings, tuples as lists, numpy scalars as Python numbers and
    non-finite floats as ``None`` (JSON has no NaN or infinity)."""
    if isinstance(x, dict):
        return {str(k): clean_json(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [clean_json(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, np.floating | np.integer):
        return clean_json(x.item())
    return x


__all__ = ["clean_json"]
