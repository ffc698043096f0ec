"""Small fixed training runs whose metrics and final learners are pinned bit for bit.

`tests/data/references/<cpu>.json` holds, for every agent on Racetrack and Bunny World, for short
Qbert runs and for host-stepped runs (MO-Gymnasium, Qbert on RAM: recorded in issue 37, before their
domains were rebuilt on `envs.host_env`), the per-epoch metrics (float32 values, exactly) and a SHA-256 of the
final learners (parameters, targets, optimiser states). First recorded on the trainers before
the vector and Qbert trainers became one (issue 16); recorded once more when every domain took
one key layout, one epsilon convention and one loss division (issue 22 item 4: Qbert's and the
host games' random streams changed then). A refactor of the trainer that changes any number, even
in the last bit, fails `tests/test_references.py`.

    python -m tests.trainer_references --write          # record (only on purpose: say why)
    python -m tests.trainer_references                  # compare every run (about 5 minutes)
    python -m tests.trainer_references --only racetrack/gmq qbert/gracias
    python -m tests.trainer_references --only mo/gracias qbert_ram/gmq   # the host family (issue 37)

The numbers hold for one device, this jax version and one kind of CPU: XLA:CPU's float rounding
depends on the CPU's vector extensions (FMA, AVX-512: the 2026-12-15 file did not hold on an AMD
EPYC without AVX-512, even for the commit that recorded it). So each CPU has its own files under
tests/data/references/, named by `cpu_fingerprint()`; on a CPU with none the tests that pin these
numbers skip, saying so (record them at a commit whose numbers you trust, then refactor).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import sys
from typing import Any

import jax
import numpy as np


def cpu_fingerprint() -> str:
    """The CPU's model name and the vector extensions that change XLA:CPU's float rounding."""
    model, flags = "", set()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                key, _, value = line.partition(":")
                if key.strip() == "model name" and not model:
                    model = value.strip()
                elif key.strip() == "flags" and not flags:
                    flags = set(value.split())
    except OSError:
        pass
    import platform

    extensions = [x for x in ("avx512f", "avx2", "fma") if x in flags]
    return f"{model or platform.processor() or platform.machine()} [{' '.join(extensions) or 'no avx2'}]"


_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", "references")
_SLUG = re.sub(r"[^A-Za-z0-9]+", "-", cpu_fingerprint()).strip("-").lower()
PATH = os.path.join(_DIR, f"{_SLUG}.json")  # this CPU's trainer references
VECTOR_AGENTS = ("gracias", "gmq", "arbiq", "ddqn", "solo")
VECTOR_DOMAINS = ("racetrack", "bunny_world")
# 2 epochs of 200 steps, learning from step 50, test episodes cut at 50 steps by the env itself.
VECTOR_CONFIG = dict(
    num_epochs=2,
    train_steps_per_epoch=200,
    learning_starts=50,
    buffer_size=500,
    test_episodes=2,
    epsilon_decay_steps=300,
    target_update_period=20,
)
VECTOR_ENV = dict(max_steps_in_episode=50)
# tests/test_qbert_train.py's fused DDQN run and the smoke run's sizes (without the kill and resume).
QBERT_RUNS = {
    "ddqn": dict(
        num_envs=2,
        max_test_steps=20,
        test_games=2,
        config=dict(
            agent="ddqn",
            num_epochs=2,
            train_steps_per_epoch=60,
            test_episodes=2,
            buffer_size=64,
            batch_size=4,
            learning_starts=90,
            target_update_period=5,
        ),
    ),
    "gracias": dict(
        num_envs=4,
        max_test_steps=30,
        test_games=2,
        config=dict(
            agent="gracias",
            num_epochs=3,
            train_steps_per_epoch=1000,
            test_episodes=2,
            buffer_size=2000,
            batch_size=8,
            learning_starts=2900,
            epsilon_decay_steps=1000,
            target_update_period=50,
        ),
    ),
}
# The host family (games stepped by an io_callback, `gracias_jax.families.host`): one tiny run per domain, on
# setting 2 (one module's reward scaled) so that the module rewards' plumbing is pinned too. resource-gathering's
# enemies draw from each game's RNG, so the reset seeds are pinned as well; Qbert's agent is GM-Q, whose
# epsilon-greedy actions score cubes in so short a run (GRACIAS's near-constant untrained w hops off the pyramid).
HOST_RUNS = {
    "mo/gracias": dict(
        env="mo:resource-gathering-v0",
        setting=2,
        num_envs=2,
        test_games=2,
        env_kwargs={},
        config=dict(
            agent="gracias",
            num_epochs=2,
            train_steps_per_epoch=200,
            learning_starts=40,
            buffer_size=400,
            batch_size=8,
            test_episodes=2,
            epsilon_decay_steps=300,
            target_update_period=20,
        ),
    ),
    "qbert_ram/gmq": dict(
        env="qbert_ram",
        setting=2,
        num_envs=2,
        test_games=2,
        env_kwargs=dict(max_episode_frames=800),
        config=dict(
            agent="gmq",
            num_epochs=2,
            train_steps_per_epoch=400,
            learning_starts=40,
            buffer_size=800,
            batch_size=8,
            test_episodes=2,
            epsilon_decay_steps=2000,
            target_update_period=20,
        ),
    ),
}


def checksum(tree: Any) -> str:
    """SHA-256 over every leaf's bytes, in tree order: equal only for bit-identical trees."""
    digest = hashlib.sha256()
    for leaf in jax.tree.leaves(jax.device_get(tree)):
        leaf = np.asarray(leaf)
        digest.update(str((leaf.dtype, leaf.shape)).encode())
        digest.update(np.ascontiguousarray(leaf).tobytes())
    return digest.hexdigest()


def record(learners: Any, metrics: dict[str, Any]) -> dict[str, Any]:
    """The JSON form of one run: metrics as nested lists of floats (float32 values are exact in float64)."""
    metrics = jax.device_get(metrics)
    return dict(
        metrics={k: np.asarray(v, np.float64).tolist() for k, v in sorted(metrics.items())}, learners=checksum(learners)
    )


SMOKE_PATH = os.path.join(_DIR, f"{_SLUG}-qbert_smoke.json")


def usable_cores() -> int:
    """The cores this process may run on (a `taskset` or a container's cpuset makes them fewer than the machine's)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def require_cores(record: dict[str, Any]) -> None:
    """Skip the calling test where the reference was recorded with another number of usable cores. XLA:CPU
    splits work by the cores it may use, and the Qbert runs' numbers follow: on the two-core AMD EPYC that
    recorded them they fail pinned to one core (`taskset -c 0`) and pass unpinned (measured 2026-12-25).
    A record without "cores" (recorded before the field) is compared as before."""
    import pytest

    cores = record.get("cores")
    if cores is not None and cores != usable_cores():
        pytest.skip(
            f"the reference was recorded with {cores} usable cores, this process may use {usable_cores()} "
            "(taskset or a cpuset); its numbers hold for that many only"
        )


def require(path: str = PATH) -> None:
    """Skip the calling test when no reference was recorded on this CPU (they hold per CPU)."""
    import pytest

    if not os.path.exists(path):
        pytest.skip(
            f"no reference recorded on this CPU ({cpu_fingerprint()}): {os.path.relpath(path)}; "
            "record one with `python -m tests.trainer_references --write` at a trusted commit"
        )


NOT_PINNED = ("agent", "wall_s")  # the smoke rows' columns that are not numbers of the run


def smoke_record(rows: list[dict[str, Any]], learners: Any) -> dict[str, Any]:
    """The JSON form of tests/test_qbert_train.py's smoke sweep: its metrics.csv rows (without the wall
    time) and a checksum of its final learners."""
    metrics = {k: [float(r[k]) for r in rows] for k in rows[0] if k not in NOT_PINNED}
    return dict(metrics=metrics, learners=checksum(learners))


def vector_run(domain: str, agent: str) -> dict[str, Any]:
    import envs
    import gracias_jax as gj

    env, params = envs.make(domain, **VECTOR_ENV)
    config = gj.make_config(agent=agent, **VECTOR_CONFIG)
    learners, metrics = jax.jit(gj.make_trainer(config, env).train)(jax.random.PRNGKey(0), params)
    return record(learners, metrics)


def qbert_run(name: str) -> dict[str, Any]:
    import envs
    import gracias_jax as gj
    from envs.qbert import QBERT_CONFIG

    spec = QBERT_RUNS[name]
    env, params = envs.make("qbert", num_envs=spec["num_envs"], num_threads=1)
    test_env, _ = envs.make("qbert", num_envs=spec["test_games"], num_threads=1)
    config = (
        gj.make_config(**{**QBERT_CONFIG, **spec["config"]}) if name == "gracias" else gj.make_config(**spec["config"])
    )
    train = jax.jit(
        gj.make_trainer(config, env, test_env=test_env, max_test_steps=spec["max_test_steps"], verbose=False).train
    )
    learners, metrics = train(jax.random.PRNGKey(0), params)
    env.close()
    test_env.close()
    return record(learners, metrics)


def host_run(name: str) -> dict[str, Any]:
    """One of `HOST_RUNS`: its domain's PROTOCOL config under the run's own, test games on a second env."""
    import envs
    import gracias_jax as gj

    spec = HOST_RUNS[name]
    env, _ = envs.make(spec["env"], num_envs=spec["num_envs"], **spec["env_kwargs"])
    test_env, _ = envs.make(spec["env"], num_envs=spec["test_games"], **spec["env_kwargs"])
    params = envs.reward_settings(spec["env"], spec["setting"])
    config = gj.make_config(**{**envs.protocol(spec["env"]).config, **spec["config"]})
    train = jax.jit(gj.make_trainer(config, env, test_env=test_env).train)
    learners, metrics = train(jax.random.PRNGKey(0), params)
    env.close()
    test_env.close()
    return record(learners, metrics)


RUNS = (
    [f"{d}/{a}" for d in VECTOR_DOMAINS for a in VECTOR_AGENTS]
    + [f"qbert/{name}" for name in QBERT_RUNS]
    + list(HOST_RUNS)
)


def run(name: str) -> dict[str, Any]:
    if name in HOST_RUNS:
        return host_run(name)
    domain, agent = name.split("/")
    return qbert_run(agent) if domain == "qbert" else vector_run(domain, agent)


def load() -> dict[str, Any]:
    with open(PATH) as f:
        return json.load(f)


def differences(expected: dict[str, Any], got: dict[str, Any]) -> list[str]:
    """What differs between two recorded runs (empty when bit-identical)."""
    problems = []
    missing = sorted(set(expected["metrics"]) - set(got["metrics"]))  # metrics added since are not compared
    if missing:
        problems.append(f"metrics {missing} are no longer reported")
    for name in sorted(set(expected["metrics"]) & set(got["metrics"])):
        a = np.asarray(expected["metrics"][name], np.float32)
        b = np.asarray(got["metrics"][name], np.float32)
        if a.shape != b.shape or not np.array_equal(a, b, equal_nan=True):
            problems.append(f"{name}: {a.tolist()} != {b.tolist()}")
    if expected["learners"] != got["learners"]:
        problems.append("final learners differ (checksum)")
    return problems


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help="record the references (overwrites the file)")
    parser.add_argument("--only", nargs="+", choices=RUNS, help="compare these runs alone")
    args = parser.parse_args(argv)
    if args.write and args.only:
        parser.error("--write records every run")
    runs = {name: run(name) for name in args.only or RUNS}
    if args.write:
        os.makedirs(os.path.dirname(PATH), exist_ok=True)
        with open(PATH, "w") as f:
            json.dump(
                dict(
                    cpu=cpu_fingerprint(),
                    jax=jax.__version__,
                    devices=jax.device_count(),
                    cores=usable_cores(),
                    platform=jax.devices()[0].platform,
                    vector_config=VECTOR_CONFIG,
                    vector_env=VECTOR_ENV,
                    qbert_runs=QBERT_RUNS,
                    host_runs=HOST_RUNS,
                    runs=runs,
                ),
                f,
                indent=1,
            )
        print(f"wrote {len(runs)} runs to {PATH}")
        return 0
    failed = 0
    recorded = load()["runs"]
    for name, got in runs.items():
        if name not in recorded:
            print(f"{name}: not recorded on this CPU ({os.path.relpath(PATH)})")
            failed += 1
            continue
        problems = differences(recorded[name], got)
        print(f"{name}: {'identical' if not problems else 'DIFFERENT'}")
        for p in problems:
            print(f"  {p}")
        failed += bool(problems)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
