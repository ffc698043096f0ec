"""docs/benchmarks.md's training-throughput numbers, from the records of benchmarks/train_throughput.py and
benchmarks/train_breakdown.py under docs/benchmarks/ (benchmarks/record.py), and the paper's grids from the code.

Every generator reading a record takes its file stem first (`docs/benchmarks/<stem>.json`). A train_throughput
record's rows: env, method ('fused_scan' or 'python_loop'), devices (host devices of the worker), runs, device,
steps_per_call, rates (env-steps/s of each timed call, summed over the runs), first_call_s. A train_breakdown
record's rows: variant ('full', 'no_learning', 'no_arbitrator'), label, agent, learning_starts, runs,
steps_per_call, rates, first_call_s. The authors' code's rate is `AUTHORS_TF1_STEPS_PER_S` of
benchmarks/train_throughput.py (a fact the project was given, with its provenance there), never typed.
"""

from __future__ import annotations

import ast
import functools
import importlib
import os
import statistics
from typing import Any

from experiments.published.core import ROOT, generator
from experiments.published.sections.benchmark_records import envs_of, median, peak, record, row
from experiments.published.sections.common import num

LOOP, FUSED = "python_loop", "fused_scan"
ENV_NAMES = {"bunny_world": "Bunny World", "racetrack": "Racetrack"}


# ---- reading a train_throughput record --------------------------------------------------------------------


@functools.cache
def authors_rates() -> dict[str, float]:
    """`AUTHORS_TF1_STEPS_PER_S` of benchmarks/train_throughput.py, read from its source (a literal; importing
    the script would take a record's start, git calls included, on every check)."""
    path = os.path.join(ROOT, "benchmarks", "train_throughput.py")
    with open(path) as f:
        tree = ast.parse(f.read(), path)
    for node in tree.body:
        if isinstance(node, ast.Assign) and [getattr(t, "id", None) for t in node.targets] == [
            "AUTHORS_TF1_STEPS_PER_S"
        ]:
            return {k: float(v) for k, v in ast.literal_eval(node.value).items()}
    raise ValueError(f"{path} has no literal AUTHORS_TF1_STEPS_PER_S")


def train_row(rec: dict[str, Any], env: str, runs: int | None = None, devices: int = 1) -> dict[str, Any]:
    """The fused-scan row of `env` with `runs` runs on `devices` host devices; runs None: its Python loop."""
    for r in rec["rows"]:
        if r["env"] != env:
            continue
        if runs is None and r["method"] == LOOP:
            return r
        if runs is not None and r["method"] == FUSED and r["runs"] == runs and r["devices"] == devices:
            return r
    have = sorted((r["runs"], r["devices"]) for r in rec["rows"] if r["env"] == env and r["method"] == FUSED)
    raise ValueError(f"record {rec['name']!r} has no {env!r} row of {runs} runs on {devices} devices (has {have})")


def _rows_of(rec: dict[str, Any], env: str) -> list[dict[str, Any]]:
    """`env`'s rows in the record's order, as the script prints them (one device's rows and the loop, then more
    devices')."""
    return [r for r in rec["rows"] if r["env"] == env]


def _how(r: dict[str, Any]) -> str:
    return (
        "Python loop, jitted train_step per env step"
        if r["method"] == LOOP
        else f"fused scan, {r['devices']} device(s)"
    )


def _device(text: str) -> str:
    """A row's device, 'CPU cpu' (platform and kind) as 'CPU', 'GPU NVIDIA H100' as is."""
    platform, _, kind = text.partition(" ")
    return platform if kind.lower() == platform.lower() else text


def whole_rate(x: float) -> str:
    """A rate as train_throughput.py prints it: whole env-steps/s with a thousands separator ('1,612'), where
    benchmark_records.rate_text writes env_throughput's '60.7k'."""
    return f"{x:,.0f}"


def _authors(env: str) -> float:
    rates = authors_rates()
    if env not in rates:
        raise ValueError(f"no authors' rate for {env!r} (benchmarks/train_throughput.AUTHORS_TF1_STEPS_PER_S)")
    return rates[env]


# ---- a train_throughput record: inline ---------------------------------------------------------------------


@generator
def bench_train_machine(stem: str) -> str:
    """One phrase: CPU model, cores, flags, jax, the workers' device kinds, date and UTC times, load before and
    after, commit, what ran beside (benchmark_records.bench_machine names the parent process's devices instead)."""
    rec = record(stem)
    m, git = rec["machine"], rec["git"]
    flags = ", ".join(m["cpu_flags"]) or "no avx2"
    tree = "commit unknown"
    if git and git.get("commit"):
        tree = f"commit `{git['commit'][:7]}`" + (" with uncommitted changes" if git["dirty"] else "")
    kinds = sorted({_device(r["device"]) for r in rec["rows"]})
    hm = lambda utc: utc[11:16]  # noqa: E731
    return (
        f"{m['cpu_model']} ({m['cpu_count']} cores; {flags}), jax {m['jax']}, the workers on {', '.join(kinds)}; "
        f"{rec['started_utc'][:10]} {hm(rec['started_utc'])}-{hm(rec['ended_utc'])} UTC, "
        f"1-minute load average {num(rec['load_before'][0], 1)} before and {num(rec['load_after'][0], 1)} after; "
        f"{tree}; beside it: {rec['beside']}"
    )


@generator
def bench_train_rate(stem: str, env: str, runs: int | None = 25, devices: int = 1, how: str = "median") -> str:
    """A row's rate, summed over its runs ('median', 'min' or 'max' of the timed calls); runs None: the loop."""
    r = train_row(record(stem), env, runs, devices)
    pick = {"median": statistics.median, "min": min, "max": max}
    if how not in pick:
        raise ValueError(f"bench_train_rate how {how!r}: one of {sorted(pick)}")
    return whole_rate(pick[how](r["rates"]))


@generator
def bench_train_per_run(stem: str, env: str, runs: int = 25, devices: int = 1) -> str:
    """A fused row's median rate per run (summed rate over its runs)."""
    r = train_row(record(stem), env, runs, devices)
    return whole_rate(median(r) / r["runs"])


@generator
def bench_train_ratio(
    stem: str,
    env: str,
    runs: int | None = 25,
    devices: int = 1,
    over: str = "loop",
    over_runs: int | None = 25,
    over_devices: int = 1,
    digits: int = 1,
) -> str:
    """A row's median rate over: 'loop' (the same env's Python loop, same record), 'authors' (the authors' TF1
    code on the env, `AUTHORS_TF1_STEPS_PER_S`) or 'row' (the fused row of `over_runs` on `over_devices`)."""
    rec = record(stem)
    a = median(train_row(rec, env, runs, devices))
    if over == "loop":
        b = median(train_row(rec, env, None))
    elif over == "authors":
        b = _authors(env)
    elif over == "row":
        b = median(train_row(rec, env, over_runs, over_devices))
    else:
        raise ValueError(f"bench_train_ratio over {over!r}: one of loop, authors, row")
    return f"{num(a / b, digits)}x"


@generator
def bench_train_env_ratio(stem: str, env: str, other: str, runs: int | None = 25, devices: int = 1) -> str:
    """`env`'s median rate over `other`'s, both the row of `runs` on `devices` (None: their loops)."""
    rec = record(stem)
    return f"{num(median(train_row(rec, env, runs, devices)) / median(train_row(rec, other, runs, devices)), 1)}x"


@generator
def bench_train_first_call(stem: str, how: str = "range") -> str:
    """The fused rows' first calls (compile + one call), seconds: 'range' ('21-57'), 'min' or 'max'."""
    first = [r["first_call_s"] for r in record(stem)["rows"] if r["method"] == FUSED]
    if how == "range":
        return f"{min(first):.0f}-{max(first):.0f}"
    if how in ("min", "max"):
        return f"{(min if how == 'min' else max)(first):.0f}"
    raise ValueError(f"bench_train_first_call how {how!r}: one of range, min, max")


@generator
def bench_train_fact(stem: str, key: str, env: str | None = None) -> str:
    """What the record says ran: 'num_modules' or 'num_settings' of an env, or a config field of the trainer
    ('batch_size', 'learning_starts', 'arbitrator', 'agent'); env None: the same for every env, else an error."""
    facts = record(stem)["extra"]["envs"]
    values = set()
    for name, f in facts.items():
        if env is None or name == env:
            values.add(f[key] if key in f else f["config"][key])
    if len(values) != 1:
        raise ValueError(f"record {stem!r}: {key!r} is {sorted(map(str, values))} over its envs: name one")
    (value,) = values
    return f"{value:,}" if isinstance(value, int) else str(value)


@generator
def bench_train_authors(env: str) -> str:
    """The authors' TF1 code's env-steps/s on `env` (benchmarks/train_throughput.AUTHORS_TF1_STEPS_PER_S)."""
    return f"{_authors(env):.0f}"


# ---- a train_throughput record: the table ------------------------------------------------------------------


@generator
def bench_train_table(stem: str) -> str:
    """The table benchmarks/train_throughput.py prints, from the record's raw rows: median and min-max of the
    timed calls (summed over the runs), the median over the same env's loop median, the first call."""
    rec = record(stem)
    lines = [
        "| env | how | runs | env-steps/s (median, summed over runs) | min - max | vs. Python loop | first call (s) |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    for env in envs_of(rec):
        base = median(train_row(rec, env, None))
        for r in _rows_of(rec, env):
            first = "" if r["first_call_s"] is None else f"{r['first_call_s']:.1f}"
            lines.append(
                f"| {env} | {_how(r)} | {r['runs']} | {whole_rate(median(r))} | "
                f"{whole_rate(min(r['rates']))} - {whole_rate(max(r['rates']))} | {median(r) / base:.1f}x | {first} |"
            )
    return "\n".join(lines)


# ---- a train_breakdown record ------------------------------------------------------------------------------


def _variant(rec: dict[str, Any], variant: str) -> dict[str, Any]:
    for r in rec["rows"]:
        if r["variant"] == variant:
            return r
    raise ValueError(f"record {rec['name']!r} has no variant {variant!r} (has {[r['variant'] for r in rec['rows']]})")


def _us(r: dict[str, Any]) -> float:
    """Microseconds per grid step (one env step of every run of the grid), from the median rate."""
    return 1e6 * r["runs"] / median(r)


def _parts(stem: str) -> dict[str, float]:
    """Microseconds per grid step of each part: 'step' (all), 'learning' (full minus no learning), 'modules'
    (GM-Q's updates: no_arbitrator minus no_learning), 'arbitrator' (full minus no_arbitrator), 'rest' (acting,
    the env and the replay writes: no_learning). The differences assume the parts add up."""
    rec = record(stem)
    full, none, gmq = (_us(_variant(rec, v)) for v in ("full", "no_learning", "no_arbitrator"))
    return {"step": full, "learning": full - none, "modules": gmq - none, "arbitrator": full - gmq, "rest": none}


@generator
def bench_breakdown_table(stem: str) -> str:
    """The table benchmarks/train_breakdown.py prints, from the record's raw rows (median of the timed calls)."""
    rec = record(stem)
    runs = sorted({r["runs"] for r in rec["rows"]})
    lines = [
        f"| variant ({', '.join(map(str, runs))} runs, 1 device) | env-steps/s | us per grid step |",
        "|---|---:|---:|",
    ]
    for r in rec["rows"]:
        lines.append(f"| {r['label']} | {whole_rate(median(r))} | {_us(r):,.0f} |")
    return "\n".join(lines)


@generator
def bench_breakdown_rate(stem: str, variant: str = "full") -> str:
    """A variant's median rate, summed over the grid's runs."""
    return whole_rate(median(_variant(record(stem), variant)))


def _part_us(stem: str, part: str) -> float:
    """One part's microseconds per grid step (`_parts`), naming the parts there are if it is not one."""
    parts = _parts(stem)
    if part not in parts:
        raise ValueError(f"breakdown part {part!r}: one of {sorted(parts)}")
    return parts[part]


@generator
def bench_breakdown_share(stem: str, part: str) -> str:
    """A part's share of the full step's time, percent ('90%'); parts as in `_parts`."""
    return f"{100 * _part_us(stem, part) / _part_us(stem, 'step'):.0f}%"


@generator
def bench_breakdown_us(stem: str, part: str) -> str:
    """A part's microseconds per grid step; parts as in `_parts`."""
    return f"{_part_us(stem, part):.0f}"


@generator
def bench_breakdown_between(stem: str, variant: str, other: str = "full") -> str:
    """A variant's median rate over another's, same record ('9.9x')."""
    rec = record(stem)
    return f"{num(median(_variant(rec, variant)) / median(_variant(rec, other)), 1)}x"


@generator
def bench_breakdown_setting(stem: str, key: str) -> str:
    """One of the breakdown's settings ('env', 'seeds', 'steps', 'repeats'), or 'runs' of its grid."""
    rec = record(stem)
    if key == "runs":
        (runs,) = {r["runs"] for r in rec["rows"]}
        return f"{runs:,}"
    value = rec["extra"]["settings"][key]
    return f"{value:,}" if isinstance(value, int) else str(value)


# ---- the paper's grids at the recorded rates -------------------------------------------------------------


@functools.cache
def grid_shape(env: str) -> dict[str, int]:
    """The paper's sensitivity grid on `env`, from the code: seeds (the preset's), reward settings (the
    domain's), training episodes per run (its PROTOCOL, the paper's budget), the episode cap (its EnvParams)
    and the agents (the preset's)."""
    import jax

    import envs
    from experiments.presets import PRESETS

    preset = PRESETS["sensitivity"]
    protocol = importlib.import_module(f"envs.{env}").PROTOCOL
    _, params = envs.make(env)
    return {
        "seeds": preset.seeds,
        "settings": int(jax.tree.leaves(envs.reward_settings(env))[0].shape[0]),
        "episodes": protocol.episodes,
        "cap": int(params.max_steps_in_episode),
        "agents": len(preset.agents),
    }


def grid_steps(env: str, agents: int = 1) -> int:
    """Env steps of the grid with every training episode at its cap (`agents` agents; 0: the preset's)."""
    g = grid_shape(env)
    return (agents or g["agents"]) * g["seeds"] * g["settings"] * g["episodes"] * g["cap"]


def _steps_text(n: int) -> str:
    return f"{num(n / 1e6, 0)}M" if n >= 1e6 else f"{n:,}"


def _duration(seconds: float) -> str:
    """'54 min' under two hours, else '10.2 h'."""
    return f"{seconds / 60:.0f} min" if seconds < 7200 else f"{num(seconds / 3600, 1)} h"


@generator
def bench_train_grid(env: str, what: str) -> str:
    """The paper's sensitivity grid on `env` (code): 'seeds', 'settings', 'episodes', 'cap', 'agents', 'runs'
    (seeds x settings), 'steps' (env steps per agent, episodes at their cap, '10M') or 'all_steps' (every agent)."""
    g = grid_shape(env)
    if what in g:
        return f"{g[what]:,}"
    if what == "runs":
        return f"{g['seeds'] * g['settings']:,}"
    if what in ("steps", "all_steps"):
        return _steps_text(grid_steps(env, 1 if what == "steps" else 0))
    raise ValueError(f"bench_train_grid what {what!r}: one of {sorted(g)}, runs, steps, all_steps")


@generator
def bench_train_grid_table(stem: str, envs: tuple[str, ...] = ("racetrack", "bunny_world")) -> str:
    """Per domain: the paper's sensitivity grid per agent and for the preset's agents (env steps with every
    training episode at its cap) and its time at the record's 25-run GRACIAS rates, on one and on the most host
    devices the record has (the other agents counted at GRACIAS's rate)."""
    rec = record(stem)
    devices = max(r["devices"] for r in rec["rows"])
    head = ["grid (training episodes at their cap)", "env steps", "1 device: rate", "time"]
    if devices > 1:
        head += [f"{devices} host devices: rate", "time"]
    lines = ["| " + " | ".join(head) + " |", "|---|" + "---:|" * (len(head) - 1)]
    for env in envs:
        runs = grid_shape(env)["seeds"] * grid_shape(env)["settings"]
        rates = [median(train_row(rec, env, runs, d)) for d in sorted({1, devices})]
        for agents, label in ((1, "GRACIAS"), (0, "the preset's agents, each at GRACIAS's rate")):
            n = grid_steps(env, agents)
            cells = [f"{ENV_NAMES.get(env, env)}, {label}", _steps_text(n)]
            for rate in rates:
                cells += [whole_rate(rate), _duration(n / rate)]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


@generator
def bench_train_runs(stem: str, what: str = "runs") -> str:
    """The record's largest grid: its 'runs', or its 'seeds' (runs over the envs' reward settings, which the
    script's 25-run grid takes all of)."""
    rec = record(stem)
    runs = max(r["runs"] for r in rec["rows"] if r["method"] == FUSED)
    if what == "runs":
        return f"{runs:,}"
    if what == "seeds":
        (settings,) = {f["num_settings"] for f in rec["extra"]["envs"].values()}
        if runs % settings:
            raise ValueError(f"record {stem!r}: {runs} runs are not whole seeds of {settings} settings")
        return f"{runs // settings:,}"
    raise ValueError(f"bench_train_runs what {what!r}: one of runs, seeds")


@generator
def bench_train_env_share(stem: str, env_stem: str, runs: int = 25, devices: int = 2) -> str:
    """'Bunny World 1/17, Racetrack 1/991 of its environment's peak': a fused grid's median rate (training record
    `stem`) against the median rate at the environment's best batch (environment record `env_stem`)."""
    env_rec, parts = record(env_stem), []
    for env in envs_of(record(stem)):
        share = median(row(env_rec, env, peak(env_rec, env))) / median(train_row(record(stem), env, runs, devices))
        parts.append(f"{ENV_NAMES.get(env, env)} 1/{share:,.0f}")
    return ", ".join(parts) + " of its environment's peak rate"
