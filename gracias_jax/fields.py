"""Declared dataclass fields: each field's type and range stated once, next to it, and checked before JAX runs.

    module_lr: float = bounded(1e-2, lo=0, lo_open=True, paper=1e-2)
    num_food: int = bounded(10, kind=int, lo=1, pytree_node=False)

`bounded` is `dataclasses.field` with a `Check` in its metadata (flax's
`struct.dataclass` reads `pytree_node` from the same metadata). `validate(obj)`
walks `dataclasses.fields(obj)` and refuses, in one line naming the field, the
value, the allowed range and (where given) the paper's value, anything of the
wrong type (a bool is not a number, an int field refuses 2.5, a tuple field a
bare int), any NaN/Inf, and anything out of range. `from_text` converts the
strings of `--set KEY=VALUE` by the field's declared type.

Only concrete Python/numpy values can be checked: a JAX tracer (a value inside
`jit`/`vmap`) is passed through unchecked, so validate params where they are
built (`envs.make`, `envs.reward_settings`, `make_config`), never in a step.
"""

from __future__ import annotations

import ast
import dataclasses
import math
from typing import Any

import jax
import numpy as np

# Field kinds besides the scalar types float, int, bool and str.
INTS = "tuple of ints"
BOOLS = "tuple of bools"
FLOATS = "tuple of floats"
ARRAY = "array"


@dataclasses.dataclass(frozen=True)
class Check:
    """What one field accepts."""

    kind: Any = float  # float | int | bool | str | INTS | BOOLS | FLOATS | ARRAY
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False  # lo itself is refused
    hi_open: bool = False
    choices: tuple = ()  # for str fields
    optional: str = ""  # when set, None is allowed and this says what None means
    paper: Any = None  # the paper's value, quoted in refusals
    columns: int | None = None  # ARRAY: rows of this many numbers, shape [n, columns]

    def allowed(self) -> str:
        """The allowed values, in words (the `must be ...` part of a refusal)."""
        if self.kind is bool:
            text = "True or False"
        elif self.kind is str:
            text = f"one of {self.choices}" if self.choices else "a non-empty string"
        elif self.kind in (INTS, BOOLS):
            item = "integers" + _range(self.lo, self.hi, self.lo_open, self.hi_open) if self.kind is INTS else "bools"
            text = f"a tuple of {item}"
        elif self.kind is FLOATS:
            text = "a tuple of finite numbers" + _range(self.lo, self.hi, self.lo_open, self.hi_open)
        elif self.kind is ARRAY:
            text = f"finite numbers of shape [n, {self.columns}]"
        elif self.kind is int:
            text = "an integer" + _range(self.lo, self.hi, self.lo_open, self.hi_open)
        elif self.lo == 0 and self.lo_open and self.hi is None:
            text = "positive and finite"  # the learning rates' wording since the first release
        else:
            text = "a finite number" + _range(self.lo, self.hi, self.lo_open, self.hi_open)
        return text + (f" (or None: {self.optional})" if self.optional else "")


def _range(lo: float | None, hi: float | None, lo_open: bool, hi_open: bool) -> str:
    if lo is not None and hi is not None:
        return f" in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    if lo is not None:
        return f" {'>' if lo_open else '>='} {lo:g}"
    if hi is not None:
        return f" {'<' if hi_open else '<='} {hi:g}"
    return ""


def bounded(
    default: Any = dataclasses.MISSING,
    *,
    kind: Any = float,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = False,
    choices: tuple = (),
    optional: str = "",
    paper: Any = None,
    columns: int | None = None,
    pytree_node: bool | None = None,
    default_factory: Any = dataclasses.MISSING,
) -> Any:
    """A dataclass field whose metadata declares what it accepts (see `Check`)."""
    metadata: dict[str, Any] = {"check": Check(kind, lo, hi, lo_open, hi_open, choices, optional, paper, columns)}
    if pytree_node is not None:
        metadata["pytree_node"] = pytree_node
    return dataclasses.field(default=default, default_factory=default_factory, metadata=metadata)


def checks(cls_or_obj: Any) -> dict[str, Check]:
    """name -> Check of every declared field of a dataclass (or instance)."""
    return {f.name: f.metadata["check"] for f in dataclasses.fields(cls_or_obj) if "check" in f.metadata}


def check_declared(cls: Any, what: str) -> None:
    """A ValueError unless `cls` is a frozen dataclass whose every field is `bounded` (type and range declared)
    with a default that its own check accepts: what a plug-in's own fields must be to be set by name."""
    params: Any = getattr(cls, "__dataclass_params__", None)  # the decorator's arguments (not in typeshed)
    if not (isinstance(cls, type) and dataclasses.is_dataclass(cls) and params.frozen):
        raise ValueError(f"{what} must be a frozen dataclass (@dataclasses.dataclass(frozen=True)), got {cls!r}.")
    for f in dataclasses.fields(cls):
        if "check" not in f.metadata:
            raise ValueError(f"{what}: declare {f.name}'s type and range with gracias_jax.fields.bounded.")
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ValueError(f"{what}: {f.name} needs a default (every setting of a plug-in has one).")
    try:
        validate(cls())
    except FieldError as e:
        raise ValueError(f"{what}: its default {e}") from None


class FieldError(ValueError):
    """A value a declared field does not accept; the message is one line."""


def refuse(name: str, check: Check, value: Any, why: str = "") -> FieldError:
    paper = f" (paper: {check.paper!r})" if check.paper is not None else ""
    return FieldError(f"{name} must be {check.allowed()}, got {_show(value)}{why}{paper}.")


def _show(value: Any) -> str:
    if getattr(value, "ndim", 0):  # numpy or JAX arrays, without their type and dtype
        return np.array2string(np.asarray(value), separator=", ", threshold=20).replace("\n", "")
    return repr(value)


def _number(value: Any) -> Any:
    """A Python scalar for a 0-d numpy/JAX value; anything else unchanged."""
    if isinstance(value, np.generic) or (hasattr(value, "shape") and hasattr(value, "dtype") and value.shape == ()):
        return np.asarray(value).item()
    return value


def _in_range(x: float, c: Check) -> bool:
    if c.lo is not None and (x < c.lo or (c.lo_open and x == c.lo)):
        return False
    return not (c.hi is not None and (x > c.hi or (c.hi_open and x == c.hi)))


def check_value(name: str, check: Check, value: Any) -> Any:
    """`value` if `check` accepts it (Python ints of float fields become floats); else a FieldError."""
    if isinstance(value, jax.core.Tracer):
        return value  # inside jit/vmap: nothing concrete to check (see the module docstring)
    if value is None and check.optional:
        return None
    kind = check.kind
    if kind is ARRAY:
        try:
            array = np.asarray(value, np.float64)
        except (TypeError, ValueError):
            raise refuse(name, check, value) from None
        if array.ndim != 2 or array.shape[1] != check.columns or not np.all(np.isfinite(array)):
            raise refuse(name, check, value, f" (shape {array.shape})" if array.ndim != 2 else "")
        return value
    if kind in (INTS, BOOLS, FLOATS):
        if not isinstance(value, (tuple, list)):
            raise refuse(name, check, value, f" ({type(value).__name__}; one element is written (x,))")
        item = Check({INTS: int, FLOATS: float}.get(kind, bool), check.lo, check.hi, check.lo_open, check.hi_open)
        return tuple(check_value(f"{name}[{i}]", item, _number(v)) for i, v in enumerate(value))
    value = _number(value)
    if kind is bool:
        if not isinstance(value, bool):
            raise refuse(name, check, value)
        return value
    if kind is str:  # no choices: any non-empty string (a name checked elsewhere, e.g. against a registry)
        if not isinstance(value, str) or (value not in check.choices if check.choices else not value):
            raise refuse(name, check, value)
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise refuse(name, check, value, f" ({type(value).__name__})")
    if kind is int and not isinstance(value, int):
        raise refuse(name, check, value)
    if not math.isfinite(value) or not _in_range(value, check):
        raise refuse(name, check, value)
    return float(value) if kind is float else value


def validate(obj: Any, prefix: str = "") -> None:
    """Raise a one-line FieldError (prefixed by `prefix`) on the first declared field of `obj` it refuses."""
    for name, check in checks(obj).items():
        try:
            check_value(name, check, getattr(obj, name))
        except FieldError as e:
            raise FieldError(f"{prefix}{e}") from None


def checked_values(
    cls: Any, values: dict[str, Any], prefix: str = "", declared: dict[str, Check] | None = None
) -> dict[str, Any]:
    """`values` (field -> value) with each checked field's value checked and normalised; others untouched.
    The checks are `cls`'s declared ones (`checks(cls)`) unless `declared` gives them."""
    declared = checks(cls) if declared is None else declared
    out = dict(values)
    for name, value in values.items():
        if name in declared:
            try:
                out[name] = check_value(name, declared[name], value)
            except FieldError as e:
                raise FieldError(f"{prefix}{e}") from None
    return out


def from_text(check: Check, name: str, text: str) -> Any:
    """The value of `name=text` (a command-line override) converted by the field's declared type, unchecked."""
    t = text.strip()
    if check.optional and t.lower() == "none":
        return None
    if check.kind is float:
        try:
            return float(t)
        except ValueError:
            raise FieldError(f"{name}={text}: not a float ({name} must be {check.allowed()}).") from None
    if check.kind is int:
        try:
            return int(t)
        except ValueError:
            pass
        try:
            number = float(t)  # "3e4"
        except ValueError:
            number = math.nan
        if number.is_integer():
            return int(number)
        raise FieldError(f"{name}={text}: not an integer ({name} must be {check.allowed()}).")
    if check.kind is bool:
        if t.lower() in ("true", "false"):
            return t.lower() == "true"
        raise FieldError(f"{name}={text}: not a bool (true or false).")
    if check.kind is str:
        return t
    return literal(name, t, f" ({name} must be {check.allowed()})")  # tuples, arrays: "(64, 64)", "[[0, 0, 1, 1]]"


def literal(name: str, text: str, hint: str = "") -> Any:
    """The Python literal `text` (a number, tuple, list, ...) of override `name`, or a one-line FieldError."""
    try:
        return ast.literal_eval(text.strip())
    except (ValueError, SyntaxError):
        raise FieldError(f"{name}={text}: not a Python literal{hint}.") from None


def parse_overrides(cls: Any, texts: dict[str, str]) -> dict[str, Any]:
    """KEY -> text overrides converted by `cls`'s declared field types (unknown keys stay text, for the caller to
    refuse with its list of valid keys)."""
    declared = checks(cls)
    return {k: from_text(declared[k], k, v) if k in declared else v for k, v in texts.items()}
