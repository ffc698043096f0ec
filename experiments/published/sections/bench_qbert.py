"""docs/qbert.md's "Throughput" numbers, from benchmarks/qbert_throughput.py's record (its raw-environment mode;
docs/benchmarks/<stem>.json, written by benchmarks/record.py).

Every generator takes the record's file stem first and computes what it states from the record's raw rows
(every timed repeat's rates), never from a typed number. The rows of a qbert_throughput record: num_envs, steps,
raw_wall, raw_cpu, jit_wall, jit_cpu (env-steps/s of each timed repeat; 'raw': AtariVectorEnv.step from a
Python loop, 'jit': the jitted Qbert step in one lax.scan; 'wall': per wall-clock second, 'cpu': per CPU
second of the process). The machine, command, wall time and settings: benchmark_records' bench_machine,
bench_command, bench_wall_s and bench_setting.
"""

from __future__ import annotations

import statistics
from typing import Any

from experiments.published.core import generator
from experiments.published.sections.benchmark_records import record
from experiments.published.sections.common import num

SIDES = ("raw", "jit")
PERS = ("wall", "cpu")

med = statistics.median


def _row(stem: str, num_envs: int) -> dict[str, Any]:
    rows = record(stem)["rows"]
    for r in rows:
        if r["num_envs"] == num_envs:
            return r
    raise ValueError(f"record {stem!r} has no row at num_envs={num_envs} (it has {[r['num_envs'] for r in rows]})")


def _key(side: str, per: str) -> str:
    if side not in SIDES or per not in PERS:
        raise ValueError(f"side {side!r} / per {per!r}: side one of {SIDES}, per one of {PERS}")
    return f"{side}_{per}"


def _ratio(r: dict[str, Any], per: str) -> float:
    """The jitted side's median over the raw side's median, per wall or per CPU second."""
    return med(r[_key("jit", per)]) / med(r[_key("raw", per)])


def _sizes(stem: str) -> list[int]:
    return [r["num_envs"] for r in record(stem)["rows"]]


# ---- inline -----------------------------------------------------------------------------------------------


@generator
def qbert_bench_rate(stem: str, num_envs: int, side: str, per: str = "wall", how: str = "median") -> str:
    """A side's ('raw' or 'jit') env-steps/s at `num_envs`, per 'wall' or 'cpu' second: the 'median', 'min' or
    'max' of the repeats ('2,345')."""
    pick = {"median": med, "min": min, "max": max}
    if how not in pick:
        raise ValueError(f"qbert_bench_rate how {how!r}: one of {sorted(pick)}")
    return f"{pick[how](_row(stem, num_envs)[_key(side, per)]):,.0f}"


@generator
def qbert_bench_ratio(stem: str, num_envs: int, per: str = "wall", digits: int = 2) -> str:
    """The jitted median over the raw median at `num_envs`, per 'wall' or 'cpu' second ('0.93')."""
    return num(_ratio(_row(stem, num_envs), per), digits)


@generator
def qbert_bench_ratio_range(stem: str, per: str = "wall", digits: int = 2) -> str:
    """The jitted / raw ratio's smallest and largest over the record's sizes ('0.85-0.97')."""
    ratios = [_ratio(_row(stem, n), per) for n in _sizes(stem)]
    return f"{num(min(ratios), digits)}-{num(max(ratios), digits)}"


@generator
def qbert_bench_spread(stem: str, num_envs: int, side: str, per: str = "wall", digits: int = 2) -> str:
    """How far a side's repeats spread: the fastest repeat over the slowest at `num_envs` ('1.31x')."""
    rates = _row(stem, num_envs)[_key(side, per)]
    return f"{num(max(rates) / min(rates), digits)}x"


@generator
def qbert_bench_widest(stem: str, per: str = "wall", digits: int = 2) -> str:
    """The widest spread of any side's repeats over the record's sizes, and where: '2.00x (the jitted side at
    1 game)'."""
    spreads = [
        (max(r[_key(side, per)]) / min(r[_key(side, per)]), side, r["num_envs"])
        for r in record(stem)["rows"]
        for side in SIDES
    ]
    x, side, n = max(spreads)
    name = {"raw": "the raw loop", "jit": "the jitted side"}[side]
    return f"{num(x, digits)}x ({name} at {n} game{'s' if n != 1 else ''})"


@generator
def qbert_bench_verdict(stem: str, per: str = "wall") -> str:
    """'No cost of the jitted path stands out' when at every size the two sides' ranges of repeats overlap;
    else the sizes (games) where one side is faster in every repeat."""
    apart = []
    for r in record(stem)["rows"]:
        raw, jit = r[_key("raw", per)], r[_key("jit", per)]
        if min(jit) > max(raw) or max(jit) < min(raw):
            apart.append(f"{r['num_envs']} ({'jitted' if min(jit) > max(raw) else 'raw'} faster in every repeat)")
    if not apart:
        return "No cost of the jitted path stands out"
    return "The two sides' repeats separate at " + ", ".join(apart)


@generator
def qbert_bench_scaling(stem: str, side: str, per: str = "wall", digits: int = 1) -> str:
    """A side's median rate at the record's largest size over its median at the smallest ('3.1x')."""
    sizes = _sizes(stem)
    lo, hi = _row(stem, min(sizes)), _row(stem, max(sizes))
    return f"{num(med(hi[_key(side, per)]) / med(lo[_key(side, per)]), digits)}x"


@generator
def qbert_bench_us(stem: str, num_envs: int, side: str, per: str = "cpu", digits: int = 0) -> str:
    """Microseconds (of wall or CPU time) per env-step at `num_envs`, from the side's median rate."""
    return num(1e6 / med(_row(stem, num_envs)[_key(side, per)]), digits)


@generator
def qbert_bench_cores(stem: str, num_envs: int, side: str, digits: int = 1) -> str:
    """CPU seconds the process used per wall second at `num_envs`: the side's median wall rate over its median
    CPU rate ('0.9')."""
    r = _row(stem, num_envs)
    return num(med(r[_key(side, "wall")]) / med(r[_key(side, "cpu")]), digits)


@generator
def qbert_bench_sizes(stem: str) -> str:
    """The record's num_envs, in order ('1, 4 and 16')."""
    return _join([str(n) for n in _sizes(stem)])


def _join(items: list[str]) -> str:
    return items[0] if len(items) == 1 else f"{', '.join(items[:-1])} and {items[-1]}" if items else "none"


@generator
def qbert_bench_faster(stem: str, side: str = "jit", per: str = "cpu") -> str:
    """The sizes at which `side`'s median rate is above the other side's, per 'wall' or 'cpu' second
    ('1 and 16'; 'none')."""
    other = {"raw": "jit", "jit": "raw"}[side]
    rows = record(stem)["rows"]
    return _join([str(r["num_envs"]) for r in rows if med(r[_key(side, per)]) > med(r[_key(other, per)])])


@generator
def qbert_bench_size(stem: str, which: str = "max") -> str:
    """The record's largest ('max') or smallest ('min') num_envs."""
    return str({"max": max, "min": min}[which](_sizes(stem)))


@generator
def qbert_bench_ale(stem: str) -> str:
    """The ale-py version the record ran with."""
    return record(stem)["extra"]["ale_py"]


# ---- blocks -----------------------------------------------------------------------------------------------


@generator
def qbert_bench_table(stem: str) -> str:
    """The table benchmarks/qbert_throughput.py prints, from the record's raw repeats: medians per wall and per
    CPU second, the jitted over the raw median, and the min-max of the wall repeats."""
    lines = [
        "| num_envs | raw AtariVectorEnv, Python loop | min - max | jitted Qbert, lax.scan | min - max "
        "| jitted / raw | raw, per CPU s | jitted, per CPU s | jitted / raw (CPU) |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in record(stem)["rows"]:
        rw, jw = r["raw_wall"], r["jit_wall"]
        lines.append(
            f"| {r['num_envs']} | {med(rw):,.0f} | {min(rw):,.0f} - {max(rw):,.0f} | {med(jw):,.0f} "
            f"| {min(jw):,.0f} - {max(jw):,.0f} | {num(_ratio(r, 'wall'), 2)} | {med(r['raw_cpu']):,.0f} "
            f"| {med(r['jit_cpu']):,.0f} | {num(_ratio(r, 'cpu'), 2)} |"
        )
    return "\n".join(lines)
