"""Bunny World's heuristic policies (README.md, docs/usage.md, docs/deviations.md): the table
`python -m experiments.diagnostics.bunny_policies --out docs/results/bunny-policies/policies.json` wrote."""

from __future__ import annotations

import functools
import json
import os
from typing import Any

from experiments.published.core import generator
from experiments.published.sections.common import RESULTS, num

FOLDER = "bunny-policies"
NAMES = {  # as the docs name them
    "random": "random",
    "flee": "flee (greedy away from the predator)",
    "closest_food": "closest food (greedy)",
    "food_or_flee": "food or flee (closest food, fleeing while the predator is near)",
}


@functools.cache
def _record() -> dict[str, Any]:
    with open(os.path.join(RESULTS, FOLDER, "policies.json")) as f:
        return json.load(f)


def _rows() -> dict[str, dict[str, Any]]:
    return {r["policy"]: r for r in _record()["rows"]}


@generator
def bunny_policies_table() -> str:
    """Per policy: the share of episodes won, caught and cut at the step cap, mean food eaten, return, length."""
    lines = [
        "| policy | won | caught | cut at the cap | food eaten | return | length |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, r in _rows().items():
        lines.append(
            f"| {NAMES.get(name, name)} | {r['won']:.1%} | {r['caught']:.1%} | {r['truncated']:.1%} | "
            f"{num(r['food'])} | {num(r['episode_return'], 0)} | {num(r['length'], 0)} |"
        )
    return "\n".join(lines)


@generator
def bunny_policies_fact(key: str) -> str:
    """The record's settings: 'episodes', 'seed' or 'command'."""
    return f"{_record()[key]:,}" if isinstance(_record()[key], int) else str(_record()[key])


@generator
def bunny_policies_value(policy: str, column: str) -> str:
    """One cell: a share ('won', 'caught', 'truncated') as a percentage, else the mean ('food', 'length', ...)."""
    value = _rows()[policy][column]
    return f"{value:.1%}" if column in ("won", "caught", "truncated") else num(value, 0)


@generator
def bunny_policies_tradeoff() -> str:
    """Which policy has the highest mean return, and whether it is the one that both eats and flees: 'the policy
    that eats and flees (food or flee) has the highest mean return of the four, 485'."""
    rows = _rows()
    best = max(rows, key=lambda p: rows[p]["episode_return"])
    value = num(rows[best]["episode_return"], 0)
    if best == "food_or_flee":
        return f"the policy that both eats and flees has the highest mean return of the {len(rows)}, {value}"
    name = NAMES.get(best, best)
    return f"{name} has the highest mean return of the {len(rows)}, {value}, not the policy that both eats and flees"
