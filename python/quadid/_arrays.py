"""Input validation shared by every public entry point.

Arrays are never trusted: they are converted to new float64 arrays (so the caller's data is
never modified and any stride or byte order is accepted), kinds that have no numeric meaning
raise :class:`~quadid.errors.DTypeError` (a ``TypeError``), wrong dimensions raise
:class:`~quadid.errors.ShapeError`.
"""

from __future__ import annotations

import math
from typing import Any, Optional

import numpy as np

from .errors import DataError, DTypeError, InvalidParameterError, NonFiniteError, ShapeError, TooShortError

#: The smallest normal float64 (about 2.2e-308).
_TINY = float(np.finfo(np.float64).tiny)

#: Largest magnitude accepted in a data array. No sensor, signal or parameter comes near it, and
#: it leaves room for the sums, differences and 3-vector norms the kernels form
#: (sqrt(3) x 1e300 and 2 x 1e300 stay finite), so finite input cannot overflow to inf.
MAX_ABS_VALUE = 1e300


def as_float_array(
    x: Any, name: str, ndim: Optional[int] = None, min_len: int = 0, finite: bool = True, max_abs: Optional[float] = MAX_ABS_VALUE
) -> np.ndarray:
    """Returns a C-contiguous float64 copy of ``x``.

    Integers and float32 are upcast; bool, complex, object and string arrays are refused; with
    ``finite`` (the default) NaN/Inf are refused, and magnitudes above ``max_abs`` (default
    ``MAX_ABS_VALUE``) always; ``max_abs=None`` is for figures the core computed from accepted
    data (a strength of 1e300 data is sqrt(3) x 1e300).
    """
    try:
        arr = np.asarray(x)
    except Exception as exc:  # ragged lists and the like
        raise ShapeError(f"{name}: cannot be read as an array ({exc})") from None
    kind = arr.dtype.kind
    if kind == "b":
        raise DTypeError(f"{name}: boolean arrays are not numeric data; convert explicitly")
    if kind == "c":
        raise DTypeError(f"{name}: complex arrays are not supported")
    if kind not in "iuf":
        raise DTypeError(f"{name}: dtype {arr.dtype} is not numeric")
    if ndim is not None and arr.ndim != ndim:
        raise ShapeError(f"{name}: expected a {ndim}-D array, got shape {arr.shape}")
    out = np.array(arr, dtype=np.float64, order="C", copy=True)
    if out.ndim >= 1 and out.shape[0] < min_len:
        raise TooShortError(f"{name}: needs at least {min_len} samples, got {out.shape[0]}")
    if finite:
        bad = ~np.isfinite(out)
        if bad.any():
            flat = np.flatnonzero(bad.reshape(-1))
            err = NonFiniteError(
                f"{name} contains {flat.size} non-finite value(s) (NaN or Inf); the first is at flat index {flat[0]}"
            )
            err.channel, err.index, err.count = name, int(flat[0]), int(flat.size)
            raise err
    if out.size and max_abs is not None:
        peak = float(np.max(np.abs(out)))
        if not math.isfinite(peak):  # finite=False: the caller's kernel reports NaN/Inf itself
            fin = out[np.isfinite(out)]
            peak = float(np.max(np.abs(fin))) if fin.size else 0.0
        if peak > max_abs:
            err2 = DataError(
                f"{name}: values up to {peak:.3g} exceed {max_abs:g} in magnitude; rescale the data (a change of unit)"
            )
            vars(err2).update(what=name, requested=peak, limit=max_abs)
            raise err2
    return out


def positive(value: Any, name: str) -> float:
    """A finite, strictly positive float (NaN fails). Subnormal values (below 2.2e-308) fail too:
    their reciprocals overflow, and no physical parameter is that small."""
    try:
        v = float(value)
    except (TypeError, ValueError, OverflowError):
        raise InvalidParameterError(f"{name} = {value!r}: must be a positive number") from None
    if not (math.isfinite(v) and v >= _TINY):
        raise InvalidParameterError(f"{name} = {value!r}: must be finite and > 0 (a normal float, >= 2.2e-308)")
    return v


def nonneg_int(value: Any, name: str) -> int:
    """A non-negative int (bools and non-integral floats are refused)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        if isinstance(value, (float, np.floating)) and float(value).is_integer():
            value = int(value)
        else:
            raise InvalidParameterError(f"{name} = {value!r}: must be a non-negative integer")
    if value < 0:
        raise InvalidParameterError(f"{name} = {value!r}: must be >= 0")
    return int(value)


def in_kernel_layout(x: Any, ncols: Optional[int] = None) -> bool:
    """True when ``x`` is a non-empty 2-D native float64 C-contiguous aligned array (with
    ``ncols`` columns if given): the layout a kernel can read in place, so no copy is made."""
    return (
        isinstance(x, np.ndarray)
        and x.dtype == np.float64
        and x.ndim == 2
        and x.flags.c_contiguous
        and x.flags.aligned
        and x.dtype.isnative
        and x.shape[0] > 0
        and x.shape[1] > 0
        and (ncols is None or x.shape[1] == ncols)
    )
