"""What a GPI-LS anchor would cost: MORL-Baselines' GPI-LS training steps timed against its Envelope's, in one process.

The anchor of issue 38 is MORL-Baselines' Envelope (benchmarks/morl_envelope.py). GPI-LS (Alegre et al. 2023) is in
the same library and installs in the same venv; this script measures what one env step of its training costs
beside one of Envelope's, so that the docs can say from a measurement, not a guess, what running it would take.
Run it with that venv's python (benchmarks/morl_envelope.py says how to make it):

    /tmp/morl/bin/python benchmarks/morl_gpils_cost.py
    /tmp/morl/bin/python benchmarks/morl_gpils_cost.py \\
        --record docs/benchmarks/morl_gpils_cost-DATE.json --beside "nothing"

Agents, each built once on its own `--env` (seed 0, one torch thread, no logging):
- `envelope`: the anchor as it runs, `morl_envelope.example_hyperparameters(--budget, gamma)`;
- `gpi-ls, gradient_updates=G` for each G of `--gradient-updates`: the library's `GPILS` (GPI-PD with its dynamics
  model off) with the constructor arguments of its examples/gpi_pd_minecart.py, gamma ours and the epsilon schedule
  scaled as morl_envelope.py scales Envelope's. One argument is not the example's: it passes `per=gpi_pd`, False
  for GPI-LS, and with `per=False` GPI-PD's update fails in morl-baselines 1.3.0 (`ReplayBuffer.sample` returns six
  arrays where `GPIPD.update` unpacks five: "too many values to unpack"), so `per` stays at GPILS's default, True
  (prioritised replay, `alpha_per` and `min_priority` as the example's).
  The example leaves `gradient_updates` to its caller; the library's default is 20. Each update repeats its
  minibatch once per weight of the support beyond one (`GPIPD.update`), so the support is part of the cost: here
  the objectives' corner weights, GPI-LS's support in its first iteration.

Protocol: each agent trains `--warm` env steps first (past GPI-PD's `dynamics_rollout_starts`, 5,000 by default:
before it, GPIPD.update takes one minibatch whatever `gradient_updates` is), then `--repeats` windows of `--timed`
env steps each, the agents in rotated order per repeat; a window's seconds are its training call's. Only training
steps are timed: GPI-LS's weight selection between iterations (linear programs over the corner weights) and its
policy evaluations are left out, so a full GPI-LS run costs at least what is measured here.

With `--record PATH --beside TEXT` the raw seconds of every window go to a JSON record (benchmarks/record.py), from
which docs/results.md computes its sentence on GPI-LS.
"""

from __future__ import annotations

import argparse
import sys
import time
from importlib.metadata import version
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # `benchmarks` from anywhere in the repo

import mo_gymnasium as mo_gym  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from morl_baselines.multi_policy.envelope.envelope import Envelope  # noqa: E402
from morl_baselines.multi_policy.gpi_pd.gpi_pd import GPILS  # noqa: E402

from benchmarks import morl_envelope, record  # noqa: E402

GPI_EXAMPLE_RUN_STEPS = 150_000  # examples/gpi_pd_minecart.py: total_timesteps = 15 * timesteps_per_iter (10,000)
COLUMNS = {
    "agent": "'envelope' or 'gpi-ls'",
    "gradient_updates": "minibatches per env step once past the warm-up (Envelope: its gradient_updates)",
    "warm_steps": "env steps trained before the first timed window",
    "timed_steps": "env steps per timed window",
    "seconds": "seconds of each timed window's training call, in repeat order",
}


def gpi_ls_hyperparameters(budget: int, gamma: float, gradient_updates: int) -> dict[str, Any]:
    """examples/gpi_pd_minecart.py's GPIPD arguments for GPI-LS (the dynamics ones dropped: GPILS sets dyna=False;
    `per` left at GPILS's default, the module docstring says why), gamma ours, epsilon_decay_steps scaled to `budget`
    as morl_envelope scales Envelope's."""
    return {
        "num_nets": 2,
        "max_grad_norm": None,
        "learning_rate": 3e-4,
        "gamma": gamma,
        "batch_size": 128,
        "net_arch": [256, 256, 256, 256],
        "buffer_size": int(2e5),
        "initial_epsilon": 1.0,
        "final_epsilon": 0.05,
        "epsilon_decay_steps": max(1, round(budget * 50_000 / GPI_EXAMPLE_RUN_STEPS)),
        "learning_starts": 100,
        "alpha_per": 0.6,
        "min_priority": 0.01,
        "use_gpi": True,
        "gradient_updates": gradient_updates,
        "target_net_update_freq": 200,
        "tau": 1,
    }


class Trainer:
    """One agent and how to train it `n` more env steps (its own `train` call), timed."""

    def __init__(self, name: str, env_id: str, gamma: float, budget: int, gradient_updates: int) -> None:
        self.name, self.gradient_updates = name, gradient_updates
        env = mo_gym.make(env_id)
        env.reset(seed=0)
        env.action_space.seed(0)
        if name == "envelope":
            self.agent = Envelope(env, **morl_envelope.example_hyperparameters(budget, gamma), log=False, seed=0)
        else:
            self.agent = GPILS(env, **gpi_ls_hyperparameters(budget, gamma, gradient_updates), log=False, seed=0)
            dims = self.agent.reward_dim
            self.support = [np.eye(dims, dtype=np.float32)[i] for i in range(dims)]

    def train(self, n: int) -> float:
        start = time.perf_counter()
        if self.name == "envelope":
            morl_envelope.train(self.agent, int(self.agent.global_step) + n)
        else:
            w = self.support[int(self.agent.global_step) % len(self.support)]
            self.agent.train_iteration(
                total_timesteps=n, weight=w, weight_support=self.support, reset_num_timesteps=False
            )
        return time.perf_counter() - start


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="deep-sea-treasure-v0", help="any MO-Gymnasium env id")
    parser.add_argument("--gamma", type=float, default=0.99)
    parser.add_argument("--budget", type=int, default=220_000, help="env steps of the run the schedules are scaled to")
    parser.add_argument("--gradient-updates", default="20,1", help="GPI-LS variants (comma-separated)")
    parser.add_argument("--warm", type=int, default=5_100)
    parser.add_argument("--timed", type=int, default=300)
    parser.add_argument("--repeats", type=int, default=3)
    record.add_flags(parser)
    args = record.parse(parser, argv)
    morl_envelope.seed_everything(0)  # torch one thread, as the anchor runs
    variants = [("envelope", 1)] + [("gpi-ls", int(g)) for g in args.gradient_updates.split(",")]
    trainers = [Trainer(name, args.env, args.gamma, args.budget, g) for name, g in variants]
    for t in trainers:
        t.train(args.warm)
        print(f"{t.name} (gradient_updates={t.gradient_updates}): warmed up {args.warm} env steps", flush=True)
    seconds: dict[int, list[float]] = {i: [] for i in range(len(trainers))}
    for r in range(args.repeats):
        for i in [(r + k) % len(trainers) for k in range(len(trainers))]:
            seconds[i].append(trainers[i].train(args.timed))
    base = float(np.median(seconds[0]))
    print(f"{args.env}, {args.timed} env steps per window, {args.repeats} windows each, one torch thread")
    for i, t in enumerate(trainers):
        med = float(np.median(seconds[i]))
        print(
            f"{t.name:8s} gradient_updates={t.gradient_updates:3d}  median {med:7.2f} s  "
            f"{args.timed / med:7.1f} env-steps/s  x{med / base:.1f} of envelope  "
            f"windows: {', '.join(f'{s:.2f}' for s in seconds[i])}"
        )
    if args.record:
        rows = [
            {
                "agent": t.name,
                "gradient_updates": t.gradient_updates,
                "warm_steps": args.warm,
                "timed_steps": args.timed,
                "seconds": seconds[i],
            }
            for i, t in enumerate(trainers)
        ]
        software = {name: version(name) for name in ("morl-baselines", "mo-gymnasium", "gymnasium")}
        record.write(
            args.record,
            name="morl_gpils_cost",
            command=sys.argv,
            rows=rows,
            columns=COLUMNS,
            beside=args.beside,
            with_jax=False,
            extra={
                "env": args.env,
                "gamma": args.gamma,
                "budget": args.budget,
                "software": {**software, "torch": torch.__version__, "torch_threads": torch.get_num_threads()},
                "gpi_ls_hyperparameters": {
                    **gpi_ls_hyperparameters(args.budget, args.gamma, 0),
                    "gradient_updates": "each row's",
                },
                "gpi_ls_support": "the objectives' corner weights (one-hot)",
            },
        )


if __name__ == "__main__":
    main()
