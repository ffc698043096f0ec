"""docs/benchmarks.md's profile of a training step and the guard's cost, from their benchmark records.

Two kinds of record under docs/benchmarks/ (benchmarks/record.py), read through `benchmark_records.record`:

* train_profile (benchmarks/train_profile.py): one row per XLA op of one traced grid call: op, op_name (the JAX
  source op), part (the named scope it is counted in), own_us (its own time, microseconds), calls (its events);
  extra: the settings (env, runs, steps, ...) and untraced_s (the untraced call's seconds).
* guard_overhead (benchmarks/guard_overhead.py): one row per variant: variant, guard, checkpoint_every, run_s
  (the compiled calls' seconds, every repeat) and loop_s (first call to return: calls, metric copies, saves);
  extra: the settings (epochs, seeds, repeats), runs, train_steps_per_epoch, env_steps_per_call (the env
  steps of one run of a variant, all its calls), devices.

The machine, the command and the wall time are benchmark_records' generic generators (bench_machine,
bench_command, bench_wall_s, bench_setting), which read any record.
"""

from __future__ import annotations

import collections
import statistics
from typing import Any

from experiments.published.core import generator
from experiments.published.sections.benchmark_records import rate_text, record
from experiments.published.sections.common import num

# What each part of benchmarks/train_profile.py's PARTS holds (its named scope in gracias_jax, or "rng").
PART_LABELS = {
    "q_loss": "modules: loss + gradient",
    "q_optimizer": "modules: Adam + target copy",
    "module_update": "modules: the rest of their update",
    "ddpg_actor": "DDPG actor step (through the updated critic)",
    "ddpg_critic": "DDPG critic step",
    "ddpg_targets": "DDPG target forwards",
    "ddpg_optimizer": "DDPG Adam + soft target updates",
    "arbitrator_update": "arbitrator: the rest of its update",
    "rng": "random numbers",
    "replay_sample": "replay sampling",
    "replay_add": "replay write",
    "act": "acting",
    "env_step": "env step",
    "test_episodes": "greedy test episodes",
    "other (scan carry, cond, stats)": "scan carry, cond, stats; the init before the scan",
}
# The parts that are learning updates (the modules' and the arbitrator's), for `prof_share(stem, "learners")`.
LEARNERS = (
    "q_loss",
    "q_optimizer",
    "module_update",
    "ddpg_actor",
    "ddpg_critic",
    "ddpg_targets",
    "ddpg_optimizer",
    "arbitrator_update",
)
GROUPS = {
    "learners": LEARNERS,
    "modules": LEARNERS[:3],
    "ddpg": LEARNERS[3:],
    "optimizers": ("q_optimizer", "ddpg_optimizer"),
    "rest": tuple(p for p in PART_LABELS if p not in LEARNERS),  # env, acting, replay, rng, the scan
}


# ---- train_profile ----------------------------------------------------------------------------------------


def _profile(stem: str) -> dict[str, Any]:
    rec = record(stem)
    if rec["name"] != "train_profile":
        raise ValueError(f"record {stem!r} is a {rec['name']!r} record, not train_profile")
    return rec


def _total_us(rec: dict[str, Any]) -> float:
    return sum(r["own_us"] for r in rec["rows"])


def _parts(rec: dict[str, Any]) -> list[tuple[str, float, int]]:
    """(part, own microseconds, calls) per part, the largest first (ties in row order), as the script prints."""
    us: dict[str, float] = collections.Counter()
    calls: dict[str, int] = collections.Counter()
    for r in rec["rows"]:
        us[r["part"]] += r["own_us"]
        calls[r["part"]] += r["calls"]
    return [(p, t, calls[p]) for p, t in sorted(us.items(), key=lambda kv: -kv[1])]


def _members(part: str) -> tuple[str, ...]:
    return GROUPS.get(part, (part,))


def _part_us(rec: dict[str, Any], part: str) -> float:
    members = _members(part)
    known = {r["part"] for r in rec["rows"]} | set(PART_LABELS)
    if not set(members) <= known:
        raise ValueError(f"no part {part!r} (parts: {sorted(known)}; groups: {sorted(GROUPS)})")
    return sum(r["own_us"] for r in rec["rows"] if r["part"] in members)


def _steps(rec: dict[str, Any]) -> int:
    return rec["extra"]["settings"]["steps"]


def _pct(x: float) -> str:
    return f"{num(100 * x, 1)}%"


@generator
def prof_share(stem: str, part: str) -> str:
    """A part's (or a group's: learners, modules, ddpg, optimizers, rest) own time as a share of all the ops' own
    time ('21.3%')."""
    rec = _profile(stem)
    return _pct(_part_us(rec, part) / _total_us(rec))


@generator
def prof_ops(stem: str, part: str | None = None) -> str:
    """Ops run per env step (the part's, a group's, or None: all of them), from the traced call's events."""
    rec = _profile(stem)
    members = None if part is None else _members(part)
    calls = sum(r["calls"] for r in rec["rows"] if members is None or r["part"] in members)
    return f"{calls / _steps(rec):,.0f}"


@generator
def prof_rate(stem: str) -> str:
    """The untraced call's env-steps/s, summed over the runs ('2.9k')."""
    rec = _profile(stem)
    s = rec["extra"]["settings"]
    return rate_text(s["runs"] * s["steps"] / statistics.median(rec["extra"]["untraced_s"]))


@generator
def prof_seconds(stem: str, what: str = "untraced") -> str:
    """'untraced': the untraced call's seconds; 'traced': the seconds of the traced call's ops (own times summed)."""
    rec = _profile(stem)
    if what == "untraced":
        return num(statistics.median(rec["extra"]["untraced_s"]), 2)
    if what == "traced":
        return num(_total_us(rec) / 1e6, 2)
    raise ValueError(f"prof_seconds what {what!r}: untraced or traced")


@generator
def prof_op_us(stem: str) -> str:
    """Microseconds per op run on average: the ops' own time over their runs."""
    rec = _profile(stem)
    return num(_total_us(rec) / sum(r["calls"] for r in rec["rows"]), 1)


def _top(rec: dict[str, Any], n: int) -> list[dict[str, Any]]:
    return sorted(rec["rows"], key=lambda r: -r["own_us"])[:n]


def _is_dot(r: dict[str, Any]) -> bool:
    """A matmul: an XLA `dot` op, or an op (a fusion) whose JAX op_name ends in dot_general."""
    return r["op"].startswith("dot") or r["op_name"].split(";")[0].rsplit("/", 1)[-1] == "dot_general"


@generator
def prof_dots(stem: str, what: str = "share") -> str:
    """The matmuls (`_is_dot`): their 'share' of the ops' own time ('59.5%') or their 'count' of distinct ops."""
    rec = _profile(stem)
    dots = [r for r in rec["rows"] if _is_dot(r)]
    if what == "share":
        return _pct(sum(r["own_us"] for r in dots) / _total_us(rec))
    if what == "count":
        return str(len(dots))
    raise ValueError(f"prof_dots what {what!r}: share or count")


@generator
def prof_learning_steps(stem: str) -> str:
    """The env steps of the call on which the learners ran: the commonest run count of the learners' ops."""
    rec = _profile(stem)
    return f"{statistics.mode(r['calls'] for r in rec['rows'] if r['part'] in LEARNERS):,}"


@generator
def prof_top(stem: str, n: int, what: str = "dots") -> str:
    """Of the `n` ops with the most own time: 'dots' (how many are matmuls), 'backward' (how many are in a
    gradient, `transpose(jvp(...))`), 'in_learners' (how many are in a learner's part), 'share' (their own time
    together), 'min' / 'max' (the smallest / largest one's share)."""
    rec = _profile(stem)
    top, total = _top(rec, n), _total_us(rec)
    if what == "dots":
        return str(sum(_is_dot(r) for r in top))
    if what == "backward":
        return str(sum("transpose(jvp(" in r["op_name"] for r in top))
    if what == "in_learners":
        return str(sum(r["part"] in LEARNERS for r in top))
    if what == "share":
        return _pct(sum(r["own_us"] for r in top) / total)
    if what in ("min", "max"):
        pick = min if what == "min" else max
        return _pct(pick(r["own_us"] for r in top) / total)
    raise ValueError(f"prof_top what {what!r}: dots, backward, in_learners, share, min or max")


@generator
def prof_parts_table(stem: str) -> str:
    """The script's per-part table from the record's rows: each part's share of the ops' own time and its ops
    run per env step, the largest first, and a row of all."""
    rec = _profile(stem)
    total, steps = _total_us(rec), _steps(rec)
    lines = ["| part of the step | own time (% of ops) | ops run per step |", "|---|---:|---:|"]
    for part, us, calls in _parts(rec):
        name = PART_LABELS.get(part, part)
        scope = "" if part.startswith("other") else f" (`{part}`)"
        lines.append(f"| {name}{scope} | {_pct(us / total)} | {calls / steps:,.0f} |")
    lines.append(f"| **all** | | **{sum(r['calls'] for r in rec['rows']) / steps:,.0f}** |")
    return "\n".join(lines)


@generator
def prof_top_table(stem: str, n: int = 10, width: int = 90) -> str:
    """The `n` ops with the most own time: share, the part they are counted in, and their JAX op_name from its
    first named scope on (the scan's and the cond's path before it dropped; its last `width` characters)."""
    rec = _profile(stem)
    total = _total_us(rec)
    lines = [
        "| rank | XLA op | own time (% of ops) | part | JAX op_name, from its first named scope |",
        "|---:|---|---:|---|---|",
    ]
    for rank, r in enumerate(_top(rec, n), 1):
        path = r["op_name"].split(";")[0].split("/")[1:]  # the first is the jitted function
        first = next((i for i, seg in enumerate(path) if seg in PART_LABELS), 0)
        name = "/".join(path[first:])
        name = name if len(name) <= width else "..." + name[-width:]
        part = r["part"] if r["part"] in PART_LABELS and not r["part"].startswith("other") else "other"
        lines.append(f"| {rank} | `{r['op']}` | {_pct(r['own_us'] / total)} | {part} | `{name}` |")
    return "\n".join(lines)


# ---- guard_overhead ---------------------------------------------------------------------------------------

GUARD_LABELS = {
    "unguarded": "unguarded, every epoch in one call",
    "guarded": "guarded (as the sweep runs it)",
    "guarded, chunks of 1 + checkpoint": "guarded, one call per epoch + an orbax checkpoint after each",
}
TIMES = {"run_s": "the compiled calls alone", "loop_s": "first call to return (saves included)"}


def _guard(stem: str) -> dict[str, Any]:
    rec = record(stem)
    if rec["name"] != "guard_overhead":
        raise ValueError(f"record {stem!r} is a {rec['name']!r} record, not guard_overhead")
    return rec


def _variant(rec: dict[str, Any], variant: str) -> dict[str, Any]:
    for r in rec["rows"]:
        if r["variant"] == variant:
            return r
    raise ValueError(f"no variant {variant!r} (variants: {[r['variant'] for r in rec['rows']]})")


def _times(rec: dict[str, Any], variant: str, time: str) -> list[float]:
    if time not in TIMES:
        raise ValueError(f"time {time!r}: one of {sorted(TIMES)}")
    return _variant(rec, variant)[time]


def _beyond_calls(r: dict[str, Any]) -> list[float]:
    """Per repeat, what a variant's loop took beyond its compiled calls (loop_s - run_s: saves and metric copies)."""
    return [loop - run for loop, run in zip(r["loop_s"], r["run_s"], strict=True)]


def _spread(rec: dict[str, Any], time: str) -> float:
    """The largest spread of one variant's repeats, (max - min) / median, over the variants."""
    return max((max(t) - min(t)) / statistics.median(t) for t in (r[time] for r in rec["rows"]))


def _guard_ratio(rec: dict[str, Any], variant: str, time: str) -> float:
    return statistics.median(_times(rec, variant, time)) / statistics.median(_times(rec, "unguarded", time))


@generator
def guard_ratio(stem: str, variant: str, time: str = "run_s", digits: int = 3, how: str = "ratio") -> str:
    """A variant's median time over the unguarded median of the same kind of time: 'ratio' ('1.011') or
    'percent' (how much longer, '+1.1%'; a negative one is shorter)."""
    x = _guard_ratio(_guard(stem), variant, time)
    if how == "ratio":
        return num(x, digits)
    if how == "percent":
        return f"{'+' if x >= 1 else '-'}{num(abs(100 * (x - 1)), 1)}%"
    raise ValueError(f"guard_ratio how {how!r}: ratio or percent")


def _steps_timed(rec: dict[str, Any]) -> int:
    """Env steps of one run of a variant (every run's every epoch)."""
    x = rec["extra"]
    return x["runs"] * x["settings"]["epochs"] * x["train_steps_per_epoch"]


@generator
def guard_repeats(stem: str, variant: str, time: str = "run_s", what: str = "ratios") -> str:
    """Repeat by repeat (the variants ran in turn within each): 'ratios', each repeat's time over the unguarded
    time of the same repeat ('0.998, 0.764 and 0.799'), or 'faster', in how many repeats it took less time."""
    rec = _guard(stem)
    pairs = list(zip(_times(rec, variant, time), _times(rec, "unguarded", time), strict=True))
    if what == "ratios":
        texts = [num(a / b, 3) for a, b in pairs]
        return texts[0] if len(texts) == 1 else ", ".join(texts[:-1]) + " and " + texts[-1]
    if what == "faster":
        return str(sum(a < b for a, b in pairs))
    raise ValueError(f"guard_repeats what {what!r}: ratios or faster")


@generator
def guard_saves(stem: str, variant: str = "guarded, chunks of 1 + checkpoint", what: str = "total") -> str:
    """What the loop took beyond its compiled calls (loop_s - run_s: the checkpoint saves and the metric copies),
    median over the repeats: 'total' seconds, 'each' (seconds per call of the variant: per save where it
    saves) or 'share' (of the loop's time)."""
    rec = _guard(stem)
    r = _variant(rec, variant)
    extra = _beyond_calls(r)
    if what == "total":
        return num(statistics.median(extra), 2)
    if what == "each":
        epochs = rec["extra"]["settings"]["epochs"]
        calls = -(-epochs // (r["checkpoint_every"] or epochs))
        return num(statistics.median(extra) / calls, 2)
    if what == "share":
        return _pct(statistics.median([e / loop for e, loop in zip(extra, r["loop_s"], strict=True)]))
    raise ValueError(f"guard_saves what {what!r}: total, each or share")


@generator
def guard_seconds(stem: str, variant: str, time: str = "run_s", how: str = "median") -> str:
    """A variant's seconds: the 'median', 'min' or 'max' of its repeats."""
    pick = {"median": statistics.median, "min": min, "max": max}
    return num(pick[how](_times(_guard(stem), variant, time)), 2)


@generator
def guard_spread(stem: str, time: str = "run_s") -> str:
    """The largest spread of one variant's repeats, (max - min) / median, over the variants ('12%')."""
    return f"{num(100 * _spread(_guard(stem), time), 0)}%"


@generator
def guard_extra(stem: str, key: str) -> str:
    """One of the record's facts beside the settings: runs, train_steps_per_epoch, devices (env_steps_per_call:
    the env steps of one run of a variant, all its calls)."""
    value = _guard(stem)["extra"][key]
    return f"{value:,}" if isinstance(value, int) else str(value)


@generator
def guard_table(stem: str) -> str:
    """Per variant, for each of the two times: the median of the repeats, env-steps/s at it, its ratio to the
    unguarded median, and the repeats' min - max."""
    rec = _guard(stem)
    steps = _steps_timed(rec)
    head = "| variant | time | median (s) | min - max (s) | env-steps/s | vs. unguarded |"
    lines = [head, "|---|---|---:|---:|---:|---:|"]
    for time, label in TIMES.items():
        for r in rec["rows"]:
            t = r[time]
            med = statistics.median(t)
            lines.append(
                f"| {GUARD_LABELS.get(r['variant'], r['variant'])} | {label} | {num(med, 2)} | "
                f"{num(min(t), 2)} - {num(max(t), 2)} | {steps / med:,.0f} | "
                f"{num(_guard_ratio(rec, r['variant'], time), 3)} |"
            )
    return "\n".join(lines)


@generator
def guard_verdict(stem: str, variant: str = "guarded", time: str = "run_s") -> str:
    """Whether the record resolves a variant's cost against the unguarded calls, and the numbers that decide it.

    Resolved only when every repeat's ratio (variant over unguarded, same repeat) lies on one side of one and the
    median ratio is further from one than the largest spread of any variant's repeats ((max - min) / median):
    'resolves no cost of the guard: ...' otherwise."""
    rec = _guard(stem)
    x = _guard_ratio(rec, variant, time)
    pairs = list(zip(_times(rec, variant, time), _times(rec, "unguarded", time), strict=True))
    ratios = [a / b for a, b in pairs]
    spread = _spread(rec, time)
    one_side = all(r > 1 for r in ratios) or all(r < 1 for r in ratios)
    what = "the guard" if variant == "guarded" else f"the variant '{GUARD_LABELS.get(variant, variant)}'"
    facts = (
        f"its calls took {num(x, 3)} of the unguarded ones' time at the median, repeat by repeat "
        f"{guard_repeats(stem, variant, time)} (less time in {sum(a < b for a, b in pairs)} of the {len(pairs)} "
        f"repeats), and the repeats of one variant spread by up to {guard_spread(stem, time)} of its median"
    )
    if one_side and abs(x - 1) > spread:
        direction = "longer" if x > 1 else "shorter"
        return f"This run resolves {what}'s calls as {direction} than the unguarded ones: {facts}"
    return f"This run resolves no cost of {what}: {facts}, so a difference of that size is within its noise"


@generator
def guard_saves_show(stem: str, variant: str = "guarded, chunks of 1 + checkpoint") -> str:
    """'The checkpoint saves show' when every repeat of `variant` spent more time beyond its calls (loop_s - run_s)
    than any repeat of the unguarded loop did; 'The checkpoint saves do not stand out from the noise' otherwise."""
    rec = _guard(stem)
    shows = min(_beyond_calls(_variant(rec, variant))) > max(_beyond_calls(_variant(rec, "unguarded")))
    return "The checkpoint saves show" if shows else "The checkpoint saves do not stand out from the noise"
