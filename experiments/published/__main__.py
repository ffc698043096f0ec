"""python -m experiments.published [--check] [FILE ...]: regenerate (or check) the published docs' numbers."""

from __future__ import annotations

import argparse
import sys

from experiments.published.core import DOCS, check


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m experiments.published",
        description="Regenerate every measured number of " + ", ".join(DOCS) + ".",
    )
    parser.add_argument(
        "files", nargs="*", help="these markdown files instead (paths from the repository root or absolute)"
    )
    parser.add_argument(
        "--check", action="store_true", help="write nothing; exit 1 on any difference or hand-typed number"
    )
    args = parser.parse_args(argv)
    docs = tuple(args.files) or DOCS
    problems = check(docs=docs, write=not args.check)
    for p in problems:
        print(p)
    if not args.check:
        print(f"regenerated {', '.join(docs)}" + (f"; {len(problems)} problems left" if problems else ""))
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
