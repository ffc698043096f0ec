"""Flag parsers shared by the experiment commands (pure Python: they run before JAX starts)."""

from __future__ import annotations

import argparse
import os
import shlex
from collections.abc import Callable, Sequence

REPO_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PATH_FLAGS = ("--out", "--resume", "--cache-dir")  # flags whose value is a path on this machine


def command_line(prog: str, argv: Sequence[str], root: str = REPO_ROOT) -> str:
    """`prog argv` as one shell line, with the paths of `PATH_FLAGS` inside the repository relative to its
    root, so that a run folder's config.json and summary.md name no machine's directories; a path outside
    the repository is kept as the user typed it (relative to the root it would read `../../elsewhere/run1`)."""
    words, after_flag = [], False
    for word in argv:
        flag, eq, value = word.partition("=")
        if after_flag:
            word = _relative(word, root)
        elif eq and flag in PATH_FLAGS:
            word = f"{flag}={_relative(value, root)}"
        after_flag = word in PATH_FLAGS
        words.append(word)
    return " ".join([prog, *map(shlex.quote, words)])


def _relative(path: str, root: str) -> str:
    if not path or path.startswith("~"):  # "": no cache; "~/...": already names no machine
        return path
    full, root = os.path.abspath(path), os.path.abspath(root)
    if os.path.commonpath([full, root]) != root:  # outside the repository: as typed
        return path
    return os.path.relpath(full, root)


def positive(name: str, allow_zero: bool = False) -> Callable[[str], int]:
    """An integer flag >= 1 (>= 0 with `allow_zero`); "3e7" is accepted for large counts."""

    def parse(text: str) -> int:
        try:
            value = int(float(text)) if "e" in text.lower() else int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer, got {text!r}") from None
        if value < (0 if allow_zero else 1):
            raise argparse.ArgumentTypeError(f"{name} must be >= {0 if allow_zero else 1}, got {value}")
        return value

    return parse


def number(
    name: str, lo: float | None = None, hi: float | None = None, lo_open: bool = False
) -> Callable[[str], float]:
    """A finite float flag in [lo, hi] ((lo, hi] with `lo_open`); NaN and Inf are refused."""
    from gracias_jax.fields import Check, FieldError, check_value  # pure Python; jax is not started

    check = Check(float, lo=lo, hi=hi, lo_open=lo_open)

    def parse(text: str) -> float:
        try:
            return check_value(name, check, float(text))
        except ValueError as e:
            raise argparse.ArgumentTypeError(
                str(e) if isinstance(e, FieldError) else f"{name} must be {check.allowed()}, got {text!r}"
            ) from None

    return parse


def agent_list(valid: Sequence[str]) -> Callable[[str], tuple[str, ...]]:
    """Comma-separated agent names, each one of `valid`, duplicates dropped."""

    def parse(text: str) -> tuple[str, ...]:
        names = tuple(dict.fromkeys(a.strip().lower() for a in text.split(",") if a.strip()))
        unknown = [a for a in names if a not in valid]
        if unknown or not names:
            raise argparse.ArgumentTypeError(
                f"unknown agent(s) {', '.join(unknown) or '(none given)'}; choose from {', '.join(valid)}"
            )
        return names

    return parse


def setting_list(num_settings: int | None, table: str) -> Callable[[str], tuple[int, ...]]:
    """Comma-separated 1-based reward settings (or 'all'), sorted; `table` names where they are defined.

    With `num_settings` None (the domain is not known yet) only the lower bound is checked and 'all'
    gives the empty tuple, for the caller to fill in and to check the upper bound.
    """

    def parse(text: str) -> tuple[int, ...]:
        if text.strip().lower() == "all":
            return tuple(range(1, num_settings + 1)) if num_settings is not None else ()
        try:
            values = tuple(dict.fromkeys(int(s) for s in text.split(",") if s.strip()))
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"settings must be comma-separated integers or 'all', got {text!r}"
            ) from None
        bad = [s for s in values if not 1 <= s <= (num_settings or s)]
        if bad or not values:
            raise argparse.ArgumentTypeError(
                f"reward setting(s) {bad or '(none given)'} out of range: {table} has settings 1..{num_settings or 'N'}"
            )
        return tuple(sorted(values))

    return parse


def override(text: str) -> tuple[str, str]:
    """KEY=VALUE; the value stays text, to be converted by the field's declared type (`gracias_jax.fields`)."""
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise argparse.ArgumentTypeError(f"--set takes KEY=VALUE, got {text!r}")
    return key.strip(), value


def refuse_beside_resume(
    parser: argparse.ArgumentParser, argv: Sequence[str], command: str, may_change: Sequence[str]
) -> None:
    """Exit 2 if `argv` gives, beside --resume, a flag that would change the resumed run's numbers."""
    others = [a for a in argv if a.startswith("--") and a.split("=")[0] not in tuple(may_change) + ("--resume",)]
    if others:
        parser.error(
            f"--resume takes the resumed {command}'s own flags; {', '.join(others)} cannot change "
            f"(only {', '.join(may_change) or 'none'} may be given)"
        )
