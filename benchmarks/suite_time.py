"""How long the README's test command takes on a fresh clone: `.ci/run`, timed, with what pytest reports.

The tree's committed HEAD is cloned into a new temporary folder (uncommitted changes do not travel: this is
what CI runs), `.ci/run` runs there (venv, install from pyproject.toml, linters, the whole pytest suite), and
the wall time, the exit code and pytest's own summary line (tests passed, failed, skipped; its seconds) go into
a record (benchmarks/record.py), from which docs/benchmarks.md's "The test suite" numbers are generated.

    python benchmarks/suite_time.py --record docs/benchmarks/suite_time-DATE.json --beside "nothing"

The clone is deleted afterwards unless `--keep DIR` names where to clone it; its full output is in
`--log PATH` (default: beside the record, `.log` for `.json`, not meant to be committed).
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from anywhere in the repo

from benchmarks import record  # noqa: E402

# pytest's last line, e.g. "532 passed, 3 skipped, 2 warnings in 1577.21s (0:26:17)"
SUMMARY = re.compile(r"^=*\s*(?P<counts>(?:\d+ \w+(?:, )?)+) in (?P<seconds>[\d.]+)s", re.MULTILINE)
COLUMNS = {
    "command": "what ran, in the clone's root",
    "commit": "the commit cloned (HEAD of the tree the script ran from)",
    "wall_s": "wall-clock seconds of the whole command (venv, install, linters, pytest)",
    "rc": "its exit code (0: passed)",
    "pytest_counts": "pytest's summary counts by outcome ('passed', 'failed', 'skipped', ...), {} if none printed",
    "pytest_s": "the seconds pytest itself reports (null if it printed no summary)",
}


def pytest_summary(output: str) -> tuple[dict[str, int], float | None]:
    """The counts and seconds of pytest's last summary line in `output` ({}, None if there is none)."""
    matches = list(SUMMARY.finditer(output))
    if not matches:
        return {}, None
    last = matches[-1]
    counts = {}
    for part in last.group("counts").split(", "):
        n, outcome = part.split(" ", 1)
        counts[outcome] = int(n)
    return counts, float(last.group("seconds"))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--keep", metavar="DIR", help="clone into DIR (must not exist) and keep it")
    parser.add_argument("--log", metavar="PATH", help="the command's full output (default: the record's .log)")
    record.add_flags(parser)
    args = record.parse(parser, argv)

    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=record.ROOT, capture_output=True, text=True)
    if commit.returncode != 0:
        parser.error(f"{record.ROOT} is not a git checkout: {commit.stderr.strip()}")
    parent = None if args.keep else tempfile.mkdtemp(prefix="suite-time-")
    clone = Path(args.keep) if args.keep else Path(parent) / "clone"
    if clone.exists():
        parser.error(f"--keep {clone}: already exists; name a new folder")
    log = Path(args.log or (Path(args.record).with_suffix(".log") if args.record else clone.parent / "suite.log"))
    subprocess.run(["git", "clone", "--quiet", str(record.ROOT), str(clone)], check=True)
    command = ".ci/run"
    print(f"# {command} on a fresh clone of {commit.stdout.strip()[:7]} in {clone}; output: {log}", flush=True)
    t0 = time.perf_counter()
    with open(log, "w") as out:
        done = subprocess.run(["bash", command], cwd=clone, stdout=out, stderr=subprocess.STDOUT)
    wall = time.perf_counter() - t0
    counts, seconds = pytest_summary(log.read_text())
    print(f"# rc={done.returncode}, {wall:.0f} s wall; pytest: {counts or 'no summary'}, {seconds} s", flush=True)
    if args.record:
        row = {
            "command": command,
            "commit": commit.stdout.strip(),
            "wall_s": wall,
            "rc": done.returncode,
            "pytest_counts": counts,
            "pytest_s": seconds,
        }
        record.write(args.record, name="suite_time", command=sys.argv, rows=[row], columns=COLUMNS, beside=args.beside)
    if parent:
        shutil.rmtree(parent, ignore_errors=True)
    return done.returncode


if __name__ == "__main__":
    sys.exit(main())
