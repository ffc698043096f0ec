"""What each params field accepts: its `bounded(...)` declaration, or, for a field declared without one
(a plain `flax.struct` dataclass), the type of its default value.

    @struct.dataclass
    class EnvParams(environment.EnvParams):
        trap_penalty: float = -5.0        # checked as a finite float; --env-set trap_penalty=-2 converts to float
        size: int = struct.field(pytree_node=False, default=5)   # an integer

A field annotated `float`, `int` or `bool` is that type (`x: float = 5` accepts 2.5); otherwise a
default that is a bool, int or float (Python or a 0-d numpy/JAX array) gives that type; a tuple of ints
or bools gives a tuple of them; a 2-D float array gives rows of that many finite numbers. Any other
default (a string, a 1-D array, a nested structure) leaves the field unchecked: declare it with `bounded`.
`bounded` adds ranges where the author wants them.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from gracias_jax import fields
from gracias_jax.fields import ARRAY, BOOLS, INTS, Check


def implied_check(default: Any) -> Check | None:
    """The Check that a field's default value implies (see the module docstring), or None."""
    if isinstance(default, (tuple, list)) and default:
        if all(isinstance(v, bool) for v in default):
            return Check(BOOLS)
        if all(isinstance(v, int) and not isinstance(v, bool) for v in default):
            return Check(INTS)
        return None
    if isinstance(default, bool):
        return Check(bool)
    if isinstance(default, int):
        return Check(int)
    if isinstance(default, float):
        return Check(float)
    if hasattr(default, "dtype") and hasattr(default, "shape"):
        dtype = np.dtype(default.dtype)
        if default.shape == ():
            if dtype == np.bool_:
                return Check(bool)
            if np.issubdtype(dtype, np.integer):
                return Check(int)
            if np.issubdtype(dtype, np.floating):
                return Check(float)
        elif len(default.shape) == 2 and np.issubdtype(dtype, np.floating):
            return Check(ARRAY, columns=int(default.shape[1]))
    return None


_SCALARS = {"float": float, "int": int, "bool": bool}


def default_of(params_class: type) -> Any | None:
    """`params_class()`, or None when some field has no default."""
    try:
        return params_class()
    except TypeError:
        return None


def checks(params_class: type) -> dict[str, Check]:
    """name -> Check of every field: declared with `bounded`, else implied by its default (where it implies one)."""
    out = fields.checks(params_class)
    default = default_of(params_class)
    if default is None:
        return out
    for f in dataclasses.fields(params_class):
        if f.name not in out:
            # A scalar annotation wins over the default's type (`x: float = 5` is a float field).
            kind = _SCALARS.get(f.type if isinstance(f.type, str) else getattr(f.type, "__name__", None))
            check = Check(kind) if kind is not None else implied_check(getattr(default, f.name))
            if check is not None:
                out[f.name] = check
    return out


def validate(params: Any, prefix: str = "") -> None:
    """`fields.validate` over `checks(type(params))`: a one-line FieldError on the first value refused."""
    for name, check in checks(type(params)).items():
        try:
            fields.check_value(name, check, getattr(params, name))
        except fields.FieldError as e:
            raise fields.FieldError(f"{prefix}{e}") from None


def checked_values(params_class: type, values: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """`values` with each checked field's value (declared or implied by its default) checked and normalised."""
    return fields.checked_values(params_class, values, prefix, checks(params_class))


def parse_overrides(params_class: type, texts: dict[str, str]) -> dict[str, Any]:
    """KEY -> text converted by each field's type (`fields.from_text`); unknown keys stay text."""
    known = checks(params_class)
    return {k: fields.from_text(known[k], k, v) if k in known else v for k, v in texts.items()}
