"""The multi-objective measures of an MO run, at the discount it trains with and undiscounted beside it.

    hypervolume(points, reference)                      # the volume the points dominate above the reference
    expected_utility(points, weights)                   # EUM: mean over w of max_p w . p
    maximum_utility_loss(points, true_points, weights)  # MUL: max over w of (max_true w . p - max_ours w . p)
    weight_grid(num_objectives)                         # the w of EUM and MUL: a simplex lattice
    against_optimum(table, meta)                        # summary.md's "Against the optimum" numbers
    front_numbers(record)                               # the front preset's hypervolume, EUM and MUL per seed

As MORL-Baselines' evaluation (morl_baselines/common/evaluation.py: `hypervolume`, `expected_utility`,
`maximum_utility_loss`) scores a set of policies, on their vector returns discounted at the training discount
(the MO domains' PROTOCOL: gamma 0.99, MORL-Baselines' default) against the env's known front at that discount
(MO-Gymnasium's `pareto_front(gamma)`); here the undiscounted ones are given beside them. One difference: EUM and
MUL average over an evenly spaced simplex lattice of weights (`weight_grid`), where MORL-Baselines draws
`equally_spaced_weights` (pymoo's energy method, 50 by default).

Pure numpy (no JAX): summary.md is redrawn from config.json and metrics.csv with it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

# Reference points of the hypervolume, (point, where it comes from), by env name. Deep Sea Treasure's (0, -25) and
# minecart's (-1, -1, -200) are MORL-Baselines' (its Deep Sea Treasure and minecart examples and benchmark);
# resource-gathering has none there that we could cite, so its point is ours.
_DST = (
    (0.0, -25.0),
    "Deep Sea Treasure's standard reference point in the MO-RL literature, as MORL-Baselines' examples use it",
)
REFERENCE_POINTS: dict[str, tuple[tuple[float, ...], str]] = {
    "deep_sea_treasure": _DST,
    "mo:deep-sea-treasure-v0": _DST,
    "mo:deep-sea-treasure-concave-v0": _DST,
    "mo:minecart-v0": ((-1.0, -1.0, -200.0), "minecart's reference point in MORL-Baselines' benchmark"),
    "mo:resource-gathering-v0": (
        (-1.0, -1.0, -1.0),
        "our own choice for resource-gathering (none published that we "
        "could cite): -1 in every objective, a sure death's return and one below none of "
        "gold and gem",
    ),
}
# The lattice's steps per objective count (EUM and MUL): 1/100 for two objectives (101 weights), 1/20 for three
# (231), 1/10 beyond.
WEIGHT_DIVISIONS = {2: 100, 3: 20}


def hypervolume(points: np.ndarray, reference: np.ndarray) -> float:
    """The volume dominated by `points` [n, M] (every objective maximised) and bounded below by `reference`;
    points not strictly above the reference in every objective add nothing. Exact, by slicing the last
    objective (fine for the few dozen points of a preference front)."""
    reference = np.asarray(reference, np.float64)
    points = np.asarray(points, np.float64).reshape(-1, len(reference))
    points = points[np.all(points > reference, axis=1)]
    if len(points) == 0:
        return 0.0
    if points.shape[1] == 1:
        return float(points[:, 0].max() - reference[0])
    levels = np.unique(points[:, -1])[::-1]  # from the top down: each slab between two levels
    volume = 0.0
    for top, below in zip(levels, list(levels[1:]) + [reference[-1]]):
        above = points[points[:, -1] >= top][:, :-1]
        volume += (top - below) * hypervolume(above, reference[:-1])
    return float(volume)


def simplex(num_objectives: int, divisions: int) -> np.ndarray:
    """Every weight vector whose entries are multiples of 1/divisions summing to 1, the first weight falling."""

    def compositions(total: int, parts: int) -> list[tuple[int, ...]]:
        if parts == 1:
            return [(total,)]
        return [(first,) + rest for first in range(total, -1, -1) for rest in compositions(total - first, parts - 1)]

    return np.asarray(compositions(divisions, num_objectives), np.float64) / divisions


def weight_grid(num_objectives: int) -> np.ndarray:
    """The weights [W, M] EUM and MUL average and maximise over (`WEIGHT_DIVISIONS`)."""
    return simplex(num_objectives, WEIGHT_DIVISIONS.get(num_objectives, 10))


def best_utilities(points: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """max_p w . p for every w [W] (the points' best linear utility)."""
    return (np.asarray(weights, np.float64) @ np.asarray(points, np.float64).T).max(axis=1)


def expected_utility(points: np.ndarray, weights: np.ndarray) -> float:
    """EUM (Zintgraf et al. 2015, MORL-Baselines' `expected_utility`): the mean over `weights` of the best w . p."""
    return float(best_utilities(points, weights).mean())


def maximum_utility_loss(points: np.ndarray, true_points: np.ndarray, weights: np.ndarray) -> float:
    """MUL (MORL-Baselines' `maximum_utility_loss`): the most utility any w of `weights` loses by the points instead
    of the true front's (>= 0 when the points are reachable returns; 0 when they hold the front's convex hull)."""
    return float((best_utilities(true_points, weights) - best_utilities(points, weights)).max())


def scores(
    points: np.ndarray, true_points: np.ndarray | None, reference: np.ndarray | None, weights: np.ndarray
) -> dict[str, float | None]:
    """One set of points' hypervolume (None without a reference point), EUM and MUL (None without a true front)."""
    points = np.asarray(points, np.float64)
    if points.size == 0:
        return dict(hypervolume=None, eum=None, mul=None)
    return dict(
        hypervolume=None if reference is None else hypervolume(points, reference),
        eum=expected_utility(points, weights),
        mul=None if true_points is None else maximum_utility_loss(points, true_points, weights),
    )


# --------------------------------------------------------------------------------------------- summary.md's numbers


def against_optimum(table: dict[str, np.ndarray], meta: dict[str, Any]) -> dict[str, Any]:
    """Per setting with a known optimum, each agent's final test return (per seed, `report.final_returns`) and its
    share of the optimum, undiscounted (`test_return`, meta["optimum"]) and at the training discount
    (`test_dreturn`, meta["optimum_discounted"], meta["discount"]), with each agent's final discounted vector
    return (`test_dvec_<objective>`) beside: what config.json's summary records under "against_optimum"."""
    from experiments import report

    optimum, discounted = meta.get("optimum") or {}, meta.get("optimum_discounted") or {}
    settings = [s for s in report.settings_of(table) if str(s) in optimum or str(s) in discounted]
    objectives = [c[len("test_dvec_") :] for c in table if c.startswith("test_dvec_")] if table else []
    out: dict[str, Any] = dict(discount=meta.get("discount"), objectives=objectives, settings={})
    for s in settings:
        k = str(s)
        row: dict[str, Any] = dict(optimum=optimum.get(k), optimum_discounted=discounted.get(k), agents={})
        for a in report.agents_of(table):
            final = report.final_returns(table, a, s)
            entry = dict(final=final.tolist(), share=_share(final, optimum.get(k)))
            if "test_dreturn" in table:
                final_d = report.final_returns(table, a, s, column="test_dreturn")
                entry.update(
                    final_discounted=final_d.tolist(),
                    share_discounted=_share(final_d, discounted.get(k)),
                    final_vector_discounted=[
                        float(np.mean(report.final_returns(table, a, s, column=f"test_dvec_{o}")))
                        if final_d.size
                        else None
                        for o in objectives
                    ],
                )
            row["agents"][a] = entry
        out["settings"][k] = row
    return out


def _share(final: np.ndarray, best: float | None) -> float | None:
    """The mean final return as a share of the optimum, where the optimum is above 0."""
    return float(final.mean() / best) if final.size and best is not None and best > 0 else None


def front_numbers(record: dict[str, Any]) -> dict[str, Any]:
    """The front preset's measures (a `front.FrontRecorder.record`): per agent and seed, the hypervolume, EUM and
    MUL of that seed's points across the preferences, undiscounted ("undiscounted", against `true_front`) and at
    the training discount ("discounted", against `true_front_discounted`); "true": the true fronts' own."""
    reference = record.get("reference_point")
    reference = None if reference is None else np.asarray(reference, np.float64)
    weights = weight_grid(len(record["objectives"]))
    out: dict[str, Any] = dict(
        weights=f"{len(weights)} weights w evenly spaced on the simplex", undiscounted={}, discounted={}, true={}
    )
    for kind, points_key, true_key in (
        ("undiscounted", "agents", "true_front"),
        ("discounted", "agents_discounted", "true_front_discounted"),
    ):
        true = record.get(true_key)
        true = None if true is None else np.asarray(true, np.float64)
        if true is not None:
            out["true"][kind] = scores(true, true, reference, weights)
        for a, per_setting in (record.get(points_key) or {}).items():
            seeds = len(next(iter(per_setting.values()))) if per_setting else 0
            out[kind][a] = [scores(seed_points(per_setting, r), true, reference, weights) for r in range(seeds)]
    return out


def seed_points(per_setting: dict[str, list], seed: int) -> np.ndarray:
    """One seed's points across the preferences (diverged runs, None, left out)."""
    return np.asarray([v[seed] for v in per_setting.values() if v[seed] is not None], np.float64)


def mean_std(values: Sequence[float | None]) -> tuple[float, float | None, int] | None:
    """(mean, std ddof=1 or None for one value, n) of the values that are not None; None if none is."""
    kept = np.asarray([v for v in values if v is not None], np.float64)
    if kept.size == 0:
        return None
    return float(kept.mean()), float(kept.std(ddof=1)) if kept.size > 1 else None, int(kept.size)
