"""The agent: K module Q-learners, an arbitrator, and how they pick an action (all domains).

    agent = make_agent(config, env, example_obs)
    w, action = agent.act(learners, obs, key, epsilon)   # one state; epsilon = 0 is greedy

| agent   | modules (input, reward)       | arbitrator                                  |
|---------|-------------------------------|---------------------------------------------|
| gracias | env modules (phi_i, r_i)      | DDPG, w in [0,1]^N, noise on w w.p. epsilon  |
| arbiq   | env modules (phi_i, r_i)      | DQN over module indices, w one-hot           |
| gmq     | env modules (phi_i, r_i)      | none, w = 1, epsilon-greedy on Q_joint       |
| ddqn    | one net (full obs, global r)  | none, w = 1, epsilon-greedy                  |
| solo    | module i alone (phi_i, r_i)   | none, w = 1, epsilon-greedy (pre-training)   |

The executed action is argmax_a sum_i w_i Q_i(phi_i(s), a) (`joint_action`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import jax
import jax.numpy as jnp
from flax import struct

from gracias_jax.config import TrainConfig
from gracias_jax.learners import DDPGLearner, QLearner, QState, learning_rate
from gracias_jax.networks import normalize_weights, stack_module_obs

ARBITRATOR_KIND = {"gracias": "ddpg", "arbiq": "dqn", "gmq": "none", "ddqn": "none", "solo": "none"}


@struct.dataclass
class Learners:
    modules: QState
    arbitrator: Any  # DDPGState, QState (Arbi-Q) or None


@dataclass(frozen=True)
class Agent:
    """The static description of an agent on an environment, shared by act, update and test."""

    config: TrainConfig
    env: Any
    modules: QLearner
    arbitrator: DDPGLearner | QLearner | None
    module_obs: Callable[[Any], jax.Array]  # Observation -> [K, D]
    module_rewards: Callable[[jax.Array, jax.Array], jax.Array]  # (r, info["module_rewards"]) -> [K]

    @property
    def kind(self) -> str:
        return ARBITRATOR_KIND[self.config.agent]

    @property
    def num_modules(self) -> int:
        return self.modules.num_nets

    def act(self, learners: Learners, obs: Any, key: jax.Array, epsilon: jax.Array) -> tuple[jax.Array, jax.Array]:
        """(w [K], action) for one state; epsilon = 0 is the greedy test policy."""
        q = self.modules.q_values(learners.modules.params, self.module_obs(obs))  # [K, A]
        k = self.num_modules
        coin, *noise = jax.random.uniform(key, (k + 2,))
        explore = coin < epsilon
        if self.kind == "ddpg":
            w = self.arbitrator.weights(learners.arbitrator.actor, obs.arbitrator)
            noisy = jnp.clip(w + (2.0 * jnp.stack(noise[:k]) - 1.0) * self.config.weight_noise, 0.0, 1.0)
            if self.config.normalize_weights:
                noisy = normalize_weights(noisy)
            w = jnp.where(explore, noisy, w)
            return w, joint_action(w, q)
        if self.kind == "dqn":
            q_index = self.arbitrator.q_values(learners.arbitrator.params, obs.arbitrator[None])[0]
            random_index = jnp.floor(noise[0] * k).astype(jnp.int32)
            index = jnp.where(explore, random_index, jnp.argmax(q_index))
            w = jax.nn.one_hot(index, k)
            return w, joint_action(w, q)  # = argmax_a Q_index(s, a): paper Proposition 1
        w = jnp.ones((k,), jnp.float32)
        random_action = jnp.floor(noise[0] * q.shape[-1]).astype(jnp.int32)
        return w, jnp.where(explore, random_action, joint_action(w, q))  # w = 1: Proposition 2


def joint_action(w: jax.Array, q: jax.Array) -> jax.Array:
    """a* = argmax_a Q_joint(s, a; w) = argmax_a sum_i w_i Q_i(phi_i(s), a) (paper 4.1).

    An all-zero w (noise clipped at 0, a saturated actor) makes every action tie, and argmax
    would always pick action 0; it counts as equal weights instead: GM-Q's action, the limit
    of w = c * 1 as c -> 0 (Proposition 2). Replay still stores the w that was executed."""
    w = jnp.where(jnp.any(w != 0), w, jnp.ones_like(w))
    return jnp.argmax(w @ q)


def module_rewards_for(config: TrainConfig, env: Any) -> Callable[[jax.Array, jax.Array], jax.Array]:
    """(global r, the env's module rewards r_1..r_M) -> the reward of each of the agent's K modules."""
    c = config
    if c.agent == "ddqn":
        return lambda r, rs: r[None]
    if c.agent == "solo":
        if not 0 <= c.solo_module < env.num_modules:
            raise ValueError(f"solo_module {c.solo_module} is not a module of {env.name} (0..{env.num_modules - 1}).")
        return lambda r, rs: rs[c.solo_module][None]
    return lambda r, rs: rs


def check_frozen_modules(config: TrainConfig, env: Any, num_modules: int) -> None:
    if config.frozen_modules and len(config.frozen_modules) != num_modules:
        raise ValueError(f"frozen_modules has {len(config.frozen_modules)} entries; {env.name} has {num_modules} "
                         "modules.")


def make_agent(config: TrainConfig, env: Any, example_obs: Any) -> Agent:
    """Pick the learners and their inputs/rewards for `config.agent` on `env`."""
    c = config
    module_rewards = module_rewards_for(c, env)
    if c.agent == "ddqn":
        module_obs = lambda obs: obs.full[None]
    elif c.agent == "solo":
        module_obs = lambda obs: obs.modules[c.solo_module][None]
    else:
        module_obs = lambda obs: stack_module_obs(obs.modules)
    k, obs_dim = module_obs(example_obs).shape
    modules, arbitrator = make_learners(c, env, k, obs_dim, example_obs.arbitrator.shape[-1])
    return Agent(c, env, modules, arbitrator, module_obs, module_rewards)


def make_learners(
    config: TrainConfig, env: Any, num_modules: int, obs_dim: int, arbitrator_dim: int,
    nets: dict[str, Any] | None = None, obs_shape: tuple[int, ...] = (),
) -> tuple[QLearner, DDPGLearner | QLearner | None]:
    """(the K module Q-learners, the arbitrator of `config.agent` or None).

    `nets` swaps flax modules in for the MLPs of `gracias_jax.networks` (e.g. the Nature CNNs
    of `gracias_jax.atari`): "module" (one input -> Q [A]), "actor" and "critic" (GRACIAS's
    DDPG), "index" (Arbi-Q: one input -> Q over module indices [K]); `obs_shape` is then one
    input's shape, and `module_hidden` / `arbitrator_hidden` are not used.
    """
    c, k, nets = config, num_modules, nets or {}
    check_frozen_modules(c, env, k)
    module_lr, arbitrator_lr, actor_lr = learning_rates(c)
    module_hidden, arbitrator_hidden = ((), ()) if nets else (c.module_hidden, c.arbitrator_hidden)
    modules = QLearner(
        num_nets=k, obs_dim=obs_dim, num_actions=env.num_actions, hidden=module_hidden,
        learning_rate=module_lr, target_update_period=c.target_update_period,
        trainable=tuple(not f for f in c.frozen_modules), network=nets.get("module"), obs_shape=obs_shape,
    )
    arbitrator = None
    if ARBITRATOR_KIND[c.agent] == "ddpg":
        arbitrator = DDPGLearner(arbitrator_dim, k, arbitrator_hidden, arbitrator_lr, c.tau, c.normalize_weights,
                                 actor_network=nets.get("actor"), critic_network=nets.get("critic"),
                                 obs_shape=obs_shape, actor_learning_rate=actor_lr,
                                 preactivation_l2=c.actor_preactivation_l2)
    elif ARBITRATOR_KIND[c.agent] == "dqn":
        arbitrator = QLearner(1, arbitrator_dim, k, arbitrator_hidden, arbitrator_lr, c.target_update_period,
                              network=nets.get("index"), obs_shape=obs_shape)
    return modules, arbitrator


def init_learners(agent: Agent, k_modules: jax.Array, k_arbitrator: jax.Array, pretrained: dict[int, Any]) -> Learners:
    modules = agent.modules.init(k_modules)
    for index, params in pretrained.items():
        modules = agent.modules.with_params(modules, index, params)
    arbitrator = agent.arbitrator.init(k_arbitrator) if agent.arbitrator is not None else None
    return Learners(modules, arbitrator)


def check_pretrained(config: TrainConfig, pretrained: dict[int, Any] | None) -> dict[int, Any]:
    pretrained = dict(pretrained or {})
    missing = [i for i, f in enumerate(config.frozen_modules) if f and i not in pretrained]
    if missing:
        raise ValueError(f"modules {missing} are frozen but no pre-trained parameters were given for them.")
    return pretrained


def learning_rates(c: TrainConfig) -> tuple[Any, Any, Any]:
    """(module, arbitrator, DDPG actor or None) learning rates or schedules of a config."""
    module_lr = learning_rate(c.module_lr, c.lr_schedule, c.lr_decay_steps, c.module_lr_exponent)
    arbitrator_lr = learning_rate(c.arbitrator_lr, c.lr_schedule, c.lr_decay_steps, c.arbitrator_lr_exponent)
    actor_lr = None if c.actor_lr is None else learning_rate(c.actor_lr, c.lr_schedule, c.lr_decay_steps,
                                                              c.arbitrator_lr_exponent)
    return module_lr, arbitrator_lr, actor_lr
