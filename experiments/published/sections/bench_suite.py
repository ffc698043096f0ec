"""docs/benchmarks.md, "The main job and the test suite": the test command's time on a fresh clone.

From a `benchmarks/suite_time.py` record (docs/benchmarks/<stem>.json: one row, `.ci/run` on a fresh clone of
one commit, its wall time, exit code and pytest's own summary). The main job's time comes from its committed
run folder through the common generators (`wall_s`, `steps_per_s`).
"""

from __future__ import annotations

from experiments.published.core import generator
from experiments.published.sections.benchmark_records import record
from experiments.published.sections.common import num


def _row(stem: str) -> dict:
    rec = record(stem)
    if rec["name"] != "suite_time" or len(rec["rows"]) != 1:
        raise ValueError(f"docs/benchmarks/{stem}.json is not one suite_time run")
    return rec["rows"][0]


def _minutes(seconds: float) -> str:
    m, s = divmod(round(seconds), 60)
    return f"{m} min {s:02d} s"


@generator
def suite_commit(stem: str) -> str:
    """The commit the suite ran on, short (as inline code)."""
    return f"`{_row(stem)['commit'][:7]}`"


@generator
def suite_outcome(stem: str) -> str:
    """pytest's counts, e.g. '532 passed' or '530 passed, 2 failed'; the exit code where pytest printed none."""
    row = _row(stem)
    if not row["pytest_counts"]:
        return f"no pytest summary (exit code {row['rc']})"
    return ", ".join(f"{num(n, 0)} {what}" for what, n in row["pytest_counts"].items() if what != "warnings")


@generator
def suite_time(stem: str, what: str = "wall") -> str:
    """'wall': the whole `.ci/run` (venv, install, linters, pytest); 'pytest': the seconds pytest reports;
    'setup': the rest (venv, install, linters)."""
    row = _row(stem)
    if what == "wall":
        return _minutes(row["wall_s"])
    if row["pytest_s"] is None:
        raise ValueError(f"docs/benchmarks/{stem}.json: pytest printed no summary")
    if what == "pytest":
        return _minutes(row["pytest_s"])
    if what == "setup":
        return _minutes(row["wall_s"] - row["pytest_s"])
    raise ValueError(f"suite_time: what={what!r}, expected 'wall', 'pytest' or 'setup'")


@generator
def suite_passed(stem: str) -> str:
    """'passed' if `.ci/run` exited 0, else 'failed (exit code N)'."""
    rc = _row(stem)["rc"]
    return "passed" if rc == 0 else f"failed (exit code {rc})"
