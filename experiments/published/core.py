"""The markers, the generator table and the check (see the package docstring)."""

from __future__ import annotations

import ast
import os
import re
from collections.abc import Callable
from typing import Any

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
# The docs whose numbers are all generated. docs/qbert.md's replay sizes build ALE consoles (ale-py, the `atari`
# extra the test command installs); nothing trains. docs/benchmarks.md's come from docs/benchmarks/*.json.
DOCS = (
    "README.md",
    "docs/results.md",
    "docs/deviations.md",
    "docs/usage.md",
    "docs/reliability.md",
    "docs/own_domain.md",
    "docs/qbert.md",
    "docs/benchmarks.md",
)

GENERATORS: dict[str, Callable[..., str]] = {}
MARKER = re.compile(r"<!-- gen: (?P<call>.*?) -->(?P<body>.*?)<!-- /gen -->", re.DOTALL)


def generator(fn: Callable[..., str]) -> Callable[..., str]:
    """Register `fn` under its name: a doc's marker `<!-- gen: name(args) -->` calls it."""
    if fn.__name__ in GENERATORS:
        raise ValueError(f"two generators named {fn.__name__!r}: rename one")
    GENERATORS[fn.__name__] = fn
    return fn


def _load_sections() -> None:
    from experiments.published import sections  # noqa: F401  (registers every section's generators)


def call(text: str) -> str:
    """Evaluate one marker's call, e.g. 'final_table("sensitivity-racetrack", settings=[1, 2])'."""
    _load_sections()
    try:
        node = ast.parse(text.strip(), mode="eval").body
    except SyntaxError as e:
        raise ValueError(f"marker call {text!r} is not a Python call: {e.msg}") from None
    if not isinstance(node, ast.Call) or not isinstance(node.func, ast.Name):
        raise ValueError(f"marker call {text!r} must be name(literal arguments)")
    if node.func.id not in GENERATORS:
        raise ValueError(f"marker call {text!r}: no generator {node.func.id!r} (experiments/published/sections)")
    try:
        args = [ast.literal_eval(a) for a in node.args]
        kwargs: dict[str, Any] = {k.arg: ast.literal_eval(k.value) for k in node.keywords}
    except ValueError:
        raise ValueError(f"marker call {text!r}: arguments must be literals") from None
    return str(GENERATORS[node.func.id](*args, **kwargs))


def render(text: str) -> str:
    """`text` with every marker's body regenerated. A body that starts on a new line is a block: its output
    stands on lines of its own between the markers."""

    def fill(m: re.Match) -> str:
        out = call(m.group("call"))
        if m.group("body").startswith("\n"):
            out = "\n" + out.strip("\n") + "\n"
        return f"<!-- gen: {m.group('call')} -->{out}<!-- /gen -->"

    return MARKER.sub(fill, text)


def check(root: str = ROOT, docs: tuple[str, ...] = DOCS, write: bool = False) -> list[str]:
    """Regenerate every doc; return one problem per line that differs and per hand-typed number (empty: all
    good). With `write`, write the regenerated docs first (the hand-typed numbers are still reported)."""
    from experiments.published.lint import bare_numbers

    problems: list[str] = []
    for doc in docs:
        path = os.path.join(root, doc)
        with open(path) as f:
            old = f.read()
        try:
            new = render(old)
        except Exception as e:  # a generator that fails names the doc it failed in
            problems.append(f"{doc}: {type(e).__name__}: {e}")
            continue
        if write and new != old:
            with open(path, "w") as f:
                f.write(new)
        elif new != old:
            old_lines, new_lines = old.split("\n"), new.split("\n")
            for i, (a, b) in enumerate(zip(old_lines, new_lines), start=1):
                if a != b:
                    problems.append(f"{doc}:{i}: generated text differs: has {a!r}, code writes {b!r}")
                    break
            if len(old_lines) != len(new_lines):
                problems.append(
                    f"{doc}: generated text differs in length ({len(old_lines)} vs {len(new_lines)} "
                    "lines): run python -m experiments.published"
                )
        problems += [f"{doc}:{line}: hand-typed number {snippet!r}" for line, snippet in bare_numbers(new)]
    return problems
