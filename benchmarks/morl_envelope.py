"""MORL-Baselines' Envelope Q-learning (Yang et al. 2019) on an MO-Gymnasium env: the external anchor for our agents.

Trains `morl_baselines.multi_policy.envelope.Envelope` for `--steps` env steps (one weight vector sampled per
episode, as in the paper and the library), then plays the final agent greedily (`agent.eval(obs, w)`) on a fixed
preference grid and writes the mean vector returns, undiscounted and discounted at `--gamma`, to a JSON file. Our
own preference-conditioned agent is evaluated on the same grid, so the two can be compared point by point.

Why a separate virtual environment: this is not a dependency of gracias_jax. MORL-Baselines pulls in torch, wandb,
cvxpy, pycddlib and its own gymnasium/numpy versions, none of which belong in the project's environment. The script
imports nothing from this repository and is run with that venv's python, not the project's:

    python3.11 -m venv /tmp/morl && /tmp/morl/bin/pip install morl-baselines   # about 4 min; tested with 1.3.0
    /tmp/morl/bin/python benchmarks/morl_envelope.py --env deep-sea-treasure-v0 --seed 0 --steps 220000 \\
        --out /work/morl-runs/envelope-dst-convex-s0.json

Hyper-parameters are MORL-Baselines' own, not tuned by us: the constructor arguments of its minecart example,
examples/envelope_minecart.py in LucasAlegre/morl-baselines (the copy shipped in the morl-baselines 1.3.0 wheel,
site-packages/examples/envelope_minecart.py), which trains for 100,000 steps. Changes:
  * gamma = `--gamma` (default 0.99, the library's default and the one our agents train with; the example has 0.98);
  * the two schedules given in steps are scaled to keep the same fractions of the run: epsilon_decay_steps
    50,000 -> 0.5 * steps, homotopy_decay_steps 10,000 -> 0.1 * steps (both start after learning_starts, as in the
    library). initial_epsilon 1.0 and final_epsilon 0.05 are values, kept. learning_starts (100),
    target_net_update_freq (1000) and buffer_size (2e6) are fixed cadences/capacities, not run-length fractions, kept;
  * log = False (no wandb); seed = `--seed`; project_name/experiment_name (wandb labels) dropped; the example's
    MORecordEpisodeStatistics wrapper (episode statistics for wandb) is left out, it does not change training.
Constructor arguments the example leaves at the library defaults (num_sample_w, per, per_alpha, ...) are recorded in
the JSON too, read from the installed signature.

Determinism: torch, numpy's global RNG (the prioritised buffer samples with it), the agent's own generator, the
training env and its action space are all seeded from `--seed`; torch runs one thread. Test episode e of every
preference runs on a fresh env reset with seed `seed + 3000017 + e`. Training prints its step count and rate every
10,000 steps (a wrapper that only counts env steps).

Resuming (long runs): `--chunk-episodes K --checkpoint PATH` trains in calls of `Envelope.train` of at most K
episodes each and pickles the whole state after each call (the agent with its env, networks, optimiser and replay
buffer; torch's, numpy's and Python's global RNG states; the env's and its action space's generators, kept apart
because MO-Gymnasium's envs pickle by their constructor arguments (EzPickle) and come back unseeded; the seconds
trained so far). A run started again with the
same arguments resumes from that file, and an interrupted run then ends bit for bit where an uninterrupted one with
the same K does (`q_net_sha256` in the JSON; `--stop-after-chunks` stops a run on purpose to check it). The JSON's
`resumed_at_steps` lists the step of every resume (the checkpoint carries the list). Chunks are
not free of effect: each new `train` call resets the env and draws a new weight, as the library does at every
call, so K is part of the protocol and is recorded; K = 0 (the default) is one call, as the runs before this option.

Preference grid: 2 objectives: the 11 weights (1, 0), (0.9, 0.1), ..., (0, 1); 3 or more: every simplex point whose
entries are multiples of 1/5, in descending lexicographic order (first weight falling).
"""

from __future__ import annotations

import argparse
import datetime
import hashlib
import inspect
import json
import os
import pickle
import platform
import random
import shlex
import sys
import time
from importlib.metadata import version
from pathlib import Path
from typing import Any

import gymnasium as gym
import mo_gymnasium as mo_gym
import numpy as np
import torch
from morl_baselines.multi_policy.envelope.envelope import Envelope

EXAMPLE_RUN_STEPS = 100_000  # total_timesteps of examples/envelope_minecart.py
EVAL_SEED_OFFSET = 3_000_017
HYPERPARAMETERS_SOURCE = {
    "repo": "LucasAlegre/morl-baselines",
    "path": "examples/envelope_minecart.py",
    "version": "morl-baselines 1.3.0 (the copy shipped in its wheel as site-packages/examples/envelope_minecart.py)",
    "copied": "every Envelope constructor argument of the example",
    "changed": {
        "gamma": "0.98 in the example -> --gamma (default 0.99, MORL-Baselines' default and our agents')",
        "epsilon_decay_steps": "50000 of a 100000-step run -> round(0.5 * steps), the same fraction of the run",
        "homotopy_decay_steps": "10000 of a 100000-step run -> round(0.1 * steps), the same fraction of the run",
        "log": "True in the example -> False (no wandb)",
        "seed": "not set in the example -> --seed",
    },
    "kept_unscaled": "initial_epsilon, final_epsilon (values); learning_starts, target_net_update_freq, buffer_size "
    "(fixed cadences/capacities, not fractions of the run)",
    "library_defaults": "constructor arguments the example does not pass, read from the installed signature",
}


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="deep-sea-treasure-v0", help="any MO-Gymnasium env id")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--steps", type=int, default=220_000, help="total env steps of training")
    parser.add_argument("--out", type=Path, required=True, help="JSON file to write")
    parser.add_argument("--test-episodes", type=int, default=10, help="greedy episodes per preference")
    parser.add_argument("--gamma", type=float, default=0.99)
    parser.add_argument(
        "--chunk-episodes", type=int, default=0, help="train in calls of at most this many episodes (0: one call)"
    )
    parser.add_argument("--checkpoint", type=Path, help="state file written after each chunk; resumed from if present")
    parser.add_argument("--stop-after-chunks", type=int, default=0, help="exit after this many chunks (resume check)")
    args = parser.parse_args(argv)
    if args.chunk_episodes < 0:
        parser.error("--chunk-episodes must be 0 (one train call) or positive")
    if args.checkpoint is not None and args.chunk_episodes == 0:
        parser.error(
            "--checkpoint needs --chunk-episodes K > 0: with one train call there is nothing to resume between"
        )
    if args.stop_after_chunks and args.checkpoint is None:
        parser.error("--stop-after-chunks needs --checkpoint (a stopped run resumes from it)")
    return args


def example_hyperparameters(steps: int, gamma: float) -> dict[str, Any]:
    """The minecart example's Envelope arguments, with the run-length dependent ones scaled to `steps`."""
    return {
        "max_grad_norm": 0.1,
        "learning_rate": 3e-4,
        "gamma": gamma,
        "batch_size": 64,
        "net_arch": [256, 256, 256, 256],
        "buffer_size": int(2e6),
        "initial_epsilon": 1.0,
        "final_epsilon": 0.05,
        "epsilon_decay_steps": max(1, round(steps * 50_000 / EXAMPLE_RUN_STEPS)),
        "initial_homotopy_lambda": 0.0,
        "final_homotopy_lambda": 1.0,
        "homotopy_decay_steps": max(1, round(steps * 10_000 / EXAMPLE_RUN_STEPS)),
        "learning_starts": 100,
        "envelope": True,
        "gradient_updates": 1,
        "target_net_update_freq": 1000,
        "tau": 1,
    }


def library_defaults(passed: dict[str, Any]) -> dict[str, Any]:
    """Envelope's default constructor arguments that `passed` leaves alone (logging/device plumbing excluded)."""
    skip = {"self", "env", "project_name", "experiment_name", "wandb_entity", "group", "log", "seed", "device"}
    params = inspect.signature(Envelope.__init__).parameters
    return {name: p.default for name, p in params.items() if name not in skip and name not in passed}


def preference_grid(num_objectives: int) -> list[list[float]]:
    """11 evenly spaced weights for 2 objectives; the simplex at step 1/5 for more; first weight falling."""
    divisions = 10 if num_objectives == 2 else 5

    def compositions(total: int, parts: int) -> list[list[int]]:
        if parts == 1:
            return [[total]]
        return [[first, *rest] for first in range(total, -1, -1) for rest in compositions(total - first, parts - 1)]

    return [[k / divisions for k in c] for c in compositions(divisions, num_objectives)]


def seed_everything(seed: int) -> None:
    torch.manual_seed(seed)
    np.random.seed(seed)  # the prioritised replay buffer samples with numpy's global RNG
    torch.set_num_threads(1)


class ProgressPrinter(gym.Wrapper):
    """Prints the step count and rate every `every` env steps (Envelope.train with log=False prints nothing)."""

    def __init__(self, env: gym.Env, total: int, every: int = 10_000) -> None:
        super().__init__(env)
        self.total, self.every, self.count = total, every, 0
        self.restart_clock()

    def restart_clock(self) -> None:
        """Rates count from here (a resumed run's clock starts in its own process)."""
        self.start, self.start_count = time.perf_counter(), self.count

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        self.count += 1
        if self.count % self.every == 0:
            elapsed = time.perf_counter() - self.start
            rate = (self.count - self.start_count) / elapsed
            print(f"step {self.count}/{self.total}, {elapsed:.0f} s, {rate:.1f} steps/s", flush=True)
        return self.env.step(action)


def make_train_env(env_id: str, seed: int, steps: int) -> gym.Env:
    """The training env, its RNG and its action space (sampled for exploration) seeded from `seed`."""
    env = ProgressPrinter(mo_gym.make(env_id), total=steps)
    env.reset(seed=seed)  # Envelope.train resets without a seed: the env's generator carries on from this one
    env.action_space.seed(seed)
    return env


def train(agent: Envelope, steps: int, episodes: int | None = None) -> float:
    """Seconds of one `train` call up to `steps` env steps in all (or `episodes` more episodes, if given first).

    Weights are sampled per episode; no evaluation during training."""
    start = time.perf_counter()
    agent.train(
        total_timesteps=steps - int(agent.global_step),
        total_episodes=episodes,
        weight=None,
        eval_env=None,
        reset_num_timesteps=False,
        reset_learning_starts=False,
    )
    return time.perf_counter() - start


RESUME_KEYS = ("env", "seed", "steps", "gamma", "chunk_episodes")


def env_generators(env: gym.Env) -> dict[str, Any]:
    """The bit-generator states of the env's and its action space's RNGs (pickling the env drops them)."""
    return {
        "env": env.unwrapped.np_random.bit_generator.state,
        "action_space": env.action_space.np_random.bit_generator.state,
    }


def restore_env_generators(env: gym.Env, states: dict[str, Any]) -> None:
    for owner, name in ((env.unwrapped, "env"), (env.action_space, "action_space")):
        generator = np.random.Generator(np.random.PCG64())
        generator.bit_generator.state = states[name]  # refuses a state of another bit generator
        owner._np_random = generator


def save_state(
    path: Path,
    agent: Envelope,
    args: argparse.Namespace,
    train_s: float,
    chunks: int,
    started: str,
    resumed_at: list[int],
) -> None:
    """Everything a resumed run needs to go on bit for bit (and the steps it was resumed at), written atomically."""
    state = {
        "args": {key: getattr(args, key) for key in RESUME_KEYS},
        "agent": agent,
        "rng": {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate()},
        "env_rng": env_generators(agent.env),
        "train_seconds": train_s,
        "chunks": chunks,
        "started": started,
        "resumed_at_steps": resumed_at,
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("wb") as f:
        pickle.dump(state, f, protocol=pickle.HIGHEST_PROTOCOL)
    os.replace(tmp, path)


def load_state(path: Path, args: argparse.Namespace) -> dict[str, Any]:
    """The saved state, refused if it was written by a run with other arguments."""
    with path.open("rb") as f:
        state = pickle.load(f)
    wanted = {key: getattr(args, key) for key in RESUME_KEYS}
    if state["args"] != wanted:
        raise SystemExit(
            f"{path} was written by a run with {state['args']}, not {wanted}: "
            "resume with the same arguments, or pass another --checkpoint to start afresh"
        )
    torch.set_rng_state(state["rng"]["torch"])
    np.random.set_state(state["rng"]["numpy"])
    random.setstate(state["rng"]["python"])
    restore_env_generators(state["agent"].env, state["env_rng"])
    state["agent"].env.restart_clock()
    return state


def q_net_sha256(agent: Envelope) -> str:
    """A fingerprint of the trained network's weights (resumed and uninterrupted runs must agree)."""
    digest = hashlib.sha256()
    for name, tensor in agent.q_net.state_dict().items():
        digest.update(name.encode())
        digest.update(tensor.detach().cpu().numpy().tobytes())
    return digest.hexdigest()


def play_episode(agent: Envelope, env_id: str, w: np.ndarray, seed: int, gamma: float) -> tuple[np.ndarray, np.ndarray]:
    """(return, discounted return) of one greedy episode on a fresh env, to termination or the env's time limit."""
    env = mo_gym.make(env_id)
    obs, _ = env.reset(seed=seed)
    ret = np.zeros(len(w), dtype=np.float64)
    disc_ret = np.zeros(len(w), dtype=np.float64)
    discount = 1.0
    done = False
    while not done:
        obs, reward, terminated, truncated, _ = env.step(agent.eval(obs, w))
        ret += reward
        disc_ret += discount * np.asarray(reward, dtype=np.float64)
        discount *= gamma
        done = terminated or truncated
    env.close()
    return ret, disc_ret


def evaluate(
    agent: Envelope, env_id: str, prefs: list[list[float]], seed: int, episodes: int, gamma: float
) -> tuple[list[list[float]], list[list[float]], float]:
    """(mean returns, mean discounted returns, seconds) per preference, `episodes` greedy episodes each."""
    start = time.perf_counter()
    returns, discounted = [], []
    for pref in prefs:
        w = np.asarray(pref, dtype=np.float32)
        runs = [play_episode(agent, env_id, w, seed + EVAL_SEED_OFFSET + e, gamma) for e in range(episodes)]
        returns.append(np.mean([r for r, _ in runs], axis=0).tolist())
        discounted.append(np.mean([d for _, d in runs], axis=0).tolist())
    return returns, discounted, time.perf_counter() - start


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def environment_info() -> dict[str, Any]:
    return {
        "morl_baselines": version("morl-baselines"),
        "torch": torch.__version__,
        "mo_gymnasium": version("mo-gymnasium"),
        "gymnasium": version("gymnasium"),
        "numpy": np.__version__,
        "python": platform.python_version(),
        "python_executable": sys.executable,
        "platform_processor": platform.processor(),
        "cpu_model": cpu_model(),
        "torch_threads": torch.get_num_threads(),
    }


def write_json_atomically(path: Path, record: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(record, indent=2) + "\n")
    os.replace(tmp, path)


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    started = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    seed_everything(args.seed)
    hyperparameters = example_hyperparameters(args.steps, args.gamma)
    defaults = library_defaults(hyperparameters)
    train_s, chunks, resumed_at = 0.0, 0, []
    if args.checkpoint is not None and args.checkpoint.exists():
        state = load_state(args.checkpoint, args)
        agent, train_s, chunks, started = state["agent"], state["train_seconds"], state["chunks"], state["started"]
        if "resumed_at_steps" not in state:
            raise SystemExit(
                f"{args.checkpoint} was written before checkpoints kept their resume history: finish the run with "
                "the code that started it (its JSON then lists only its last resume), or start afresh"
            )
        resumed_at = [*state["resumed_at_steps"], int(agent.global_step)]
        print(f"resumed from {args.checkpoint} at step {agent.global_step} (chunk {chunks})", flush=True)
    else:
        env = make_train_env(args.env, args.seed, args.steps)
        agent = Envelope(env, **hyperparameters, log=False, seed=args.seed)
    prefs = preference_grid(agent.reward_dim)
    print(f"Envelope on {args.env}, seed {args.seed}, {args.steps} steps, device {agent.device}", flush=True)

    if args.chunk_episodes == 0:
        train_s = train(agent, args.steps)
    while agent.global_step < args.steps:
        train_s += train(agent, args.steps, args.chunk_episodes)
        chunks += 1
        if args.checkpoint is not None:
            save_state(args.checkpoint, agent, args, train_s, chunks, started, resumed_at)
        if chunks == args.stop_after_chunks and agent.global_step < args.steps:
            print(f"stopped after chunk {chunks} at step {agent.global_step} (--stop-after-chunks)", flush=True)
            return
    steps = int(agent.global_step)
    print(f"trained {steps} steps in {train_s:.1f} s ({steps / train_s:.1f} steps/s)", flush=True)
    returns, discounted, eval_s = evaluate(agent, args.env, prefs, args.seed, args.test_episodes, args.gamma)
    print(f"evaluated {len(prefs)} preferences x {args.test_episodes} episodes in {eval_s:.1f} s", flush=True)

    record = {
        "algorithm": "Envelope Q-learning (MORL-Baselines)",
        "env": args.env,
        "seed": args.seed,
        "steps": steps,
        "gamma": args.gamma,
        "test_episodes": args.test_episodes,
        "eval_seeds": f"seed + {EVAL_SEED_OFFSET} + episode, a fresh env per episode",
        "preferences": prefs,
        "returns": returns,
        "discounted_returns": discounted,
        "train_seconds": train_s,
        "eval_seconds": eval_s,
        "env_steps_per_second": steps / train_s,
        "chunk_episodes": args.chunk_episodes,
        "resumed_at_steps": resumed_at,
        "q_net_sha256": q_net_sha256(agent),
        "hyperparameters": {**hyperparameters, **defaults, "log": False, "seed": args.seed},
        "hyperparameters_library_defaults": sorted(defaults),
        "hyperparameters_source": HYPERPARAMETERS_SOURCE,
        "device": str(agent.device),
        "versions": environment_info(),
        "command": shlex.join([sys.executable, *sys.argv]),
        "date_utc": started,
    }
    write_json_atomically(args.out, record)
    print(f"wrote {args.out}", flush=True)


if __name__ == "__main__":
    main()
