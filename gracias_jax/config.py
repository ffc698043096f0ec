"""Training configuration: one frozen dataclass, validated before anything compiles.

Defaults are the paper's Tables 5 (module Double-DQN) and 6 (arbitrator DDPG).
Its learning rates (modules 1e-2 > arbitrator 1e-3: the two-timescale condition
of section 4.4) were measured to learn here, and faster than the authors' code's
lower rates; `LOW_LR_PRESET` holds those for comparison (README, "Measured").
"""

from __future__ import annotations

import dataclasses
from typing import Any

AGENTS = ("gracias", "gmq", "arbiq", "ddqn", "solo")
LR_SCHEDULES = ("constant", "two_timescale")


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Everything `make_train` needs besides the environment.

    The run is step-based inside the scan (see README, "Protocol"): every epoch
    is `train_steps_per_epoch` learning env steps followed by `test_episodes`
    greedy episodes (no exploration, no learning), run in parallel.
    """

    agent: str = "gracias"  # gracias | gmq | arbiq | ddqn | solo (one module on its own reward)
    solo_module: int = 0  # for agent="solo": which module learns alone, acting on its own greedy policy

    # Protocol.
    num_epochs: int = 20
    train_steps_per_epoch: int = 1000
    test_episodes: int = 10
    learning_starts: int = 500  # env steps of experience before the first update

    # Replay (one store per run; every learner samples its own minibatches from it).
    buffer_size: int = 50_000
    batch_size: int = 32

    # Exploration: epsilon-greedy (GM-Q, Arbi-Q, DDQN) / probability of noise on w (GRACIAS).
    epsilon_start: float = 1.0
    epsilon_end: float = 0.05
    epsilon_decay_steps: int = 10_000
    weight_noise: float = 1.0  # half-width of the uniform noise added to w w.p. epsilon, then clipped to [0, 1]

    # Modules: Double-DQN, paper Table 5.
    module_lr: float = 1e-2
    module_gamma: float = 0.9
    module_hidden: tuple[int, ...] = (64, 64, 32)
    target_update_period: int = 200  # hard copy of the online network every this many updates

    # Arbitrator: DDPG (GRACIAS) or a DQN over module indices (Arbi-Q), paper Table 6.
    arbitrator_lr: float = 1e-3  # DDPG: the critic's (and the actor's, unless actor_lr is set)
    actor_lr: float | None = None  # DDPG actor's own rate (Lillicrap et al.: 10x below the critic's)
    arbitrator_gamma: float = 0.9
    arbitrator_hidden: tuple[int, ...] = (64, 128, 64)
    tau: float = 0.01  # soft target update of the DDPG actor and critic
    normalize_weights: bool = False  # w / sum(w), paper 4.1's optional constraint
    # Not in the paper: c * ||z||^2 on the DDPG actor's pre-tanh outputs z (0 = off), so w moves in
    # proportion to the critic's slope; against the saturation measured on Qbert (docs/qbert.md).
    actor_preactivation_l2: float = 0.0

    # Learning-rate schedules. "two_timescale": lr / (1 + t / lr_decay_steps) ** exponent with
    # module_lr_exponent < arbitrator_lr_exponent <= 1, which satisfies the paper's Assumption 1.
    lr_schedule: str = "constant"
    lr_decay_steps: int = 10_000
    module_lr_exponent: float = 0.6
    arbitrator_lr_exponent: float = 1.0

    # Pre-trained modules: frozen[i] keeps module i's parameters fixed (load them with
    # `gracias_jax.checkpoint.load_modules`). Empty means no module is frozen.
    frozen_modules: tuple[bool, ...] = ()

    def replace(self, **overrides: Any) -> TrainConfig:
        return make_config(**{**dataclasses.asdict(self), **overrides})


# Ten times lower rates, near the authors' released code (2e-4 to 1e-3): slower here (README).
LOW_LR_PRESET: dict[str, Any] = dict(module_lr=1e-3, arbitrator_lr=1e-4)


def make_config(**overrides: Any) -> TrainConfig:
    """A validated `TrainConfig`; unknown keys or impossible values raise ValueError."""
    valid = {f.name for f in dataclasses.fields(TrainConfig)}
    unknown = sorted(set(overrides) - valid)
    if unknown:
        raise ValueError(f"Unknown config key(s) {unknown}; valid keys: {', '.join(sorted(valid))}.")
    for key in ("module_hidden", "arbitrator_hidden", "frozen_modules"):
        if key in overrides:
            overrides[key] = tuple(overrides[key])
    config = TrainConfig(**overrides)
    _validate(config)
    return config


def _validate(c: TrainConfig) -> None:
    def fail(msg: str) -> None:
        raise ValueError(f"Invalid config: {msg}")

    if c.agent not in AGENTS:
        fail(f"agent {c.agent!r} is not one of {AGENTS}.")
    if c.lr_schedule not in LR_SCHEDULES:
        fail(f"lr_schedule {c.lr_schedule!r} is not one of {LR_SCHEDULES}.")
    for name in ("num_epochs", "train_steps_per_epoch", "test_episodes", "buffer_size", "batch_size",
                 "target_update_period", "epsilon_decay_steps", "lr_decay_steps"):
        if getattr(c, name) < 1:
            fail(f"{name} must be >= 1, got {getattr(c, name)}.")
    if c.learning_starts < 0:
        fail(f"learning_starts must be >= 0, got {c.learning_starts}.")
    if c.batch_size > c.buffer_size:
        fail(f"batch_size {c.batch_size} is larger than buffer_size {c.buffer_size}.")
    for name in ("module_lr", "arbitrator_lr"):
        if not getattr(c, name) > 0:
            fail(f"{name} must be positive, got {getattr(c, name)}.")
    if c.actor_lr is not None and not c.actor_lr > 0:
        fail(f"actor_lr must be positive (or None: arbitrator_lr), got {c.actor_lr}.")
    if not 0 <= c.actor_preactivation_l2 < float("inf"):
        fail(f"actor_preactivation_l2 must be a finite number >= 0 (0: off), got {c.actor_preactivation_l2}.")
    for name in ("module_gamma", "arbitrator_gamma"):
        if not 0 <= getattr(c, name) < 1:
            fail(f"{name} must be in [0, 1), got {getattr(c, name)}.")
    for name in ("epsilon_start", "epsilon_end", "tau"):
        if not 0 <= getattr(c, name) <= 1:
            fail(f"{name} must be in [0, 1], got {getattr(c, name)}.")
    if not 0 <= c.weight_noise <= 1:
        fail(f"weight_noise must be in [0, 1] (weights live in [0, 1]), got {c.weight_noise}.")
    if not all(h >= 1 for h in c.module_hidden + c.arbitrator_hidden):
        fail("hidden layer sizes must be positive.")
    if c.lr_schedule == "two_timescale" and not (
        0.5 < c.module_lr_exponent < c.arbitrator_lr_exponent <= 1
    ):
        fail(
            "two_timescale needs 0.5 < module_lr_exponent < arbitrator_lr_exponent <= 1 "
            "(paper Assumption 1: rates sum to infinity, squares converge, arbitrator/module -> 0); "
            f"got {c.module_lr_exponent} and {c.arbitrator_lr_exponent}."
        )
    if c.agent in ("ddqn", "solo") and any(c.frozen_modules):
        fail(f"agent {c.agent!r} has a single learner; frozen_modules applies to gracias, gmq and arbiq.")
