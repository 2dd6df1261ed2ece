"""Conversion of user arguments to what the extension reads.

Arrays follow one rule, stated once for every function of benzine:

- float64 arrays that are C-contiguous and aligned are passed through
  untouched: the Rust code reads numpy's buffer in place, with no copy;
- float64 arrays of any other layout (strided slices, transposes,
  Fortran order) are accepted and copied once;
- float32, float16 and integer arrays (and Python lists of numbers) are
  converted to float64 (a copy); float32 values are exact in float64, so
  the conversion changes no value;
- every other dtype (bool, complex, longdouble, strings, objects, ...) is
  rejected with :class:`benzine.InputError`, as is a wrong shape.

Options (scalars) must be real numbers or integers as documented (not
booleans); a wrong type or a value out of range is a
:class:`benzine.ParameterError`.
"""

from __future__ import annotations

from typing import Any

import math
import operator

import numpy as np
from numpy.typing import NDArray

from ._errors import InputError, ParameterError

__all__ = [
    "as_float64",
    "as_rows3",
    "as_values",
    "as_kind_codes",
    "real",
    "integer",
    "positive",
]


def _asarray(name: str, x: Any) -> NDArray[Any]:
    try:
        return np.asarray(x)
    except (ValueError, TypeError) as e:
        raise InputError(f"{name} is not an array of numbers: {e}") from e


def as_float64(name: str, x: Any) -> NDArray[np.float64]:
    """``x`` as a C-contiguous, aligned float64 array (itself if it is one)."""
    a = _asarray(name, x)
    kind = a.dtype.kind
    if kind == "f" and a.dtype.itemsize > 8:
        raise InputError(
            f"{name} has dtype {a.dtype}, wider than float64: convert it to "
            "float64 explicitly (benzine computes in float64)"
        )
    if kind not in "fiu":
        raise InputError(
            f"{name} has dtype {a.dtype}; expected float64 "
            "(float32 and integer arrays are converted)"
        )
    return np.require(a, dtype=np.float64, requirements=["C", "A"])


def as_rows3(name: str, x: Any, n: int | None = None) -> NDArray[np.float64]:
    """An ``(N, 3)`` float64 array; ``n``, if given, is the required N."""
    a = as_float64(name, x)
    if a.ndim != 2 or a.shape[1] != 3:
        raise InputError(f"{name} must have shape (N, 3), got {a.shape}")
    if n is not None and a.shape[0] != n:
        raise InputError(
            f"{name} has {a.shape[0]} rows, but there are {n} particles"
        )
    return a


def as_values(name: str, x: Any, n: int) -> NDArray[np.float64]:
    """A ``(n,)`` float64 array."""
    a = as_float64(name, x)
    if a.shape != (n,):
        raise InputError(
            f"{name} must have shape ({n},), one value per particle, "
            f"got {a.shape}"
        )
    return a


def as_kind_codes(x: Any, n: int) -> NDArray[np.uint8]:
    """Particle kinds as a ``(n,)`` uint8 array of codes 0, 1, 2."""
    a = _asarray("kind", x)
    if a.dtype.kind not in "iu":
        raise InputError(
            f"kind has dtype {a.dtype}; expected integer codes "
            "(benzine.DARK, GAS, STAR)"
        )
    if a.shape != (n,):
        raise InputError(
            f"kind must have shape ({n},), one value per particle, got {a.shape}"
        )
    bad = np.flatnonzero((a < 0) | (a > 2))
    if bad.size:
        i = int(bad[0])
        raise InputError(
            f"particle {i}: kind = {a[i]} is not a particle kind "
            "(0 dark, 1 gas, 2 star)"
        )
    return np.require(a, dtype=np.uint8, requirements=["C", "A"])


def real(name: str, x: Any) -> float:
    """Option ``x`` as a float (any real number type, not a boolean)."""
    if isinstance(x, (bool, np.bool_)) or not isinstance(
        x, (int, float, np.integer, np.floating)
    ):
        raise ParameterError(f"option {name} = {x!r} must be a real number")
    return float(x)


def integer(name: str, x: Any) -> int:
    """Option ``x`` as an int (anything with ``__index__``, not a boolean)."""
    if isinstance(x, (bool, np.bool_)):
        raise ParameterError(f"option {name} = {x!r} must be an integer")
    try:
        return operator.index(x)
    except TypeError:
        raise ParameterError(f"option {name} = {x!r} must be an integer") from None


def positive(name: str, x: Any) -> float:
    """Option ``x`` as a positive, finite float."""
    v = real(name, x)
    if not (math.isfinite(v) and v > 0.0):
        raise ParameterError(
            f"option {name} = {v} is out of range: must be positive and finite"
        )
    return v
