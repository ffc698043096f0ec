"""docs/benchmarks.md's host-call, Deep Sea Treasure port, arbitrator-grid and Qbert RAM numbers, from their
benchmark records (docs/benchmarks/<stem>.json, written by benchmarks/record.py).

Every generator takes the record's file stem first and computes what it states from the record's raw rows
(every repeat's rate), never from a typed number. The rows, by script:

- mo_host_call: id, method ('adapter' or 'python_loop'), games, steps_per_call, rates;
- dst_port: domain, method ('host_adapter' or 'jax_port'), steps_per_call, first_call_s, rates;
- arbitrator_throughput: env, arbitrator, runs, steps_per_run, first_call_s, rates;
- qbert_ram_throughput: agent, games, steps_per_call, ale_rates, train_rates.

The machine, command, wall time and settings of any record: benchmark_records' bench_machine, bench_command,
bench_wall_s and bench_setting.
"""

from __future__ import annotations

import statistics
from collections.abc import Sequence
from typing import Any

from experiments.published.core import generator
from experiments.published.sections.benchmark_records import rate_text, record
from experiments.published.sections.common import num

AGENT_NAMES = {"gracias": "GRACIAS", "gmq": "GM-Q", "arbiq": "Arbi-Q", "ddqn": "DDQN"}  # as the docs name them

med = statistics.median


def _pick(rows: Sequence[dict[str, Any]], what: str, **match: Any) -> dict[str, Any]:
    for r in rows:
        if all(r[k] == v for k, v in match.items()):
            return r
    raise ValueError(f"no {what} row with {match}")


# ---- mo_host_call -----------------------------------------------------------------------------------------


def _mo(stem: str, env_id: str, games: int, method: str) -> dict[str, Any]:
    return _pick(record(stem)["rows"], "mo_host_call", id=env_id, games=games, method=method)


def _mo_keys(stem: str) -> list[tuple[str, int]]:
    return list(dict.fromkeys((r["id"], r["games"]) for r in record(stem)["rows"]))


def _mo_ms(stem: str, env_id: str, games: int, what: str) -> float:
    """Milliseconds per vector step (E games): 'adapter', 'loop', or 'overhead' (adapter minus loop)."""
    adapter = games / med(_mo(stem, env_id, games, "adapter")["rates"]) * 1e3
    loop = games / med(_mo(stem, env_id, games, "python_loop")["rates"]) * 1e3
    return {"adapter": adapter, "loop": loop, "overhead": adapter - loop}[what]


def _mo_ratio(stem: str, env_id: str, games: int) -> float:
    return med(_mo(stem, env_id, games, "adapter")["rates"]) / med(_mo(stem, env_id, games, "python_loop")["rates"])


@generator
def mo_table(stem: str) -> str:
    """The table benchmarks/mo_host_call.py prints: per id and E the adapter's and the Python loop's median
    env-steps/s (min-max), their ratio, and the adapter's time per vector step beyond the loop's."""
    lines = [
        "| id | E | adapter (env-steps/s) | Python loop | adapter / loop "
        "| host call beyond the loop (ms per vector step) |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for env_id, games in _mo_keys(stem):
        cells = []
        for method in ("adapter", "python_loop"):
            x = _mo(stem, env_id, games, method)["rates"]
            cells.append(f"{rate_text(med(x))} ({rate_text(min(x))}-{rate_text(max(x))})")
        lines.append(
            f"| {env_id} | {games} | {cells[0]} | {cells[1]} | {num(_mo_ratio(stem, env_id, games), 2)} | "
            f"{num(_mo_ms(stem, env_id, games, 'overhead'), 2)} |"
        )
    return "\n".join(lines)


@generator
def mo_ratio(stem: str, env_id: str, games: int) -> str:
    """The adapter's median rate over the Python loop's, same id and E ('0.29')."""
    return num(_mo_ratio(stem, env_id, games), 2)


@generator
def mo_ms(stem: str, env_id: str, games: int, what: str = "overhead", digits: int = 2) -> str:
    """Milliseconds per vector step at (id, E): 'adapter', 'loop' or 'overhead' (adapter minus loop)."""
    return num(_mo_ms(stem, env_id, games, what), digits)


@generator
def mo_ms_range(stem: str, what: str = "overhead", games: Sequence[int] | None = None, digits: int = 2) -> str:
    """min-max over the record's (id, E) (only E in `games` if given) of mo_ms's quantity ('0.70-0.90')."""
    xs = [_mo_ms(stem, i, g, what) for i, g in _mo_keys(stem) if games is None or g in games]
    return f"{num(min(xs), digits)}-{num(max(xs), digits)}"


@generator
def mo_game_us_range(stem: str, digits: int = 0) -> str:
    """min-max over the record's (id, E) of the Python loop's microseconds per game step ('20-100')."""
    xs = [1e6 / med(_mo(stem, i, g, "python_loop")["rates"]) for i, g in _mo_keys(stem)]
    return f"{num(min(xs), digits)}-{num(max(xs), digits)}"


# ---- dst_port ---------------------------------------------------------------------------------------------


def _dst(stem: str, method: str) -> dict[str, Any]:
    return _pick(record(stem)["rows"], "dst_port", method=method)


@generator
def dst_rate(stem: str, method: str) -> str:
    """'host_adapter' or 'jax_port': the median env-steps/s of GRACIAS training ('2.60k', as the script prints)."""
    return f"{num(med(_dst(stem, method)['rates']) / 1e3, 2)}k"


@generator
def dst_range(stem: str, method: str) -> str:
    """min - max env-steps/s of the repeats ('2.55k-2.70k')."""
    x = _dst(stem, method)["rates"]
    return f"{num(min(x) / 1e3, 2)}k-{num(max(x) / 1e3, 2)}k"


@generator
def dst_ratio(stem: str, digits: int = 1) -> str:
    """The port's median rate over the adapter's ('2.1x')."""
    return f"{num(med(_dst(stem, 'jax_port')['rates']) / med(_dst(stem, 'host_adapter')['rates']), digits)}x"


@generator
def dst_first_s(stem: str, method: str) -> str:
    """Seconds of the first call (compile and the first steps)."""
    return num(_dst(stem, method)["first_call_s"], 1)


# ---- arbitrator_throughput --------------------------------------------------------------------------------


def _arbs(stem: str) -> list[str]:
    return list(dict.fromkeys(r["arbitrator"] for r in record(stem)["rows"]))


def _arb(stem: str, env: str, arbitrator: str) -> dict[str, Any]:
    return _pick(record(stem)["rows"], "arbitrator_throughput", env=env, arbitrator=arbitrator)


def _arb_ratio(stem: str, env: str, arbitrator: str) -> float:
    base = _arbs(stem)[0]
    return med(_arb(stem, env, arbitrator)["rates"]) / med(_arb(stem, env, base)["rates"])


@generator
def arb_table(stem: str) -> str:
    """The table benchmarks/arbitrator_throughput.py prints, from the record's raw rates: per env and
    arbitrator the median and min-max env-steps/s of the grid (all runs summed), the ratio to the first
    arbitrator's median, and the first call's seconds."""
    rec = record(stem)
    base = _arbs(stem)[0]
    runs = rec["rows"][0]["runs"]
    lines = [
        f"| env | arbitrator | env-steps/s (median, {runs} runs) | min - max | vs. {base} | first call (s) |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for r in rec["rows"]:
        x = r["rates"]
        lines.append(
            f"| {r['env']} | {r['arbitrator']} | {med(x):,.0f} | {min(x):,.0f} - {max(x):,.0f} | "
            f"{num(_arb_ratio(stem, r['env'], r['arbitrator']), 2)}x | {num(r['first_call_s'], 1)} |"
        )
    return "\n".join(lines)


@generator
def arb_ratio(stem: str, env: str, arbitrator: str, how: str = "rate", digits: int = 2) -> str:
    """`arbitrator`'s median rate over the first arbitrator's ('rate', '0.70x'), or its time per step over
    the first's ('time', '1.4x')."""
    x = _arb_ratio(stem, env, arbitrator)
    if how not in ("rate", "time"):
        raise ValueError(f"arb_ratio how {how!r}: 'rate' or 'time'")
    return f"{num(x if how == 'rate' else 1 / x, digits)}x"


@generator
def arb_time_range(stem: str, arbitrators: Sequence[str], digits: int = 1) -> str:
    """min-max over the record's envs and `arbitrators` of the time per step over the first arbitrator's
    ('1.4-1.5x')."""
    envs = list(dict.fromkeys(r["env"] for r in record(stem)["rows"]))
    xs = [1 / _arb_ratio(stem, e, a) for e in envs for a in arbitrators]
    return f"{num(min(xs), digits)}-{num(max(xs), digits)}x"


@generator
def arb_spread(stem: str, env: str, arbitrator: str, digits: int = 1) -> str:
    """The fastest timed call's rate over the slowest's ('2.2x')."""
    x = _arb(stem, env, arbitrator)["rates"]
    return f"{num(max(x) / min(x), digits)}x"


@generator
def arb_runs(stem: str) -> str:
    """Runs per grid call."""
    return f"{record(stem)['rows'][0]['runs']:,}"


# ---- qbert_ram_throughput ---------------------------------------------------------------------------------


def _q(stem: str, agent: str) -> dict[str, Any]:
    return _pick(record(stem)["rows"], "qbert_ram_throughput", agent=agent)


def _q_ms(stem: str, agent: str, what: str) -> float:
    """Milliseconds per env step: 'ale' (ALE alone), 'train' (training), 'rest' (training beyond ALE)."""
    r = _q(stem, agent)
    ale, train = 1e3 / med(r["ale_rates"]), 1e3 / med(r["train_rates"])
    return {"ale": ale, "train": train, "rest": train - ale}[what]


def _q_ratio(stem: str, agent: str) -> float:
    r = _q(stem, agent)
    return med(r["train_rates"]) / med(r["ale_rates"])


@generator
def qram_table(stem: str) -> str:
    """The table benchmarks/qbert_ram_throughput.py prints, from the record's raw repeats: per agent the
    medians of ALE alone and of training, their ratio, and the time per env step of ALE and of the rest."""
    lines = [
        "| agent | ALE alone: env-steps/s | training: env-steps/s | training / ALE "
        "| per env step: ALE / the rest (ms) |",
        "|---|---:|---:|---:|---:|",
    ]
    for r in record(stem)["rows"]:
        a = r["agent"]
        lines.append(
            f"| {AGENT_NAMES.get(a, a)} | {med(r['ale_rates']):,.0f} | {med(r['train_rates']):,.0f} | "
            f"**{num(_q_ratio(stem, a), 2)}** | {num(_q_ms(stem, a, 'ale'), 2)} / {num(_q_ms(stem, a, 'rest'), 2)} |"
        )
    return "\n".join(lines)


@generator
def qram_ratio(stem: str, agent: str) -> str:
    """Training's median rate over ALE alone's, same agent's rows ('0.42')."""
    return num(_q_ratio(stem, agent), 2)


@generator
def qram_added_share(stem: str, agent: str) -> str:
    """'67%': the share of a training env step beyond ALE alone's (1 - training / ALE, median rates)."""
    return f"{100 * (1 - _q_ratio(stem, agent)):.0f}%"


@generator
def qram_ratio_range(stem: str) -> str:
    """min-max over the agents of training / ALE ('0.42-0.66')."""
    xs = [_q_ratio(stem, r["agent"]) for r in record(stem)["rows"]]
    return f"{num(min(xs), 2)}-{num(max(xs), 2)}"


@generator
def qram_rate_range(stem: str, side: str = "train") -> str:
    """min-max over the agents of the median env-steps/s of 'train' or 'ale' ('527-814')."""
    xs = [med(r[f"{side}_rates"]) for r in record(stem)["rows"]]
    return f"{min(xs):,.0f}-{max(xs):,.0f}"


@generator
def qram_ms(stem: str, agent: str, what: str = "rest", over: str | None = None) -> str:
    """Milliseconds per env step of 'ale', 'train' or 'rest' (training beyond ALE); with `over`, `agent`'s
    minus `over`'s ('0.54')."""
    x = _q_ms(stem, agent, what) - (_q_ms(stem, over, what) if over else 0.0)
    return num(x, 2)


@generator
def qram_below(stem: str, share: float = 0.5, below: bool = True) -> str:
    """The agents (as the docs name them) whose training / ALE is below `share` (`below=False`: at or above),
    'GRACIAS and Arbi-Q'; 'none' if none."""
    names = [
        AGENT_NAMES.get(r["agent"], r["agent"])
        for r in record(stem)["rows"]
        if (_q_ratio(stem, r["agent"]) < share) == below
    ]
    if not names:
        return "none"
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


@generator
def qram_rate(stem: str, agent: str, side: str = "train") -> str:
    """An agent's median env-steps/s of 'train' or 'ale' ('1,535')."""
    return f"{med(_q(stem, agent)[f'{side}_rates']):,.0f}"


@generator
def qram_order(stem: str, agent: str, other: str) -> str:
    """Whether the training repeats order two agents: 'faster than X in every repeat' only when every repeat of
    `agent` is faster than every repeat of `other` (slower likewise); otherwise their repeats overlap."""
    a, b = _q(stem, agent)["train_rates"], _q(stem, other)["train_rates"]
    name = AGENT_NAMES.get(other, other)
    if min(a) > max(b):
        return f"faster than {name} in every repeat"
    if max(a) < min(b):
        return f"slower than {name} in every repeat"
    return f"its training repeats overlap {name}'s, so no order of the two is shown"


@generator
def qram_spread(stem: str, agent: str, side: str = "train", digits: int = 1) -> str:
    """An agent's fastest repeat over its slowest, of 'train' or 'ale' ('1.9x')."""
    x = _q(stem, agent)[f"{side}_rates"]
    return f"{num(max(x) / min(x), digits)}x"
