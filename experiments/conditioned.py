"""`--preset conditioned`: one training per seed of each preference-conditioned agent, judged at every preference.

    python -m experiments.sweep --env deep_sea_treasure --preset conditioned

The `_pc` agents (`gracias_jax.preference`: omega drawn per training episode from Dirichlet(1), seen by the
arbitrator and DDQN-PC's net, never by a module) train once per seed on setting 1 (every module at its own
scale), for the env steps the front preset spends on all its preferences together (`budget_episodes`: 11
trainings' worth on two objectives), so that both see the same amount of experience. Their per-epoch test games
play the uniform preference (1/M, ..., 1/M). After training, every seed's final learners play
`test_episodes` greedy games at each preference of the front preset's grid (`experiments.front.preferences`),
and the record is the front preset's (`FrontRecorder`'s layout: mean vector returns per (preference, seed),
undiscounted and at the training discount; hypervolume, EUM, MUL), so summary.md's front section, the figures
and `experiments.published` read both alike.

Beside each conditioned modular agent with a learnt arbitrator (GRACIAS-PC) the record holds the zero-cost
baseline on its own final modules: w = omega (GM-Q weighted by the preference, `equal.weights="preference"`),
named `<agent>:w=omega`. The modules learn the Q of their own greedy policies, so omega . Q is not the
scalarised Q of any policy the agent runs; the gap between the two rows is what the learnt arbitrator adds.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from experiments import front, mo_metrics
from gracias_jax.preference import Conditioned

CONDITIONED = "conditioned"  # the preset's `settings` kind (experiments.presets.PRESETS)
BASELINE = ":w=omega"  # suffix of the w = omega baseline's name in the record


def uniform_preference(num_objectives: int) -> tuple[float, ...]:
    return tuple(round(1.0 / num_objectives, 10) for _ in range(num_objectives))


def setting_params(env: str, k: int, overrides: dict[str, Any]) -> Any:
    """The preset's one setting: setting 1's params (every module at its own scale) with the uniform preference as
    `weights` (the per-epoch test games' preference; training draws its own)."""
    import envs

    if k != 1:
        raise ValueError(
            f"--preset conditioned trains on setting 1 alone (one training serves every preference), got {k}."
        )
    params = envs.reward_settings(env, 1, **overrides)
    params = params.replace(weights=uniform_preference(len(params.weights)))
    envs.check(env, params)
    return params


def budget_episodes(env: str, episodes_per_preference: int) -> int:
    """The front preset's episodes summed over its preferences: one conditioned training sees what all of its
    trainings together see."""
    return len(front.preferences(front.num_objectives(env))) * episodes_per_preference


class ConditionedRecorder(front.FrontRecorder):
    """The final learners of each agent played at every preference of the grid (module docstring)."""

    def __init__(self, plan: Any) -> None:
        super().__init__(plan)
        self.preferences = front.preferences(len(plan.module_names))
        self.record["preferences"] = {str(i + 1): list(p) for i, p in enumerate(self.preferences)}
        self.record["conditioned"] = True

    def grid(self) -> Any:
        """The setting's params at every preference, stacked [P, ...]."""
        import jax
        import jax.numpy as jnp

        base = self.plan.setting_params[0]
        rows = [base.replace(weights=tuple(p)) for p in self.preferences]
        return jax.tree.map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]), *rows)

    def add(self, name: str, agent: Any, result: Any, diverged: set[tuple[int, int]]) -> None:
        """Play every seed's final learners at every preference; keep their mean vector returns [P, R, M]."""
        import jax
        import jax.numpy as jnp

        p = len(self.preferences)
        tiled = jax.tree.map(lambda x: jnp.concatenate([x] * p), result.learners)  # [P * R]: preference-major
        wrap = (lambda env: Conditioned(env, draw=False)) if agent.conditioned else None
        self.keep(name, front.vector_returns(self.plan, agent, tiled, self.discount, self.grid(), wrap), diverged)
        if agent.conditioned and agent.modules.num_nets > 1 and agent.arbitrator.learns:
            self.keep(name + BASELINE, self.baseline_returns(name, tiled), diverged)
        self.record["numbers"] = mo_metrics.front_numbers(self.record)

    def baseline_returns(self, name: str, learners: Any) -> tuple[np.ndarray, np.ndarray]:
        """w = omega on agent `name`'s own final modules: GM-Q weighted by the preference, on the plain games."""
        from gracias_jax.agent import Learners
        from gracias_jax.families import make_trainer

        plan = self.plan
        config = plan.configs[name].replace(agent="gmq", **{"equal.weights": "preference"})
        gmq = make_trainer(config, plan.env, test_env=plan.runs_options.get("test_env")).agent
        return front.vector_returns(plan, gmq, Learners(learners.modules, None), self.discount, self.grid())

    def keep(self, name: str, returns: tuple[np.ndarray, np.ndarray], diverged: set[tuple[int, int]]) -> None:
        seeds = self.plan.spec.seeds
        for key, values in zip(("agents", "agents_discounted"), returns):
            values = values.reshape(len(self.preferences), seeds, -1)
            self.record[key][name] = {
                str(k + 1): [None if (0, r) in diverged else [float(x) for x in values[k, r]] for r in range(seeds)]
                for k in range(len(self.preferences))
            }
