"""Input checks that raise :class:`ParameterError` naming the parameter, value and allowed range."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


class ParameterError(ValueError):
    """A user-facing parameter is outside its allowed range.

    The message always names the parameter, the offending value and what is allowed, so the CLI
    can print it as one line.
    """


class EstimatorDiverged(RuntimeError):
    """An estimator's estimates left any plausible orbit (the estimator failed, not the
    input); the CLI reports it in one line with exit code 1.

    Defined here, beside :class:`ParameterError`, so that the CLI catches it without importing
    the estimators; :mod:`dyncrb.montecarlo.estimators` re-exports it.
    """


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    return repr(value)


def _to_float(name: str, value: Any) -> float:
    """``value`` as a float (possibly NaN or inf); booleans and non-numbers raise."""
    if isinstance(value, bool):
        raise ParameterError(f"{name} = {value!r} must be a real number, not a boolean")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} = {value!r} must be a real number") from None


def check_real(name: str, value: Any) -> float:
    """Return ``value`` as a finite float or raise :class:`ParameterError`."""
    x = _to_float(name, value)
    if not math.isfinite(x):
        raise ParameterError(f"{name} = {_fmt(x)} must be finite")
    return x


def check_range(
    name: str,
    value: Any,
    *,
    low: float | None = None,
    high: float | None = None,
    low_inclusive: bool = True,
    high_inclusive: bool = True,
    unit: str = "",
) -> float:
    """Check that a real scalar lies in an interval and return it as float.

    NaN is always rejected, and so is an infinite value unless the interval has an explicit
    infinite, inclusive end (``high=math.inf``); the message then gives the allowed range.

    Parameters
    ----------
    name : str
        Name of the parameter as the user wrote it (e.g. ``"altitude_km"``).
    value : float
        The value to check.
    low, high : float or None
        Interval end points; ``None`` means unbounded.
    low_inclusive, high_inclusive : bool
        Whether the end points are allowed.
    unit : str
        Unit appended to the allowed range in the message.
    """
    x = _to_float(name, value)
    # an unbounded end is the open end -inf / inf; NaN fails every comparison
    lo_ok = x > -math.inf if low is None else (x >= low if low_inclusive else x > low)
    hi_ok = x < math.inf if high is None else (x <= high if high_inclusive else x < high)
    if lo_ok and hi_ok:
        return x
    lb = "-inf" if low is None else _fmt(float(low))
    hb = "inf" if high is None else _fmt(float(high))
    interval = f"{'[' if low_inclusive and low is not None else '('}{lb}, {hb}"
    interval += "]" if high_inclusive and high is not None else ")"
    suffix = f" {unit}" if unit else ""
    raise ParameterError(f"{name} = {_fmt(x)} is outside the allowed range {interval}{suffix}")


def check_int(name: str, value: Any, *, low: int | None = None, high: int | None = None) -> int:
    """Check that ``value`` is an integer in ``[low, high]`` and return it."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        else:
            raise ParameterError(f"{name} = {value!r} must be an integer")
    v = int(value)
    if (low is not None and v < low) or (high is not None and v > high):
        lb = "-inf" if low is None else str(low)
        hb = "inf" if high is None else str(high)
        raise ParameterError(f"{name} = {v} is outside the allowed range [{lb}, {hb}]")
    return v


def check_finite_array(name: str, array: Any, *, shape_tail: tuple[int, ...] = ()) -> np.ndarray:
    """Return ``array`` as a float64 array, checking finiteness and trailing shape."""
    a = np.asarray(array, dtype=np.float64)
    if shape_tail and a.shape[a.ndim - len(shape_tail) :] != shape_tail:
        raise ParameterError(
            f"{name} has shape {a.shape}; its trailing dimensions must be {shape_tail}"
        )
    bad = ~np.isfinite(a)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ParameterError(
            f"{name} contains {int(bad.sum())} non-finite value(s) (NaN or inf), "
            f"first at index {idx}; all values must be finite"
        )
    return a


def read_text(path: Any, kind: str) -> str:
    """The file ``path`` as text (UTF-8, a BOM dropped), with one-line errors naming the file
    for a missing file, a directory, an unreadable file and bytes that are not UTF-8
    (``kind`` names the file's role, e.g. ``"scenario"``)."""
    from pathlib import Path

    p = Path(path)
    if p.is_dir():
        raise ParameterError(f"{kind} file {str(p)!r} is a directory, not a file")
    if not p.is_file():
        raise ParameterError(f"{kind} file {str(p)!r} does not exist")
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise ParameterError(f"{kind} file {str(p)!r} cannot be read: "
                             f"{exc.strerror or exc}") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        col = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
        raise ParameterError(
            f"{p}:{line}: byte 0x{data[exc.start]:02x} at column {col} is not UTF-8 "
            f"(a {kind} file must be ASCII/UTF-8 text)"
        ) from None
    return text.removeprefix("\ufeff")


__all__ = ["ParameterError", "check_finite_array", "check_int", "check_range", "check_real",
           "read_text"]
