"""The pixel domains' replay seam: `FrameReplay` over a `FrameRing` of single frames, every frame stored once.

Per vector step and game the ring stores only the newest 84x84 frame (7,056 bytes), the action,
the global and the env's module rewards, `terminated`, the executed w (arbitrated agents) and
whether that observation starts an episode. A transition tau is (stack(tau), a, r, r_1..r_N,
terminated, stack(tau + 1)): both stacks are rebuilt from the ring at sampling time (frames
tau-3..tau+1, zeroing frames before an episode's first, exactly as ALE pads its stack after a
reset: checked in the tests). So the modules and the arbitrator share one copy of the pixels, and
a transition costs 1/8 of storing its obs and next-obs stacks (1/(8(N+1)) of N+1 separate
buffers). The estimate is printed before anything is allocated (`replay_bytes`, `describe_replay`).

**Reset steps are never learned from.** ALE's auto-reset step (the step after a game ends;
`info["is_reset_step"]`) is stored in the ring (its frame is the new episode's first) but is no
transition: the sampler rejects it and redraws (`sample`), so every learner draws uniformly among
the real transitions. The transition that ends a game is a normal one (bootstrapping stops on
`terminated` only).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Self

import jax
import jax.numpy as jnp
from flax import struct

from gracias_jax.agent import Agent
from gracias_jax.replay import ArbitratorMinibatch, Minibatch, Step

FRAME = (84, 84)  # one greyscale frame
STACK = 4  # frames per observation (newest last)


@struct.dataclass
class FrameRing:
    """`steps` vector steps x E games. Slot tau % steps holds observation tau's newest frame and
    the fields of transition tau (from observation tau to tau + 1)."""

    frames: jax.Array  # uint8 [steps, E, 84, 84]: newest frame of observation tau
    start: jax.Array  # bool [steps, E]: observation tau is an episode's first (ALE zero-pads it)
    action: jax.Array  # int32 [steps, E]
    reward: jax.Array  # float32 [steps, E]: global reward
    module_rewards: jax.Array  # float32 [steps, E, M]: the env's module rewards
    terminated: jax.Array  # bool [steps, E]
    weights: Any  # float32 [steps, E, K] (arbitrated agents) or None
    count: jax.Array  # int32: transitions written per game (= vector steps taken)

    @property
    def steps(self) -> int:
        return self.frames.shape[0]

    @property
    def num_envs(self) -> int:
        return self.frames.shape[1]

    if TYPE_CHECKING:  # struct.dataclass adds it at run time, out of a type checker's sight

        def replace(self, **changes: Any) -> Self: ...


def ring_steps(buffer_size: int, num_envs: int) -> int:
    """Slots per game so that `buffer_size` transitions (over all games) can be sampled."""
    return math.ceil(buffer_size / num_envs) + STACK


def replay_bytes(buffer_size: int, num_envs: int, num_env_modules: int, num_weights: int | None) -> dict[str, int]:
    """Bytes of each `FrameRing` field, computed from the layout alone (nothing is allocated)."""
    cells = ring_steps(buffer_size, num_envs) * num_envs
    out = dict(
        frames=cells * FRAME[0] * FRAME[1],  # uint8
        start=cells,  # bool
        action=cells * 4,
        reward=cells * 4,
        module_rewards=cells * 4 * num_env_modules,
        terminated=cells,
        weights=cells * 4 * num_weights if num_weights else 0,
        count=4,
    )
    out["total"] = sum(out.values())
    return out


def ring_init(steps: int, first_frames: jax.Array, num_env_modules: int, num_weights: int | None) -> FrameRing:
    """An empty ring whose observation 0 is `first_frames` [E, 84, 84, 4] (just after a reset)."""
    e = first_frames.shape[0]
    frames = jnp.zeros((steps, e) + FRAME, jnp.uint8).at[0].set(first_frames[..., -1])
    start = jnp.zeros((steps, e), bool).at[0].set(True)
    zeros = lambda *shape: jnp.zeros((steps, e) + shape, jnp.float32)  # noqa: E731
    return FrameRing(
        frames=frames,
        start=start,
        action=jnp.zeros((steps, e), jnp.int32),
        reward=zeros(),
        module_rewards=zeros(num_env_modules),
        terminated=jnp.zeros((steps, e), bool),
        weights=zeros(num_weights) if num_weights else None,
        count=jnp.zeros((), jnp.int32),
    )


def ring_add(
    ring: FrameRing,
    next_frames: jax.Array,
    is_reset_step: jax.Array,
    action: jax.Array,
    reward: jax.Array,
    module_rewards: jax.Array,
    terminated: jax.Array,
    weights: jax.Array | None,
) -> FrameRing:
    """Write one vector step: transition `count` and observation `count + 1` (its newest frame).

    `is_reset_step` marks the games ALE reset this step: their transition is not a real one
    (the sampler skips it) and their new observation starts an episode.
    """
    slot, nxt = ring.count % ring.steps, (ring.count + 1) % ring.steps
    return ring.replace(
        frames=ring.frames.at[nxt].set(next_frames[..., -1]),
        start=ring.start.at[nxt].set(is_reset_step),
        action=ring.action.at[slot].set(action.astype(jnp.int32)),
        reward=ring.reward.at[slot].set(reward),
        module_rewards=ring.module_rewards.at[slot].set(module_rewards),
        terminated=ring.terminated.at[slot].set(terminated),
        weights=None if ring.weights is None else ring.weights.at[slot].set(weights),
        count=ring.count + 1,
    )


def available(ring: FrameRing) -> jax.Array:
    """Transitions per game that can be sampled: the newest ones whose 5 frames are all intact."""
    return jnp.minimum(ring.count, ring.steps - STACK)


def is_transition(ring: FrameRing, tau: jax.Array, env: jax.Array) -> jax.Array:
    """False where transition tau of game `env` is ALE's reset step (its next obs starts an episode)."""
    return ~ring.start[(tau + 1) % ring.steps, env]


MAX_REDRAWS = 64  # a reset step is at most 1 in 2 transitions, so a draw survives with p <= 2^-64


def sample(ring: FrameRing, key: jax.Array, shape: tuple[int, ...]) -> tuple[jax.Array, jax.Array]:
    """(tau, env) int [shape]: uniform over the stored transitions that are not reset steps.

    Draws uniformly over (recent tau, game) and redraws every reset step it hit until none is
    left: rejection sampling, so the result is uniform over the real transitions.
    """
    n = jnp.maximum(available(ring), 1)

    def draw(key):
        k_tau, k_env = jax.random.split(key)
        tau = ring.count - 1 - jax.random.randint(k_tau, shape, 0, n)
        return tau, jax.random.randint(k_env, shape, 0, ring.num_envs)

    def redraw(carry):
        key, tau, env, i = carry
        key, sub = jax.random.split(key)
        new_tau, new_env = draw(sub)
        ok = is_transition(ring, tau, env)
        return key, jnp.where(ok, tau, new_tau), jnp.where(ok, env, new_env), i + 1

    def bad(carry):
        _, tau, env, i = carry
        return jnp.any(~is_transition(ring, tau, env)) & (i < MAX_REDRAWS)

    key, sub = jax.random.split(key)
    _, tau, env, _ = jax.lax.while_loop(bad, redraw, (key, *draw(sub), jnp.zeros((), jnp.int32)))
    return tau, env


def stacks(ring: FrameRing, tau: jax.Array, env: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(obs, next_obs) uint8 [..., 84, 84, 4] of transitions (tau, env), rebuilt from the ring."""
    times = tau[..., None] + jnp.arange(-STACK + 1, 2)  # tau-3 .. tau+1
    slots, envs_ = times % ring.steps, env[..., None]
    frames, starts = ring.frames[slots, envs_], ring.start[slots, envs_]  # [..., 5, 84, 84], [..., 5]

    def stack(offset):  # observation tau + offset: frames offset .. offset+3 of the window
        channels = []
        for c in range(STACK):
            newer_start = jnp.any(starts[..., offset + c + 1 : offset + STACK], axis=-1)  # a reset after it
            channels.append(jnp.where(newer_start[..., None, None], 0, frames[..., offset + c, :, :]))
        return jnp.stack(channels, axis=-1).astype(jnp.uint8)

    return stack(0), stack(1)


@dataclass(frozen=True)
class FrameReplay:
    """The replay seam on pixels (`replay.ReplaySeam`): a `FrameRing` of `steps` vector steps.

    Every learner's input is the stacked screen, so one (tau, game) draw per minibatch row gives
    the module inputs and the arbitrator's alike; module rewards are picked from the env's at
    sampling time (`agent.module_rewards`), and the global reward the arbitrator / DDQN learns
    from is scaled by `global_reward_scale`. `sample` is `minibatch(ring, draw(...))`, as `FlatReplay`'s: a
    prioritised replay replaces `draw`.
    """

    agent: Agent
    steps: int
    global_reward_scale: float = 1.0

    @property
    def num_weights(self) -> int | None:
        return self.agent.num_modules if self.agent.arbitrator.learns else None

    def init(self, first_obs: Any) -> FrameRing:
        return ring_init(self.steps, first_obs.full, self.agent.env.num_modules, self.num_weights)

    def add(self, ring: FrameRing, step: Step) -> FrameRing:
        return ring_add(
            ring,
            step.next_obs.full,
            step.is_reset_step,
            step.action,
            step.reward,
            step.module_rewards,
            step.terminated,
            step.weights if self.num_weights else None,
        )

    def sample(self, ring: FrameRing, key: jax.Array, batch_size: int) -> Minibatch:
        rows = self.agent.num_modules + (self.agent.arbitrator.learns)  # one independent minibatch per learner
        return self.minibatch(ring, self.draw(ring, key, (rows, batch_size)))

    def draw(self, ring: FrameRing, key: jax.Array, shape: tuple[int, ...]) -> tuple[jax.Array, jax.Array]:
        """(tau, game) [rows, B], uniform over the stored transitions: one row per module, then the arbitrator's."""
        return sample(ring, key, shape)

    # The slot view prioritised replay samples through (`gracias_jax.replay.prioritized`): slot s is ring
    # step s // E of game s % E, i.e. the newest transition tau with tau % steps == s // E.

    def num_slots(self, ring: FrameRing) -> int:
        return ring.steps * ring.num_envs

    def _slot_tau(self, ring: FrameRing) -> tuple[jax.Array, jax.Array]:
        """(tau, game) of every slot [steps * E]: the newest transition stored in it."""
        slot = jnp.arange(ring.steps * ring.num_envs)
        row, game = slot // ring.num_envs, slot % ring.num_envs
        tau = ring.count - 1 - jnp.mod(ring.count - 1 - row, ring.steps)
        return tau, game

    def valid(self, ring: FrameRing) -> jax.Array:
        """bool [steps * E]: the slots `sample` could draw (among the newest `available` transitions, whose
        frames are intact, and not a reset step)."""
        tau, game = self._slot_tau(ring)
        recent = (tau >= 0) & (ring.count - 1 - tau < available(ring))
        return recent & is_transition(ring, tau, game)

    def added_slots(self, ring: FrameRing, step: Step) -> jax.Array:
        """The slots `add(ring, step)` writes: transition `count` of every game."""
        return (ring.count % ring.steps) * ring.num_envs + jnp.arange(ring.num_envs)

    def index_of(self, ring: FrameRing, slots: jax.Array) -> tuple[jax.Array, jax.Array]:
        """(tau, game) of `slots`, what `minibatch` takes."""
        row, game = slots // ring.num_envs, slots % ring.num_envs
        return ring.count - 1 - jnp.mod(ring.count - 1 - row, ring.steps), game

    def minibatch(self, ring: FrameRing, index: tuple[jax.Array, jax.Array]) -> Minibatch:
        """Row i of `index` is module i's minibatch, row K the arbitrator's (if it learns)."""
        k = self.agent.num_modules
        tau, game = index
        obs, next_obs = stacks(ring, tau, game)
        slot = tau % ring.steps
        action, terminated = ring.action[slot, game], ring.terminated[slot, game].astype(jnp.float32)
        reward = ring.reward[slot, game] * self.global_reward_scale
        # Module i's reward on its own minibatch: agent.module_rewards picks it from (r, r_1..r_M).
        per_module = jax.vmap(jax.vmap(self.agent.module_rewards))(reward[:k], ring.module_rewards[slot[:k], game[:k]])
        module_reward = per_module[jnp.arange(k), :, jnp.arange(k)]  # [K, B]: row i, module i
        arbitrator = None
        if self.agent.arbitrator.learns:
            arbitrator = ArbitratorMinibatch(
                obs[k], ring.weights[slot[k], game[k]], reward[k], terminated[k], next_obs[k]
            )
        return Minibatch(obs[:k], action[:k], module_reward, terminated[:k], next_obs[:k], arbitrator)


def describe_replay(
    buffer_size: int, num_envs: int, num_env_modules: int, num_weights: int | None, num_learners: int
) -> str:
    """The line printed before the replay is allocated."""
    b = replay_bytes(buffer_size, num_envs, num_env_modules, num_weights)
    cells = ring_steps(buffer_size, num_envs) * num_envs
    copies = cells * 2 * STACK * FRAME[0] * FRAME[1] * (num_learners + (num_weights is not None))
    return (
        f"replay: {ring_steps(buffer_size, num_envs):,} steps x {num_envs} games = {cells:,} slots "
        f"(buffer_size {buffer_size:,}); estimated {_mb(b['total'])} ({_mb(b['frames'])} frames, "
        f"every frame once); obs + next-obs stacks per learner would take {_mb(copies)}"
    )


def _mb(n: int) -> str:
    return f"{n / 2**30:.2f} GiB" if n >= 2**30 else f"{n / 2**20:.1f} MiB"
