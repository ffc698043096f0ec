"""The floor of a domain's test return: a uniformly random policy scored by the trainer's own test harness.

    python -m experiments.diagnostics.random_policy --env qbert_ram --epochs 20

The agent's greedy `act` is swapped for a uniform draw over the env's actions, and everything else is the
trainer's (`gracias_jax.loop`'s `evaluate`, the test games of the domain's trainer family: the same env,
episode cap and "each test game counts once, an unfinished one with its score so far" rule as the test
return of every sweep). Prints the mean over `--epochs` test epochs (each the mean of the domain's
`test_episodes` games, as a sweep's `test_return`) with its standard error (ddof=1); `--out` writes it as JSON.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

import envs
import gracias_jax as gj
from gracias_jax import families
from gracias_jax.agent import Agent
from gracias_jax.loop import make_loop


@dataclasses.dataclass(frozen=True)
class UniformRandom(Agent):
    """An agent that acts uniformly at random (w = 1: there is no arbitrator to show)."""

    def act(self, learners: Any, obs: Any, key: jax.Array, epsilon: jax.Array) -> tuple[jax.Array, jax.Array]:
        return jnp.ones((self.num_modules,)), jax.random.randint(key, (), 0, self.env.num_actions)


def random_test_returns(env_name: str, epochs: int, seed: int = 0, **env_kwargs: Any) -> np.ndarray:
    """Test returns [epochs] of the uniform random policy: each the mean over one test epoch's games (the
    domain's `test_episodes`), as a sweep's `test_return`; every epoch on fresh games."""
    protocol = envs.protocol(env_name)
    config = gj.make_config(**{**protocol.config, "agent": "gmq", "test_episodes": protocol.test_episodes})
    env, params = envs.make(env_name, **env_kwargs)
    family = families.of(env)
    test_env = None if family.vmapped else envs.make(env_name, **{**env_kwargs, "num_envs": protocol.test_episodes})[0]
    agent, memory, batching = family.seams(config, env, test_env)
    random_agent = UniformRandom(**{f.name: getattr(agent, f.name) for f in dataclasses.fields(agent)})
    trainer = make_loop(random_agent, memory, batching)
    learners = jax.jit(trainer.init)(jax.random.PRNGKey(seed), params).learners  # unused by the random act
    evaluate = jax.jit(lambda key: trainer.evaluate(learners, params, key)["test_return"])
    keys = jax.random.split(jax.random.PRNGKey(seed + 1), epochs)
    return np.asarray([float(evaluate(k)) for k in keys])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="qbert_ram")
    parser.add_argument("--epochs", type=int, default=20, help="test epochs, each of the domain's test_episodes games")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", help="write the result as JSON here")
    args = parser.parse_args()
    returns = random_test_returns(args.env, args.epochs, args.seed)
    games = envs.protocol(args.env).test_episodes
    result = dict(
        env=args.env,
        policy="uniform random",
        epochs=args.epochs,
        games_per_epoch=games,
        test_return_mean=float(returns.mean()),
        test_return_se=float(returns.std(ddof=1) / np.sqrt(len(returns))) if len(returns) > 1 else None,
        per_epoch=returns.round(2).tolist(),
        command=f"python -m experiments.diagnostics.random_policy "
        f"--env {args.env} --epochs {args.epochs} --seed {args.seed}",
    )
    print(
        f"{args.env}: uniform random policy, {args.epochs} test epochs x {games} games: test return "
        f"{result['test_return_mean']:.1f} +- {result['test_return_se']:.1f} (SE over epochs, ddof=1)"
    )
    if args.out:
        with open(args.out, "w") as f:
            json.dump(result, f, indent=1)


if __name__ == "__main__":
    main()
