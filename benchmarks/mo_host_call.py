"""What the MO-Gymnasium host call costs: env-steps/s of the adapter alone vs a plain Python loop of the same games.

For each id and game count E: (a) the adapter (`envs.make("mo:<id>", num_envs=E)`) stepped by one
`jax.jit` of a `lax.scan` over `--steps` vector steps, random actions drawn inside the scan, one
`io_callback` per vector step (what training runs, without the learners); (b) the same E
MO-Gymnasium games stepped from a plain Python loop (`game.step`, `game.reset()` on a done,
numpy random actions), no JAX at all. Each is timed `--repeats` times after a warm-up; the table
gives medians (min-max) and the ratio (a) / (b).

    python benchmarks/mo_host_call.py                                 # resource-gathering, minecart; E = 1, 8, 32
    python benchmarks/mo_host_call.py --ids deep-sea-treasure-v0 --sizes 4 --steps 500
    python benchmarks/mo_host_call.py --record docs/benchmarks/mo_host_call-DATE.json --beside "nothing"

With `--record PATH` the raw numbers (every repeat's rate) are also written to a JSON record
(benchmarks/record.py), from which docs/benchmarks.md's table is generated.
"""

from __future__ import annotations

import argparse
import datetime
import platform
import statistics
import sys
import time
import warnings
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from anywhere in the repo

import envs  # noqa: E402
from benchmarks import record  # noqa: E402

COLUMNS = {
    "id": "MO-Gymnasium id",
    "method": "'adapter' (envs.make('mo:<id>', num_envs=E) in a jitted lax.scan, one io_callback per vector step) "
    "or 'python_loop' (the same E games stepped from plain Python, no JAX)",
    "games": "games per env (E), stepped together each vector step",
    "steps_per_call": "vector steps per timed call",
    "rates": "env-steps/s (E x vector steps / s) of each timed call, in order (the table: median, min-max)",
}


def adapter_rate(env_id: str, games: int, steps: int, repeats: int) -> list[float]:
    env, params = envs.make(f"mo:{env_id}", num_envs=games)

    def run(state, key):
        def body(carry, _):
            state, key, total = carry
            key, k_act = jax.random.split(key)
            actions = jax.random.randint(k_act, (games,), 0, env.num_actions)
            _, state, r, *_ = env.step(None, state, actions, params)
            return (state, key, total + r.sum()), None

        (state, key, total), _ = jax.lax.scan(body, (state, key, jnp.float32(0)), None, length=steps)
        return state, key, total

    run = jax.jit(run)
    _, state = env.reset(jax.random.PRNGKey(0), params)
    key = jax.random.PRNGKey(1)
    state, key, _ = jax.block_until_ready(run(state, key))  # compile and warm up
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        state, key, _ = jax.block_until_ready(run(state, key))
        rates.append(games * steps / (time.perf_counter() - start))
    env.close()
    return rates


def python_rate(env_id: str, games: int, steps: int, repeats: int) -> list[float]:
    import mo_gymnasium as mo

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pool = [mo.make(env_id) for _ in range(games)]
    for i, game in enumerate(pool):
        game.reset(seed=i)
    rng = np.random.default_rng(0)
    n = pool[0].action_space.n

    def run():
        for _ in range(steps):
            for game, a in zip(pool, rng.integers(0, n, games)):
                _, _, terminated, truncated, _ = game.step(int(a))
                if terminated or truncated:
                    game.reset()

    run()  # warm-up
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        rates.append(games * steps / (time.perf_counter() - start))
    for game in pool:
        game.close()
    return rates


def fmt(x: float) -> str:
    return f"{x / 1e6:.2f}M" if x >= 1e6 else f"{x / 1e3:.1f}k"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--ids", default="resource-gathering-v0,minecart-v0", help="comma-separated MO-Gymnasium ids")
    parser.add_argument("--sizes", default="1,8,32", help="games per env (E), comma-separated")
    parser.add_argument("--steps", type=int, default=1000, help="vector steps per timed call")
    parser.add_argument("--repeats", type=int, default=5)
    record.add_flags(parser)
    a = record.parse(parser)
    print(
        f"# {datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC, {platform.node()}, "
        f"jax {jax.__version__}, {jax.devices()[0]}; {a.steps} vector steps x {a.repeats} repeats"
    )
    print("| id | E | adapter (jit scan, one host call per vector step) | Python loop | adapter / loop |")
    print("|---|---:|---:|---:|---:|")
    raw = []
    for env_id in a.ids.split(","):
        for games in (int(s) for s in a.sizes.split(",")):
            jit, loop = adapter_rate(env_id, games, a.steps, a.repeats), python_rate(env_id, games, a.steps, a.repeats)
            mj, ml = statistics.median(jit), statistics.median(loop)
            for method, rates in (("adapter", jit), ("python_loop", loop)):
                raw.append({"id": env_id, "method": method, "games": games, "steps_per_call": a.steps, "rates": rates})
            print(
                f"| {env_id} | {games} | {fmt(mj)} ({fmt(min(jit))}-{fmt(max(jit))}) | {fmt(ml)} "
                f"({fmt(min(loop))}-{fmt(max(loop))}) | {mj / ml:.2f} |",
                flush=True,
            )
    if a.record:
        settings = {k: getattr(a, k) for k in ("ids", "sizes", "steps", "repeats")}
        record.write(
            a.record,
            name="mo_host_call",
            command=sys.argv,
            rows=raw,
            columns=COLUMNS,
            beside=a.beside,
            extra={"settings": settings},
        )


if __name__ == "__main__":
    main()
