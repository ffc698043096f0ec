"""docs/benchmarks.md's numbers, from the benchmark records under docs/benchmarks/ (benchmarks/record.py).

Every generator takes the record's file stem first (`docs/benchmarks/<stem>.json`) and computes what it states
from the record's raw rows (every repeat's rate), its machine and its times, never from a typed number.
The rows of an env_throughput record: env, method ('python_loop' or 'jit_scan_vmap'), batch, steps_per_call,
rates (env-steps/s of each timed call).
"""

from __future__ import annotations

import functools
import json
import os
import shlex
import statistics
from collections.abc import Sequence
from typing import Any

from experiments.published.core import ROOT, generator
from experiments.published.sections.common import num

RECORDS = os.path.join(ROOT, "docs", "benchmarks")
LOOP = "python_loop"


# ---- reading a record -------------------------------------------------------------------------------------


@functools.cache
def record(stem: str) -> dict[str, Any]:
    """docs/benchmarks/<stem>.json."""
    with open(os.path.join(RECORDS, f"{stem}.json")) as f:
        return json.load(f)


def envs_of(rec: dict[str, Any]) -> list[str]:
    """The record's envs, in row order."""
    return list(dict.fromkeys(r["env"] for r in rec["rows"]))


def row(rec: dict[str, Any], env: str, batch: int | None = None) -> dict[str, Any]:
    """The row of `env` at vmapped batch `batch`; None: its Python-loop baseline."""
    for r in rec["rows"]:
        if r["env"] == env and (r["method"] == LOOP if batch is None else r["method"] != LOOP and r["batch"] == batch):
            return r
    have = sorted(r["batch"] for r in rec["rows"] if r["env"] == env and r["method"] != LOOP)
    raise ValueError(f"record {rec['name']!r} has no {env!r} row at batch {batch} (batches {have})")


def batches(rec: dict[str, Any], env: str) -> list[int]:
    """`env`'s vmapped batch sizes, in row order."""
    return [r["batch"] for r in rec["rows"] if r["env"] == env and r["method"] != LOOP]


def median(r: dict[str, Any]) -> float:
    """The row's median rate (env-steps/s)."""
    return statistics.median(r["rates"])


def ratio(rec: dict[str, Any], env: str, batch: int | None) -> float:
    """Median rate at `batch` over the median rate of the same env's Python loop in the same record."""
    return median(row(rec, env, batch)) / median(row(rec, env))


def peak(rec: dict[str, Any], env: str) -> int:
    """The batch with the highest median rate."""
    return max(batches(rec, env), key=lambda b: median(row(rec, env, b)))


# ---- formatting -------------------------------------------------------------------------------------------


def rate_text(x: float) -> str:
    """A rate as the benchmark prints it: '1.70M' from a million on, else '60.7k'."""
    return f"{num(x / 1e6, 2)}M" if x >= 1e6 else f"{num(x / 1e3, 1)}k"


def _hm(utc: str) -> str:
    return utc[11:16]


# ---- inline -----------------------------------------------------------------------------------------------


def _software(rec: dict[str, Any]) -> str:
    """'jax 0.10.2 on 1 cpu device', or for a record of a benchmark that runs no JAX (`record.write(with_jax=False)`)
    the software its `extra` lists ('morl-baselines 1.3.0, ..., torch 2.14.1 on 1 thread')."""
    m = rec["machine"]
    if "jax" not in m:
        software = dict(rec["extra"]["software"])
        threads = software.pop("torch_threads")
        listed = ", ".join(f"{name} {v}" for name, v in software.items())
        return f"{listed} on {threads} thread{'s' if threads > 1 else ''}, no JAX"
    kinds = [d.split(":", 1) for d in m["devices"]]  # 'platform:device_kind'
    names = sorted({k if k.lower() == p.lower() else f"{p} {k}" for p, k in kinds})
    devices = f"{len(kinds)} {', '.join(names)} device" + ("s" if len(kinds) > 1 else "")
    return f"jax {m['jax']} on {devices}"


@generator
def bench_machine(stem: str) -> str:
    """One phrase: CPU model, cores, flags, jax, date and UTC times, load before/after, commit, what ran beside."""
    rec = record(stem)
    m, git = rec["machine"], rec["git"]
    flags = ", ".join(m["cpu_flags"]) or "no avx2"
    load = lambda avg: num(avg[0], 1)  # noqa: E731  (the 1-minute average)
    tree = "commit unknown"
    if git and git.get("commit"):
        changed = git.get("changed") or []
        named = f" ({', '.join(f'`{c}`' for c in changed)})" if 0 < len(changed) <= 3 else ""
        tree = f"commit `{git['commit'][:7]}`" + (f" with uncommitted changes{named}" if git["dirty"] else "")
    return (
        f"{m['cpu_model']} ({m['cpu_count']} cores; {flags}), {_software(rec)}; "
        f"{rec['started_utc'][:10]} {_hm(rec['started_utc'])}-{_hm(rec['ended_utc'])} UTC, "
        f"1-minute load average {load(rec['load_before'])} before and {load(rec['load_after'])} after; "
        f"{tree}; beside it: {rec['beside']}"
    )


@generator
def bench_rate(stem: str, env: str, batch: int | None = None, how: str = "median") -> str:
    """An env's rate at `batch` (None: the Python loop), 'median', 'min' or 'max' of the repeats ('1.70M')."""
    r = row(record(stem), env, batch)
    pick = {"median": statistics.median, "min": min, "max": max}
    if how not in pick:
        raise ValueError(f"bench_rate how {how!r}: one of {sorted(pick)}")
    return rate_text(pick[how](r["rates"]))


@generator
def bench_ratio(stem: str, env: str, batch: int, digits: int = 0) -> str:
    """An env's median rate at `batch` over its Python loop's median, same record ('180x')."""
    return f"{num(ratio(record(stem), env, batch), digits)}x"


@generator
def bench_between(stem: str, env: str, other: str, batch: int | None = None, digits: int = 0) -> str:
    """`env`'s median rate over `other`'s at the same `batch` (None: each at its own peak batch) ('30x')."""
    rec = record(stem)
    a = median(row(rec, env, batch if batch is not None else peak(rec, env)))
    b = median(row(rec, other, batch if batch is not None else peak(rec, other)))
    return f"{num(a / b, digits)}x"


@generator
def bench_peak(stem: str, env: str, what: str = "batch") -> str:
    """At the batch with the highest median rate: the 'batch' ('4,096'), its 'rate' or its 'ratio' to the loop."""
    rec = record(stem)
    b = peak(rec, env)
    if what == "batch":
        return f"{b:,}"
    if what == "rate":
        return rate_text(median(row(rec, env, b)))
    if what == "ratio":
        return f"{num(ratio(rec, env, b), 0)}x"
    raise ValueError(f"bench_peak what {what!r}: one of batch, rate, ratio")


@generator
def bench_us(stem: str, env: str, batch: int | None = None, digits: int = 1) -> str:
    """Microseconds per env-step at `batch` (None: the Python loop), from the median rate."""
    return num(1e6 / median(row(record(stem), env, batch)), digits)


@generator
def bench_setting(stem: str, key: str) -> str:
    """One of the script's settings as the record states them (e.g. 'repeats', 'steps', 'target_seconds')."""
    settings = record(stem)["extra"]["settings"]
    if key not in settings:
        raise ValueError(f"record {stem!r} has no setting {key!r} (it has {sorted(settings)})")
    value = settings[key]
    return f"{value:,}" if isinstance(value, int) else str(value)


@generator
def bench_wall_s(stem: str) -> str:
    """The run's wall time in seconds (its start to its end, to the second)."""
    import datetime

    rec = record(stem)
    t = [datetime.datetime.strptime(rec[k], "%Y-%m-%dT%H:%M:%SZ") for k in ("started_utc", "ended_utc")]
    return f"{(t[1] - t[0]).total_seconds():,.0f}"


# ---- blocks -----------------------------------------------------------------------------------------------


@generator
def bench_command(stem: str) -> str:
    """The exact command of the record, as an indented code line run from the repository root."""
    return "    python " + shlex.join(record(stem)["command"])


@generator
def bench_table(stem: str, envs: Sequence[str] | None = None) -> str:
    """The table benchmarks/env_throughput.py prints, from the record's raw rows: per env its Python loop and
    each batch; median and min-max of the repeats, and the median over the same env's loop median."""
    rec = record(stem)
    lines = [
        "| env | how | steps per call | env-steps/s (median) | min - max | vs. Python loop |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for env in envs or envs_of(rec):
        for b in [None, *batches(rec, env)]:
            r = row(rec, env, b)
            how = "Python loop, 1 env" if b is None else f"jit(scan(vmap)), B={b}"
            lines.append(
                f"| {env} | {how} | {r['steps_per_call']} | {rate_text(median(r))} | "
                f"{rate_text(min(r['rates']))} - {rate_text(max(r['rates']))} | {num(ratio(rec, env, b), 1)}x |"
            )
    return "\n".join(lines)
