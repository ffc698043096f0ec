"""Training configuration: one frozen dataclass, validated before anything compiles.

Defaults are the paper's Tables 5 (module Double-DQN) and 6 (arbitrator DDPG).
Its learning rates (modules 1e-2 > arbitrator 1e-3: the two-timescale condition
of section 4.4) were measured to learn here, and faster than the authors' code's
lower rates; `LOW_LR_PRESET` holds those for comparison (docs/deviations.md, "Learning rates").
"""

from __future__ import annotations

import dataclasses
from typing import Any

from gracias_jax import arbitrators
from gracias_jax.agents import AGENTS, LIBRARY_AGENTS
from gracias_jax.arbitrators.ddpg import DDPGFields
from gracias_jax.arbitrators.equal import EqualFields
from gracias_jax.arbitrators.sac import SACFields
from gracias_jax.arbitrators.td3 import TD3Fields
from gracias_jax.fields import BOOLS, INTS, bounded, checked_values, validate

LR_SCHEDULES = ("constant", "two_timescale")


@dataclasses.dataclass(frozen=True)
class _Shared:
    """`TrainConfig`'s first fields: the agent, the protocol, replay, exploration, the modules and what
    the arbitrators share."""

    agent: str = bounded("gracias", kind=str, choices=LIBRARY_AGENTS)  # `gracias_jax.agents`
    # GRACIAS's arbitrator, by name (`gracias_jax.arbitrators`): ddpg (the paper's), td3, sac, or one
    # registered with `gracias_jax.arbitrators.register`. The other agents fix their own.
    arbitrator: str = bounded("ddpg", kind=str)
    # For agent="solo": which module learns alone, acting on its own greedy policy.
    solo_module: int = bounded(0, kind=int, lo=0)

    # Protocol.
    num_epochs: int = bounded(20, kind=int, lo=1)
    train_steps_per_epoch: int = bounded(1000, kind=int, lo=1)
    test_episodes: int = bounded(10, kind=int, lo=1)
    learning_starts: int = bounded(500, kind=int, lo=0)  # env steps of experience before the first update

    # Replay (one store per run; every learner samples its own minibatches from it).
    buffer_size: int = bounded(50_000, kind=int, lo=1, paper=50_000)
    batch_size: int = bounded(32, kind=int, lo=1, paper=32)

    # Exploration: epsilon-greedy (GM-Q, Arbi-Q, DDQN) / probability of noise on w (GRACIAS).
    epsilon_start: float = bounded(1.0, lo=0, hi=1)
    epsilon_end: float = bounded(0.05, lo=0, hi=1)
    epsilon_decay_steps: int = bounded(10_000, kind=int, lo=1)
    # Half-width of the uniform noise added to w w.p. epsilon, then clipped to [0, 1] (weights live in [0, 1]).
    weight_noise: float = bounded(1.0, lo=0, hi=1)

    # Modules: Double-DQN, paper Table 5.
    module_lr: float = bounded(1e-2, lo=0, lo_open=True, paper=1e-2)
    module_gamma: float = bounded(0.9, lo=0, hi=1, hi_open=True, paper=0.9)
    module_hidden: tuple[int, ...] = bounded((64, 64, 32), kind=INTS, lo=1)
    # Hard copy of the online network every this many updates.
    target_update_period: int = bounded(200, kind=int, lo=1, paper=200)

    # Arbitrator: DDPG (GRACIAS) or a DQN over module indices (Arbi-Q), paper Table 6.
    # DDPG: the critic's (and the actor's, unless actor_lr is set).
    arbitrator_lr: float = bounded(1e-3, lo=0, lo_open=True, paper=1e-3)
    # DDPG actor's own rate (Lillicrap et al.: 10x below the critic's).
    actor_lr: float | None = bounded(None, lo=0, lo_open=True, optional="arbitrator_lr")
    arbitrator_gamma: float = bounded(0.9, lo=0, hi=1, hi_open=True, paper=0.9)
    arbitrator_hidden: tuple[int, ...] = bounded((64, 128, 64), kind=INTS, lo=1)
    tau: float = bounded(0.01, lo=0, hi=1, paper=0.01)  # soft target update of the DDPG actor and critic
    normalize_weights: bool = bounded(False, kind=bool)  # w / sum(w), paper 4.1's optional constraint


# Each arbitrator's own constants are declared beside it and come between these two classes, in the
# order config.json has always recorded them.
@dataclasses.dataclass(frozen=True)
class TrainConfig(EqualFields, SACFields, TD3Fields, DDPGFields, _Shared):
    """Everything `make_trainer` needs besides the environment: `_Shared`'s fields, then each arbitrator's
    own (`DDPGFields`, `TD3Fields`, `SACFields`, `EqualFields`), then these.

    The run is step-based inside the scan (docs/deviations.md, "Step-based epochs"): every epoch
    is `train_steps_per_epoch` learning env steps followed by `test_episodes`
    greedy episodes (no exploration, no learning), run in parallel. Each field
    declares its type and range (`gracias_jax.fields.bounded`); `make_config`
    checks them, then the relations between fields (`_check_relations`).
    """

    # Learning-rate schedules. "two_timescale": lr / (1 + t / lr_decay_steps) ** exponent with
    # module_lr_exponent < arbitrator_lr_exponent <= 1, which satisfies the paper's Assumption 1.
    lr_schedule: str = bounded("constant", kind=str, choices=LR_SCHEDULES)
    lr_decay_steps: int = bounded(10_000, kind=int, lo=1)
    module_lr_exponent: float = bounded(0.6)
    arbitrator_lr_exponent: float = bounded(1.0)

    # Pre-trained modules: frozen[i] keeps module i's parameters fixed (load them with
    # `gracias_jax.checkpoint.load_module`). Empty means no module is frozen.
    frozen_modules: tuple[bool, ...] = bounded((), kind=BOOLS)

    def replace(self, **overrides: Any) -> TrainConfig:
        return make_config(**{**dataclasses.asdict(self), **overrides})


# Ten times lower rates, near the authors' released code (2e-4 to 1e-3): slower here (README).
LOW_LR_PRESET: dict[str, Any] = dict(module_lr=1e-3, arbitrator_lr=1e-4)


def make_config(**overrides: Any) -> TrainConfig:
    """A validated `TrainConfig`; unknown keys or impossible values raise a one-line ValueError."""
    valid = {f.name for f in dataclasses.fields(TrainConfig)}
    unknown = sorted(set(overrides) - valid)
    if unknown:
        raise ValueError(f"Unknown config key(s) {unknown}; valid keys: {', '.join(sorted(valid))}.")
    config = TrainConfig(**checked_values(TrainConfig, overrides, _PREFIX))
    validate(config, _PREFIX)
    _check_relations(config)
    return config


_PREFIX = "Invalid config: "


def _check_relations(c: TrainConfig) -> None:
    """What no single field's range can say."""
    def fail(msg: str) -> None:
        raise ValueError(f"{_PREFIX}{msg}")

    if c.batch_size > c.buffer_size:
        fail(f"batch_size {c.batch_size} is larger than buffer_size {c.buffer_size}.")
    if c.lr_schedule == "two_timescale" and not (
        0.5 < c.module_lr_exponent < c.arbitrator_lr_exponent <= 1
    ):
        fail(
            "two_timescale needs 0.5 < module_lr_exponent < arbitrator_lr_exponent <= 1 "
            "(paper Assumption 1: rates sum to infinity, squares converge, arbitrator/module -> 0); "
            f"got {c.module_lr_exponent} and {c.arbitrator_lr_exponent}."
        )
    try:
        arbitrators.check_name(c.arbitrator)
    except ValueError as e:
        fail(str(e))
    agent = AGENTS[c.agent]
    if agent.arbitrator is not None and c.arbitrator != "ddpg":
        choosers = ", ".join(repr(a) for a in LIBRARY_AGENTS if AGENTS[a].arbitrator is None)
        fail(f"arbitrator {c.arbitrator!r} applies to agent {choosers}; agent {c.agent!r} has its own.")
    if agent.modules != "env" and any(c.frozen_modules):
        modular = [a for a in LIBRARY_AGENTS if AGENTS[a].modules == "env"]
        fail(f"agent {c.agent!r} has a single learner; frozen_modules applies to {', '.join(modular[:-1])} and "
             f"{modular[-1]}.")
