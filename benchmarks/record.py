"""A benchmark's committed record: what it measured (every raw number), where, when and beside what.

A benchmark script adds the two flags and writes one JSON file at its end:

    parser = argparse.ArgumentParser(...)
    record.add_flags(parser)                 # --record PATH and --beside TEXT
    args = record.parse(parser, argv)        # refuses --record without a non-empty --beside
    ...                                      # measure; rows: one dict per table row, raw numbers unrounded
    if args.record:
        record.write(args.record, name="env_throughput", command=sys.argv, rows=rows,
                     columns={"env": "domain name", ...}, beside=args.beside)

The record's start (UTC time, load average, git state) is taken by `parse`, which a script calls first (importing
this module runs nothing); `start()` takes one to pass as `write(..., started=...)` instead. The docs' tables and
inline numbers are generated from the records (experiments/published/sections/benchmark_records.py reads
docs/benchmarks/<stem>.json), never typed.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import subprocess
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
SCHEMA = 1  # bump when a field changes meaning; the generators read this
FLAGS = ("avx2", "avx512f", "fma")  # the CPU extensions that change XLA:CPU's speed (and float rounding)


def cpu_model() -> str:
    """The CPU's model name (/proc/cpuinfo's first 'model name'; `platform.processor()` elsewhere)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def cpu_flags() -> list[str]:
    """Those of FLAGS the CPU has (/proc/cpuinfo's first 'flags' line; empty where it cannot be read)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                have = set(line.split(":", 1)[1].split())
                return [f for f in FLAGS if f in have]
    except OSError:
        pass
    return []


def machine(with_jax: bool = True) -> dict[str, Any]:
    """What identifies the machine and the software: CPU, cores, flags, python, and (`with_jax`) jax/jaxlib and the
    devices; a benchmark that runs no JAX (benchmarks/morl_gpils_cost.py, in MORL-Baselines' own venv) passes False
    and lists its own software in the record's `extra`."""
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        usable = os.cpu_count()
    info = {
        "cpu_model": cpu_model(),
        "cpu_count": os.cpu_count(),
        "cpus_usable": usable,
        "cpu_flags": cpu_flags(),
        "platform": platform.platform(),
        "python": platform.python_version(),
    }
    if with_jax:
        import jax
        import jaxlib

        info.update(
            jax=jax.__version__,
            jaxlib=jaxlib.__version__,
            devices=[f"{d.platform}:{d.device_kind}" for d in jax.devices()],
        )
    return info


def git_state() -> dict[str, Any]:
    """The tree's commit (`git rev-parse HEAD`) and whether it had uncommitted changes (`git status
    --porcelain`, untracked files included, listed in 'changed'); None fields outside a git checkout."""

    def git(*args: str) -> str | None:
        try:
            out = subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, timeout=30)
        except (OSError, subprocess.SubprocessError):
            return None
        return out.stdout if out.returncode == 0 else None

    commit, status = git("rev-parse", "HEAD"), git("status", "--porcelain")
    changed = [line[3:] for line in (status or "").splitlines() if line.strip()]
    return {
        "commit": commit.strip() if commit else None,
        "dirty": bool(changed) if status is not None else None,
        "changed": changed,
    }


def now_utc() -> str:
    """The time now, UTC, ISO 8601 to the second ('2026-12-25T02:11:00Z')."""
    return datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def start() -> dict[str, Any]:
    """A record's start: UTC time, `os.getloadavg()` (1, 5, 15 min) and the git state, taken now."""
    return {"utc": now_utc(), "load": list(os.getloadavg()), "git": git_state()}


_started: dict[str, Any] | None = None  # the default start of `write`: taken by `parse`, when a script begins


def _beside(text: str) -> str:
    if not text.strip():
        raise argparse.ArgumentTypeError("must say what else ran on the machine (e.g. 'nothing', 'a pytest run')")
    return text.strip()


def add_flags(parser: argparse.ArgumentParser) -> None:
    """Add --record PATH and --beside TEXT to a benchmark's parser (check them with `parse`)."""
    parser.add_argument("--record", metavar="PATH", help="also write the raw numbers as a JSON record (needs --beside)")
    parser.add_argument(
        "--beside",
        metavar="TEXT",
        type=_beside,
        help="with --record: what else ran on the machine meanwhile ('nothing' if nothing), stored in the record",
    )


def parse(parser: argparse.ArgumentParser, argv: Sequence[str] | None = None) -> argparse.Namespace:
    """`parser.parse_args(argv)`, with an argparse error for --record without --beside."""
    global _started
    _started = start()
    args = parser.parse_args(argv)
    if args.record and not args.beside:
        parser.error("--record needs --beside TEXT: what else ran on the machine ('nothing' if nothing)")
    return args


def write(
    path: str | os.PathLike,
    *,
    name: str,
    command: Sequence[str],
    rows: Sequence[Mapping[str, Any]],
    columns: Mapping[str, str],
    beside: str,
    extra: Mapping[str, Any] | None = None,
    started: Mapping[str, Any] | None = None,
    with_jax: bool = True,
) -> dict[str, Any]:
    """Write the record of one benchmark run to `path` (JSON), say so on stdout, and return it.

    `command` is the exact command line (`sys.argv`); `rows` one dict per table row with the raw numbers
    (every repeat, unrounded), whose keys are `columns` (name -> what it holds, with its unit); `beside` what
    else ran on the machine; `extra` the script's settings and anything else the docs may need; `started`
    a `start()` (default: the one `parse` took, else now); `with_jax` as in `machine`."""
    if not beside or not beside.strip():
        raise ValueError("a record needs `beside`: what else ran on the machine ('nothing' if nothing)")
    for i, row in enumerate(rows):
        if set(row) != set(columns):
            raise ValueError(f"row {i} has keys {sorted(row)}, the columns are {sorted(columns)}")
    started = started or _started or start()
    record = {
        "schema": SCHEMA,
        "name": name,
        "command": list(command),
        "git": started["git"],
        "started_utc": started["utc"],
        "ended_utc": now_utc(),
        "load_before": list(started["load"]),
        "load_after": list(os.getloadavg()),
        "machine": machine(with_jax),
        "beside": beside.strip(),
        "columns": dict(columns),
        "rows": [dict(r) for r in rows],
        "extra": dict(extra or {}),
    }
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record, indent=1) + "\n")
    print(f"# record: {path}", flush=True)
    return record
