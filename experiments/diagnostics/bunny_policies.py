"""Bunny World's heuristic policies: what the domain rewards, measured (the table in docs/deviations.md).

    python -m experiments.diagnostics.bunny_policies                 # 2048 episodes, seed 0
    python -m experiments.diagnostics.bunny_policies --episodes 256 --seed 1
    python -m experiments.diagnostics.bunny_policies --render reset.png   # one reset state, drawn
    python -m experiments.diagnostics.bunny_policies --out docs/results/bunny-policies/policies.json  # the record

Four fixed policies play vmapped episodes (`episode_stats`): random, flee (greedy away from the
predator), closest food (greedy) and "seek food, flee while the predator is within 3". The
environment's defaults were chosen so that they separate (envs/bunny_world.py, "Defaults, measured").
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import sys
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

from envs.bunny_world import MOVES, BunnyWorld, EnvParams, EnvState, closest_food, move, render

FLEE_RADIUS = 3.0  # food_or_flee flees while the predator is closer than this
# The defaults the table depends on, written with it (--out).
PARAMS_RECORDED = ("max_steps_in_episode", "num_food", "eat_radius", "predator_step_size", "step_size")


def greedy_move(state: EnvState, params: EnvParams, target: jax.Array, sign: float) -> jax.Array:
    """The unit move whose wall-checked end point is closest to (sign=1) or farthest from (sign=-1) target."""
    ends = move(state.agent_pos, jnp.asarray(MOVES)[:4] * params.step_size, params)
    return jnp.argmin(sign * jnp.sum((ends - target) ** 2, axis=-1))


def heuristic_policies(params: EnvParams) -> dict[str, Callable[[jax.Array, EnvState], jax.Array]]:
    """name -> policy(key, state) -> action: random, flee, closest_food (greedy) and food_or_flee."""

    def flee(key: jax.Array, state: EnvState) -> jax.Array:
        return greedy_move(state, params, state.predator_pos, -1.0)

    def closest(key: jax.Array, state: EnvState) -> jax.Array:
        return greedy_move(state, params, closest_food(state), 1.0)

    def food_or_flee(key: jax.Array, state: EnvState) -> jax.Array:
        near = jnp.linalg.norm(state.predator_pos - state.agent_pos) < FLEE_RADIUS
        return jnp.where(near, flee(key, state), closest(key, state))

    return {
        "random": lambda key, state: jax.random.randint(key, (), 0, 5),
        "flee": flee,
        "closest_food": closest,
        "food_or_flee": food_or_flee,
    }


def episode_stats(
    env: BunnyWorld,
    params: EnvParams,
    policy: Callable[[jax.Array, EnvState], jax.Array],
    key: jax.Array,
    episodes: int,
) -> dict[str, jax.Array]:
    """caught, won, length, food eaten and return [episodes] of vmapped episodes of `policy(key, state) -> action`."""

    def episode(key: jax.Array) -> dict[str, jax.Array]:
        k_reset, k_run = jax.random.split(key)
        _, state = env.reset_env(k_reset, params)

        def body(carry, k):
            state, done, caught, won, length, ret = carry
            k_policy, k_step = jax.random.split(k)
            _, nxt, reward, _, info = env.step_env(k_step, state, policy(k_policy, state), params)
            state = jax.tree.map(lambda a, b: jnp.where(done, a, b), state, nxt)
            caught = caught | (~done & info["caught"])
            won = won | (~done & info["won"])
            length = length + (~done).astype(jnp.int32)
            ret = ret + jnp.where(done, 0.0, reward)
            return (state, done | info["caught"] | info["won"], caught, won, length, ret), None

        init = (state, jnp.array(False), jnp.array(False), jnp.array(False), jnp.array(0), jnp.array(0.0))
        keys = jax.random.split(k_run, params.max_steps_in_episode)
        (state, _, caught, won, length, ret), _ = jax.lax.scan(body, init, keys)
        return dict(caught=caught, won=won, length=length, food=jnp.sum(state.food_eaten), episode_return=ret)

    return jax.vmap(episode)(jax.random.split(key, episodes))


def measure_policies(episodes: int, seed: int = 0, **overrides: Any) -> list[dict[str, Any]]:
    """Per heuristic policy: share of episodes won / caught / truncated, mean food, return and length."""
    env = BunnyWorld()
    params = env.default_params.replace(**overrides)
    rows = []
    print(
        f"{episodes} episodes of up to {params.max_steps_in_episode} steps; {params.num_food} food, eat radius "
        f"{params.eat_radius}, predator step {params.predator_step_size} (bunny {params.step_size})"
    )
    print("| policy | won | caught | truncated | food eaten | return | length |\n|---|---|---|---|---|---|---|")
    for name in heuristic_policies(params):
        run = jax.jit(
            lambda key, name=name: episode_stats(env, params, heuristic_policies(params)[name], key, episodes)
        )
        stats = jax.device_get(run(jax.random.PRNGKey(seed)))
        won, caught = float(stats["won"].mean()), float(stats["caught"].mean())
        row = dict(
            policy=name,
            won=won,
            caught=caught,
            truncated=1.0 - won - caught,
            food=float(stats["food"].mean()),
            episode_return=float(stats["episode_return"].mean()),
            length=float(stats["length"].mean()),
        )
        rows.append(row)
        print(
            f"| {name} | {won:.1%} | {caught:.1%} | {row['truncated']:.1%} | {row['food']:.1f} | "
            f"{row['episode_return']:.0f} | {row['length']:.0f} |",
            flush=True,
        )
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m experiments.diagnostics.bunny_policies", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--episodes", type=int, default=2048, help="episodes per policy (default 2048)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--render", metavar="PATH", help="instead: draw one reset state (seed --seed) to PATH")
    parser.add_argument("--out", metavar="PATH", help="also write the rows, the settings and the command as JSON")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be at least 1, got {args.episodes}")
    if args.render:
        env = BunnyWorld()
        _, state = env.reset(jax.random.PRNGKey(args.seed), env.default_params)
        print(render(state, env.default_params, args.render))
        return 0
    rows = measure_policies(args.episodes, args.seed)
    if args.out:
        params = BunnyWorld().default_params
        record = dict(
            command="python -m experiments.diagnostics.bunny_policies "
            + " ".join(sys.argv[1:] if argv is None else argv),
            date_utc=datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            episodes=args.episodes,
            seed=args.seed,
            params={k: getattr(params, k) for k in PARAMS_RECORDED},
            flee_radius=FLEE_RADIUS,
            rows=rows,
        )
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with open(args.out, "w") as f:
            json.dump(record, f, indent=1, default=float)  # jax scalars among the params
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
