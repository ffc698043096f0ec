"""The replay's bytes of one run on an env that offers compact observations (`gracias_jax.replay.flat`), against
the float32 views the ring kept before (issue 39), laid out by `jax.eval_shape` (nothing is allocated).

    python -m benchmarks.replay_memory                            # GRACIAS on qbert_ram at RAM_CONFIG's buffer
    python -m benchmarks.replay_memory --agent ddqn --observation bits --buffer-size 50000

"Compact" is the memory of the trainer's own `init` (what a checkpoint saves of the replay), "float32 views"
the same agent's `FlatReplay(..., keep_compact=False)`. Prints a markdown table of every stored field.
"""

from __future__ import annotations

import argparse
from typing import Any

import jax
import numpy as np


def field_bytes(memory: Any) -> dict[str, int]:
    """Bytes of each stored field of a flat ring (its `data` dict), shapes and dtypes only."""
    return {name: int(np.prod(x.shape)) * np.dtype(x.dtype).itemsize for name, x in memory.data.items()}


def replays(agent: str, observation: str, buffer_size: int | None = None) -> tuple[Any, Any]:
    """(the compact memory of `make_trainer(...).init`, the float32-views memory of the same agent), as shapes."""
    import envs
    import gracias_jax as gj
    from envs.qbert_ram import RAM_CONFIG
    from gracias_jax.replay.flat import FlatReplay

    env, params = envs.make("qbert_ram", num_envs=4, observation=observation)
    test_env, _ = envs.make("qbert_ram", num_envs=1, observation=observation)
    overrides = {"agent": agent} | ({} if buffer_size is None else {"buffer_size": buffer_size})
    config = gj.make_config(**{**RAM_CONFIG, **overrides})
    trainer = gj.make_trainer(config, env, test_env=test_env)
    compact = jax.eval_shape(trainer.init, jax.random.PRNGKey(0), params).memory
    first_obs, _ = jax.eval_shape(env.reset, jax.random.PRNGKey(0), params)
    float32_views = FlatReplay(trainer.agent, config.buffer_size, batched=True, keep_compact=False)
    views = jax.eval_shape(float32_views.init, first_obs)
    env.close()
    test_env.close()
    return compact, views


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--agent", default="gracias")
    parser.add_argument("--observation", default="bytes", choices=("bytes", "bits"))
    parser.add_argument("--buffer-size", type=int, default=None, help="default: RAM_CONFIG's (200k)")
    args = parser.parse_args()
    compact, views = (field_bytes(m) for m in replays(args.agent, args.observation, args.buffer_size))
    print(f"{args.agent} on qbert_ram ({args.observation}), the replay's fields in MB (1e6 bytes):\n")
    print("| field | float32 views | compact |\n|---|---:|---:|")
    for name in sorted(set(compact) | set(views)):
        cells = [f"{d[name] / 1e6:.1f}" if name in d else "" for d in (views, compact)]
        print(f"| {name} | {cells[0]} | {cells[1]} |")
    before, after = sum(views.values()), sum(compact.values())
    print(f"| **total** | **{before / 1e6:.1f}** | **{after / 1e6:.1f}** |\n")
    print(f"{before / after:.1f}x less replay memory ({before:,} -> {after:,} bytes)")


if __name__ == "__main__":
    main()
