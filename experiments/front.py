"""`--preset front`: a sweep over preference vectors, the multi-objective community's way of reporting a method.

On a domain whose global reward is a linear scalarisation `weights @ r` (MO-Gymnasium's `mo:<id>`, the pure-JAX
`deep_sea_treasure`), setting k of this preset is preference vector k as the global reward's `weights`
(`preferences`: 11 evenly spaced for two objectives, a simplex grid of step 1/5 for three) with every module
at its own scale (setting 1's `module_scales`). The modules learn one objective each whatever the preference;
the arbitrator and DDQN learn the preference's scalarised reward. After each agent's grid the final greedy
policy of every (preference, seed) plays `test_episodes` games with fresh keys, and its mean vector return
is kept (`FrontRecorder`), undiscounted and at the training discount (the MO domains' PROTOCOL: 0.99);
summary.md then gives, per agent, those mean vector returns, the hypervolume, expected utility and maximum
utility loss of each seed's points across preferences (`experiments.mo_metrics`; the reference point stated),
and figures/front.png (front_discounted.png) draws them against the env's true front where it is known (the
domain's optional `true_front(params, gamma)`).
"""

from __future__ import annotations

import functools
import itertools
import os
from typing import Any

import numpy as np

from experiments import mo_metrics
from experiments.mo_metrics import REFERENCE_POINTS, hypervolume  # noqa: F401  (front.hypervolume, as before)
from gracias_jax.agents import label_of

FRONT = "front"  # the preset's name (experiments.presets.PRESETS)
DIVISIONS = {2: 10}  # preference grid steps per objective count: 1/10 for two (11 vectors), else 1/5


def preferences(num_objectives: int) -> tuple[tuple[float, ...], ...]:
    """Every weight vector on the simplex whose entries are multiples of 1/D (D = DIVISIONS, default 5),
    the first objective's weight falling: (1, 0), (0.9, 0.1), ..., (0, 1) for two objectives."""
    d = DIVISIONS.get(num_objectives, 5)
    rows = [c for c in itertools.product(range(d + 1), repeat=num_objectives) if sum(c) == d]
    return tuple(tuple(round(x / d, 10) for x in c) for c in sorted(rows, reverse=True))


@functools.cache
def num_objectives(env: str) -> int | None:
    """The length of the global reward's `weights` (None: the domain has no such field, no front preset)."""
    import envs

    params = envs.make(env)[0].default_params
    weights = getattr(params, "weights", None)
    return None if weights is None else len(weights)


def front_name(env: str) -> str:
    """What to call `env`'s front in the docs: 'the true front' where the domain says it is the optimum
    (`FRONT_IS_OPTIMAL`, envs/registry.py), 'the reference front' where a policy may beat it."""
    import envs

    return "the true front" if getattr(envs.domain(env), "FRONT_IS_OPTIMAL", False) else "the reference front"


def problem(env: str, env_set: dict[str, Any], preset: str = "--preset front") -> str | None:
    """Why `--preset front` (or `preset`, the conditioned one) cannot run on `env` with these `--env-set` keys, or
    None."""
    m = num_objectives(env)
    if m is None:
        return (
            f"{preset} needs a domain whose global reward is weights @ r (a 'weights' params field: "
            f"mo:<id>, deep_sea_treasure); {env} has none"
        )
    if "weights" in env_set:
        return f"{preset} sets the global reward's weights itself (the preferences); drop --env-set weights"
    return None


def setting_params(env: str, k: int, overrides: dict[str, Any]) -> Any:
    """Setting k of the front preset: setting 1's params (every module at its own scale) with preference k's
    weights, checked as every setting is (`envs.check`)."""
    import envs

    prefs = preferences(num_objectives(env))
    if not 1 <= k <= len(prefs):
        raise ValueError(f"--preset front on {env} has settings 1..{len(prefs)} (one per preference), got {k}.")
    params = envs.reward_settings(env, 1, **overrides).replace(weights=prefs[k - 1])
    envs.check(env, params)
    return params


class FrontRecorder:
    """The mean vector returns of every agent's final greedy policies, per (preference, seed), undiscounted and at
    the training discount: what summary.md's front section and figures/front.png are drawn from, with their
    hypervolume, EUM and MUL (`mo_metrics.front_numbers`), kept in the summary meta (so a redraw has them)."""

    def __init__(self, plan: Any) -> None:
        import envs

        self.plan = plan
        a = plan.spec
        domain = envs.domain(a.env)
        true = getattr(domain, "true_front", None)
        reference = REFERENCE_POINTS.get(a.env)
        self.discount = discount_of(plan)

        def front_at(gamma: float) -> list[list[float]] | None:
            points = None if true is None else true(plan.setting_params[0], gamma)
            return None if points is None else [list(map(float, x)) for x in points]

        self.record: dict[str, Any] = dict(
            objectives=list(plan.module_names),
            preferences={str(k): list(p.weights) for k, p in zip(a.settings, plan.setting_params)},
            discount=self.discount,
            true_front=front_at(1.0),
            true_front_discounted=front_at(self.discount),
            reference_point=None if reference is None else list(reference[0]),
            reference_note="" if reference is None else reference[1],
            test_episodes=a.test_episodes,
            agents={},
            agents_discounted={},
            numbers={},
        )

    def add(self, name: str, agent: Any, result: Any, diverged: set[tuple[int, int]]) -> None:
        """Play the final greedy policies of agent `name`'s grid; keep their mean vector returns [S, R, M],
        undiscounted and discounted, and the measures of both."""
        a = self.plan.spec
        for key, returns in zip(
            ("agents", "agents_discounted"), vector_returns(self.plan, agent, result.learners, self.discount)
        ):  # [S * R, M]
            returns = returns.reshape(len(a.settings), a.seeds, -1)
            self.record[key][name] = {
                str(k): [None if (s, r) in diverged else [float(x) for x in returns[s, r]] for r in range(a.seeds)]
                for s, k in enumerate(a.settings)
            }
        self.record["numbers"] = mo_metrics.front_numbers(self.record)


def discount_of(plan: Any) -> float:
    """The run's training discount: its agents' module discount (the MO domains' PROTOCOL sets the arbitrator's
    alike; `--set` sets every agent's)."""
    gammas = sorted({c.module_gamma for c in plan.configs.values()})
    if len(gammas) != 1:
        raise ValueError(f"--preset front needs one module_gamma for every agent, got {gammas}.")
    return float(gammas[0])


def vector_returns(
    plan: Any, agent: Any, learners: Any, gamma: float = 1.0, params: Any = None, wrap: Any = None
) -> tuple[np.ndarray, np.ndarray]:
    """([runs, M], [runs, M]): each run's mean vector return (`info["reward_vector"]` summed over an episode),
    undiscounted and discounted at `gamma` (sum_t gamma^t r_t), over `test_episodes` greedy games from fresh
    keys, to the episode's end or its time limit. `params`: the settings' params stacked [S, ...] (default the
    plan's; `learners` then [S * R, ...], setting-major); `wrap(env)`: the games the agent plays (a conditioned
    agent's `Conditioned`), default the plan's own."""
    import jax
    import jax.numpy as jnp

    from gracias_jax.grids.chunked import flat_inputs

    a = plan.spec
    # fresh keys, not the training ones
    inputs = flat_inputs(a.seed + 3_000_017, a.seeds, plan.params if params is None else params)
    test_env = plan.runs_options.get("test_env")
    wrap = wrap or (lambda env: env)
    if test_env is None:  # a vector domain: every run at once, its games vmapped
        env, games = wrap(plan.env), a.test_episodes
        horizon = int(max(np.max(np.asarray(p.max_steps_in_episode)) for p in plan.setting_params))
        reset = lambda key, params: jax.vmap(env.reset, (0, None))(jax.random.split(key, games), params)  # noqa: E731
        step = lambda key, s, act, params: jax.vmap(env.step, (0, 0, 0, None))(  # noqa: E731
            jax.random.split(key, games), s, act, params
        )
    else:  # host games: the test env's games, one run after another
        env, games, horizon = wrap(test_env), test_env.num_envs, test_env.episode_cap
        reset, step = env.reset, env.step

    def play(learners: Any, params: Any, key: jax.Array) -> tuple[jax.Array, jax.Array]:
        k_reset, key = jax.random.split(key)
        obs, state = reset(k_reset, params)

        def body(carry, key):
            obs, state, alive, discount, total, discounted = carry
            k_act, k_env = jax.random.split(key)
            _, action = jax.vmap(agent.act, (None, 0, None, None, None))(
                learners, obs, k_act, 0.0, agent.preference(params)
            )
            obs, state, _, terminated, truncated, info = step(k_env, state, action, params)
            live = info["reward_vector"] * alive[:, None]
            total, discounted = total + live, discounted + discount * live
            return (obs, state, alive & ~(terminated | truncated), discount * gamma, total, discounted), None

        m = len(plan.module_names)
        zeros = jnp.zeros((games, m), jnp.float32)
        carry = (obs, state, jnp.ones((games,), bool), jnp.ones((), jnp.float32), zeros, zeros)
        (_, _, _, _, total, discounted), _ = jax.lax.scan(body, carry, jax.random.split(key, horizon))
        return total.mean(axis=0), discounted.mean(axis=0)

    if test_env is None:
        total, discounted = jax.jit(jax.vmap(play))(learners, inputs["params"], inputs["key"])
        return np.asarray(total), np.asarray(discounted)
    one = jax.jit(play)
    runs = inputs["key"].shape[0]
    pairs = [
        one(
            jax.tree.map(lambda x, i=i: x[i], learners),
            jax.tree.map(lambda x, i=i: x[i], inputs["params"]),
            inputs["key"][i],
        )
        for i in range(runs)
    ]
    return np.stack([np.asarray(t) for t, _ in pairs]), np.stack([np.asarray(d) for _, d in pairs])


def markdown(record: dict[str, Any]) -> list[str]:
    """summary.md's '## Preference front' from a `FrontRecorder.record` (folders written before the discounted
    returns were recorded: the undiscounted table and hypervolume alone)."""
    prefs, agents, names = record["preferences"], record["agents"], record["objectives"]
    if not agents:
        return []
    vec = lambda x: "(" + ", ".join(f"{v:.3g}" for v in x) + ")"  # noqa: E731
    gamma, discounted = record.get("discount"), record.get("agents_discounted") or {}
    lines = [
        "## Preference front",
        "",
        (
            "Each agent trained once per seed, on a preference drawn from Dirichlet(1) for every training episode "
            "(the conditioned preset); setting k below is its final learners playing preference k, the global "
            f"reward's weights over ({', '.join(names)}); every module learns its own objective at scale 1. "
            "'<agent>:w=omega' is the same agent's final modules weighed by the preference (w = omega). "
            if record.get("conditioned")
            else f"Each setting is a preference: the global reward's weights over ({', '.join(names)}); every "
            "module learns its own objective at scale 1 in every setting. "
        )
        + "Per agent: the mean vector return of the final "
        f"greedy policies ({record['test_episodes']} test game(s) per run, fresh keys), mean over seeds "
        "(diverged runs left out)"
        + (
            f", undiscounted, then discounted at the training discount (gamma {gamma:g}: sum_t gamma^t r_t)."
            if discounted
            else "."
        ),
        "",
    ]
    tables = (("Undiscounted", agents), (f"Discounted (gamma {gamma:g})" if discounted else "", discounted))
    for title, per_agent in tables:
        if not per_agent:
            continue
        lines += [f"{title}:", ""] if discounted else []
        lines += [
            "| setting | weights | " + " | ".join(label_of(a) for a in per_agent) + " |",
            "|---|---|" + "---|" * len(per_agent),
        ]
        for k, w in prefs.items():
            cells = []
            for a in per_agent:
                rows = [x for x in per_agent[a][k] if x is not None]
                cells.append(vec(np.mean(rows, axis=0)) if rows else "-")
            lines.append(f"| {k} | {vec(w)} | " + " | ".join(cells) + " |")
        lines.append("")
    ref = record["reference_point"]
    if ref is None:
        lines += [
            "No hypervolume: no standard reference point is known for this env (experiments/mo_metrics.py, "
            "REFERENCE_POINTS).",
            "",
        ]
    else:
        ref = np.asarray(ref, np.float64)
        parts = []
        for a in agents:
            seeds = len(next(iter(agents[a].values())))
            hv = np.asarray([hypervolume(mo_metrics.seed_points(agents[a], r), ref) for r in range(seeds)])
            parts.append(f"{label_of(a)} {hv.mean():.4g}" + (f" ± {hv.std(ddof=1):.2g}" if hv.size > 1 else ""))
        text = (
            f"Hypervolume of each seed's undiscounted points across the preferences (mean ± std over seeds), "
            f"reference point {vec(ref)} ({record['reference_note']}): " + "; ".join(parts) + "."
        )
        if record["true_front"] is not None:
            text += f" The true front's: {hypervolume(np.asarray(record['true_front']), ref):.4g}."
        lines += [text, ""]
    if discounted:
        lines += measures_markdown(record)
    if len(names) != 2:
        lines += [f"No front figure: figures/front.png draws two objectives, this env has {len(names)}.", ""]
    elif record["true_front"] is None and record.get("true_front_discounted") is None:
        lines += ["The env's true front is not known here: the figure shows the agents' points alone.", ""]
    return lines


def measures_markdown(record: dict[str, Any]) -> list[str]:
    """The table of hypervolume, EUM and MUL per agent (mean ± std over seeds), at the training discount and
    undiscounted, with the true fronts' own (`mo_metrics.front_numbers`, recorded in config.json's summary)."""
    numbers = record.get("numbers") or mo_metrics.front_numbers(record)
    gamma = record["discount"]

    def cell(values: list[float | None]) -> str:
        stats = mo_metrics.mean_std(values)
        if stats is None:
            return "-"
        mean, std, _ = stats
        return f"{mean:.4g}" + ("" if std is None else f" ± {std:.2g}")

    kinds = ("discounted", "undiscounted")
    head = [
        f"{m} ({'gamma ' + format(gamma, 'g') if kind == 'discounted' else 'undiscounted'})"
        for kind in kinds
        for m in ("HV", "EUM", "MUL")
    ]
    lines = [
        f"Per agent, the hypervolume (HV, reference point as above), expected utility (EUM: the mean, over "
        f"{numbers['weights']}, of the best w . v among the seed's points) and maximum utility loss (MUL: the "
        "most any of those w loses against the true front) of each seed's points, as MORL-Baselines' "
        "evaluation scores a policy set; mean ± std over seeds; '-' where the true front (MUL) or a reference "
        "point (HV) is not known.",
        "",
        "| agent | " + " | ".join(head) + " |",
        "|---|" + "---|" * len(head),
    ]
    rows = [("true front", {kind: [numbers["true"].get(kind)] for kind in kinds})]
    rows += [(label_of(a), {kind: numbers[kind].get(a, []) for kind in kinds}) for a in record["agents"]]
    for label, per_kind in rows:
        cells = [
            cell([None if s is None else s[m] for s in per_kind[kind]])
            for kind in kinds
            for m in ("hypervolume", "eum", "mul")
        ]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return lines + [""]


def plot(path: str, record: dict[str, Any], title: str, discounted: bool = False) -> str | None:
    """figures/front.png: every (preference, seed) point of each agent, the true front where known (2 objectives);
    `discounted`: the points and front at the training discount (figures/front_discounted.png)."""
    points_key, true_key = ("agents_discounted", "true_front_discounted") if discounted else ("agents", "true_front")
    agents, true_front = record.get(points_key) or {}, record.get(true_key)
    if len(record["objectives"]) != 2 or not agents:
        return None
    if discounted:
        title = f"{title}, discounted (gamma {record['discount']:g})"
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 4.5), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    if true_front is not None:
        true = np.asarray(sorted(true_front))
        ax.plot(true[:, 0], true[:, 1], "k--", marker="*", markersize=9, label="true front", zorder=1)
    for marker, (a, per_setting) in zip("osD^vP", agents.items()):
        points = np.asarray([x for v in per_setting.values() for x in v if x is not None], np.float64)
        if len(points):
            ax.scatter(points[:, 0], points[:, 1], marker=marker, alpha=0.6, label=label_of(a), zorder=2)
    if record["reference_point"] is not None:
        ax.scatter(*record["reference_point"], marker="x", color="grey", label="reference point", zorder=1)
    which = "discounted return" if discounted else "return"
    ax.set_xlabel(f"{record['objectives'][0]} {which}")
    ax.set_ylabel(f"{record['objectives'][1]} {which}")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    os.makedirs(os.path.dirname(path), exist_ok=True)
    fig.savefig(path)
    return path
