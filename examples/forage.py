"""Forage: a simulator written in plain numpy as a modular domain (docs/own_domain.md, "A simulator in plain
Python"). Its step has no JAX in it: `envs.host_env.HostEnv` reaches it from the trainer's compiled loop.

A 5x5 field, `num_envs` games at once in numpy arrays. The forager picks apples (one on the field at a time;
an eaten one grows again on a random free cell) while a fox hunts it: each step the fox moves one cell
towards the forager with probability `fox_speed`, else one cell at random. Two modules with conflicting
rewards: `eat` (+1 per apple) and `flee` (-1 when the fox ends a step next to the forager, -10 when it
catches it). The global reward is the game's: +1 per apple, -10 when caught, which ends the episode
(terminated); at `max_steps` steps it is truncated.

    python -m experiments.sweep --env examples.forage --num-envs 4 --episodes 200 --seeds 3
"""

from __future__ import annotations

import pickle

import jax
import jax.numpy as jnp
import numpy as np

from envs.core import Observation
from envs.host_env import HostEnv, HostSimulator
from envs.protocol import Protocol

SIZE = 5
MOVES = np.array([(0, 0), (0, 1), (0, -1), (-1, 0), (1, 0)])  # stay, up, down, left, right
CELLS = np.stack(np.meshgrid(np.arange(SIZE), np.arange(SIZE), indexing="ij"), axis=-1).reshape(-1, 2)
CAUGHT, NEAR = -10.0, -1.0


class Forage(HostSimulator):
    """`num_envs` forage games as numpy arrays; one random generator for the batch, seeded at `reset`."""

    module_names = ("eat", "flee")
    num_actions = len(MOVES)
    action_names = ("stay", "up", "down", "left", "right")
    observation_size = 6  # the forager (x, y), the apple and the fox relative to it; all / (SIZE - 1)

    def __init__(self, num_envs: int, max_steps: int = 50, fox_speed: float = 0.3) -> None:
        if not isinstance(max_steps, int) or max_steps < 1 or not 0 <= fox_speed <= 1:
            raise ValueError(
                f"forage: max_steps must be an integer >= 1 and fox_speed in [0, 1], got "
                f"{max_steps!r} and {fox_speed!r}."
            )
        super().__init__(num_envs)
        self.episode_cap, self.fox_speed = max_steps, fox_speed
        self.forager, self.apple, self.fox = (np.zeros((num_envs, 2), np.int64) for _ in range(3))
        self.time = np.zeros(num_envs, np.int64)
        self.rng = np.random.default_rng(0)

    def reset(self, seeds: np.ndarray) -> np.ndarray:
        self.rng = np.random.default_rng(seeds.tolist())  # every draw of this run from here on
        return self.restart(np.ones(self.num_envs, bool))

    def restart(self, done: np.ndarray) -> np.ndarray:
        """New episodes of the games in `done`: the forager anywhere, the fox 3 or more steps away, the apple on
        a third cell."""
        k, cells = int(done.sum()), CELLS[None]  # cells [1, 25, 2]
        forager = self.rng.integers(0, SIZE, (k, 2))
        far = np.abs(cells - forager[:, None]).sum(axis=-1) >= 3
        fox = CELLS[np.argmax(np.where(far, self.rng.random((k, len(CELLS))), -1.0), axis=1)]
        free = (cells != forager[:, None]).any(axis=-1) & (cells != fox[:, None]).any(axis=-1)
        self.forager[done], self.fox[done] = forager, fox
        self.apple[done] = CELLS[np.argmax(np.where(free, self.rng.random((k, len(CELLS))), -1.0), axis=1)]
        self.time[done] = 0
        return self.observe()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        self.forager = np.clip(self.forager + MOVES[actions], 0, SIZE - 1)
        ate = (self.forager == self.apple).all(axis=1)
        walked_in = (self.forager == self.fox).all(axis=1)
        gap = self.forager - self.fox
        towards = np.where((np.abs(gap[:, :1]) >= np.abs(gap[:, 1:])), [1, 0], [0, 1]) * np.sign(gap)
        chase = self.rng.random(self.num_envs) < self.fox_speed
        wander = MOVES[self.rng.integers(1, len(MOVES), self.num_envs)]
        self.fox = np.where(
            walked_in[:, None], self.fox, np.clip(self.fox + np.where(chase[:, None], towards, wander), 0, SIZE - 1)
        )
        caught = walked_in | (self.forager == self.fox).all(axis=1)
        near = ~caught & (np.abs(self.forager - self.fox).sum(axis=1) == 1)
        self.regrow(ate & ~caught)
        self.time += 1
        reward = ate * 1.0 + caught * CAUGHT
        module_rewards = np.stack([ate * 1.0, near * NEAR + caught * CAUGHT], axis=1)
        truncated = ~caught & (self.time >= self.episode_cap)
        return self.observe(), reward, module_rewards, caught, truncated

    def regrow(self, eaten: np.ndarray) -> None:
        """A new apple on a random cell that neither the forager nor the fox is on, in each game of `eaten`."""
        while eaten.any():
            cells = self.rng.integers(0, SIZE, (self.num_envs, 2))
            self.apple = np.where(eaten[:, None], cells, self.apple)
            eaten = eaten & ((self.apple == self.forager).all(axis=1) | (self.apple == self.fox).all(axis=1))

    def observe(self) -> np.ndarray:
        x = np.concatenate([self.forager, self.apple - self.forager, self.fox - self.forager], axis=1)
        return x.astype(np.float32) / (SIZE - 1)

    def snapshot(self) -> bytes:
        """Everything the games hold, the generator's state too: a resumed run continues on the same games."""
        return pickle.dumps((self.forager, self.apple, self.fox, self.time, self.rng.bit_generator.state))

    def restore(self, blob: bytes) -> None:
        self.forager, self.apple, self.fox, self.time, state = pickle.loads(blob)
        self.rng.bit_generator.state = state


class ForageEnv(HostEnv):
    simulator_class = Forage

    def observation(self, x: jax.Array) -> Observation:
        """Optional (the default: every learner sees all of x): each module sees the forager and its own
        object (a JAX function of the simulator's observations, outside its step)."""
        return Observation(full=x, arbitrator=x, modules=(x[:, :4], jnp.concatenate([x[:, :2], x[:, 4:]], axis=1)))


ENV_CLASS = ForageEnv
ENV_KWARGS = ("num_envs", "max_steps", "fox_speed")  # the constructor's: num_envs and the simulator's own

# Settings scale the module rewards (HostParams.module_scales): 1 has both on the game's scale (comparable);
# 2 shrinks the fox's tenfold, so an equal-weight sum (GM-Q) walks into it; 3 scales the apples up tenfold.
REWARD_SETTINGS = (dict(module_scales=(1.0, 1.0)), dict(module_scales=(1.0, 0.1)), dict(module_scales=(10.0, 1.0)))

PROTOCOL = Protocol(episodes=300, typical_episode_length=40, incomparable=2, pretrain_module=1)
