"""`make_train(config, env)`: the whole run as one pure, jittable function.

    train = make_train(config, env)
    learners, metrics = jax.jit(train)(key, env_params)
    grid = jax.jit(jax.vmap(jax.vmap(train, in_axes=(0, None)), in_axes=(None, 0)))

Every agent is N Double-DQN "modules" plus an arbitrator that picks weights w
over them, and the executed action is argmax_a sum_i w_i Q_i(phi_i(s), a):

| agent   | modules (input, reward)       | arbitrator                                  |
|---------|-------------------------------|---------------------------------------------|
| gracias | env modules (phi_i, r_i)      | DDPG, w in [0,1]^N, noise on w w.p. epsilon  |
| arbiq   | env modules (phi_i, r_i)      | DQN over module indices, w one-hot           |
| gmq     | env modules (phi_i, r_i)      | none, w = 1, epsilon-greedy on Q_joint       |
| ddqn    | one net (full obs, global r)  | none, w = 1, epsilon-greedy                  |
| solo    | module i alone (phi_i, r_i)   | none, w = 1, epsilon-greedy (pre-training)   |

One epoch is `train_steps_per_epoch` env steps, each with one update of every
learner, then `test_episodes` greedy episodes run side by side.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import jax
import jax.numpy as jnp
import optax
from flax import struct

from gracias_jax import replay
from gracias_jax.config import TrainConfig
from gracias_jax.learners import DDPGBatch, DDPGLearner, QBatch, QLearner, QState, learning_rate
from gracias_jax.networks import normalize_weights, stack_module_obs

ARBITRATOR_KIND = {"gracias": "ddpg", "arbiq": "dqn", "gmq": "none", "ddqn": "none", "solo": "none"}


@struct.dataclass
class Learners:
    modules: QState
    arbitrator: Any  # DDPGState, QState (Arbi-Q) or None


@struct.dataclass
class Runner:
    """Everything that changes during a run: the carry of the outer scan."""

    learners: Learners
    memory: replay.Replay
    env_state: Any
    obs: Any
    episode_return: jax.Array
    episode_length: jax.Array
    key: jax.Array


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


def make_agent(config: TrainConfig, env: Any, example_obs: Any) -> Agent:
    """Pick the learners and their inputs/rewards for `config.agent` on `env`."""
    c = config
    module_lr, arbitrator_lr, actor_lr = learning_rates(c)
    if c.agent == "ddqn":
        module_obs = lambda obs: obs.full[None]
        module_rewards = lambda r, rs: r[None]
    elif c.agent == "solo":
        if not 0 <= c.solo_module < env.num_modules:
            raise ValueError(f"solo_module {c.solo_module} is not a module of {env.name} (0..{env.num_modules - 1}).")
        module_obs = lambda obs: obs.modules[c.solo_module][None]
        module_rewards = lambda r, rs: rs[c.solo_module][None]
    else:
        module_obs = lambda obs: stack_module_obs(obs.modules)
        module_rewards = lambda r, rs: rs
    k, obs_dim = module_obs(example_obs).shape
    if c.frozen_modules and len(c.frozen_modules) != k:
        raise ValueError(f"frozen_modules has {len(c.frozen_modules)} entries; {env.name} has {k} modules.")
    modules = QLearner(
        num_nets=k, obs_dim=obs_dim, num_actions=env.num_actions, hidden=c.module_hidden,
        learning_rate=module_lr, target_update_period=c.target_update_period,
        trainable=tuple(not f for f in c.frozen_modules),
    )
    arb_dim = example_obs.arbitrator.shape[-1]
    arbitrator = None
    if ARBITRATOR_KIND[c.agent] == "ddpg":
        arbitrator = DDPGLearner(arb_dim, k, c.arbitrator_hidden, arbitrator_lr, c.tau, c.normalize_weights,
                                 actor_learning_rate=actor_lr, preactivation_l2=c.actor_preactivation_l2)
    elif ARBITRATOR_KIND[c.agent] == "dqn":
        arbitrator = QLearner(1, arb_dim, k, c.arbitrator_hidden, arbitrator_lr, c.target_update_period)
    return Agent(c, env, modules, arbitrator, module_obs, module_rewards)


def make_train_step(
    config: TrainConfig, env: Any, pretrained: dict[int, Any] | None = None
) -> tuple[Agent, Callable, Callable]:
    """(agent, init(key, params) -> Runner, train_step(runner, params, t) -> (Runner, step_stats)).

    `train_step` is one env step with learning: act, step, store, one update of every
    learner. `t` is the global step count; it must not be batched (it decides
    epsilon and whether learning has started, the same for every run of a grid).
    `pretrained` maps module index -> one module's parameters (as saved by
    `gracias_jax.checkpoint.save_module`); they replace the random initialisation.
    """
    pretrained = dict(pretrained or {})
    frozen = tuple(i for i, f in enumerate(config.frozen_modules) if f)
    missing = [i for i in frozen if i not in pretrained]
    if missing:
        raise ValueError(f"modules {missing} are frozen but no pre-trained parameters were given for them.")
    c = config
    example_obs, _ = env.reset(jax.random.PRNGKey(0), env.default_params)
    agent = make_agent(config, env, example_obs)
    epsilon = optax.linear_schedule(c.epsilon_start, c.epsilon_end, c.epsilon_decay_steps)

    def transition(obs, w, action, r, module_rewards, terminated, next_obs):
        item = dict(
            module_obs=agent.module_obs(obs), next_module_obs=agent.module_obs(next_obs),
            action=action.astype(jnp.int32), module_rewards=agent.module_rewards(r, module_rewards),
            terminated=terminated.astype(jnp.float32),
        )
        if agent.kind != "none":
            item.update(arb_obs=obs.arbitrator, next_arb_obs=next_obs.arbitrator, reward=r, weights=w)
        return item

    def init(key: jax.Array, env_params: Any) -> Runner:
        k_env, k_mod, k_arb, key = jax.random.split(key, 4)
        obs, env_state = env.reset(k_env, env_params)
        modules = agent.modules.init(k_mod)
        for index, params in pretrained.items():
            modules = agent.modules.with_params(modules, index, params)
        arbitrator = agent.arbitrator.init(k_arb) if agent.arbitrator is not None else None
        zero = jnp.zeros((), jnp.float32)
        example = transition(obs, jnp.zeros((agent.num_modules,)), jnp.zeros((), jnp.int32), zero,
                             jnp.zeros((env.num_modules,)), jnp.zeros((), bool), obs)
        return Runner(Learners(modules, arbitrator), replay.init(example, c.buffer_size), env_state, obs,
                      zero, zero, key)

    def update(learners: Learners, memory: replay.Replay, key: jax.Array) -> tuple[Learners, jax.Array, jax.Array]:
        k = agent.num_modules
        with jax.named_scope("replay_sample"):
            index = replay.sample_indices(memory, key, (k + 1, c.batch_size))  # one draw for every learner
            data, rows, module = memory.data, index[:k], jnp.arange(k)[:, None]
            modules_batch = QBatch(  # module i reads its own phi_i and r_i from its own minibatch
                obs=data["module_obs"][rows, module],
                action=data["action"][rows],
                reward=data["module_rewards"][rows, module],
                discount=c.module_gamma * (1.0 - data["terminated"][rows]),
                next_obs=data["next_module_obs"][rows, module],
            )
        with jax.named_scope("module_update"):
            modules, module_loss = agent.modules.update(learners.modules, modules_batch)
        arbitrator, arbitrator_loss = learners.arbitrator, jnp.zeros(())
        if agent.kind != "none":
            with jax.named_scope("replay_sample"):
                b = replay.gather(memory, index[k])
            discount = c.arbitrator_gamma * (1.0 - b["terminated"])
            with jax.named_scope("arbitrator_update"):
                if agent.kind == "ddpg":
                    arbitrator, arbitrator_loss = agent.arbitrator.update(
                        arbitrator, DDPGBatch(b["arb_obs"], b["weights"], b["reward"], discount, b["next_arb_obs"]))
                else:
                    arbitrator, loss = agent.arbitrator.update(arbitrator, QBatch(
                        b["arb_obs"][None], jnp.argmax(b["weights"], -1)[None], b["reward"][None], discount[None],
                        b["next_arb_obs"][None]))
                    arbitrator_loss = loss[0]
        return Learners(modules, arbitrator), module_loss, arbitrator_loss

    def train_step(runner: Runner, env_params: Any, t: jax.Array) -> tuple[Runner, dict[str, jax.Array]]:
        key, k_act, k_env, k_update = jax.random.split(runner.key, 4)
        with jax.named_scope("act"):
            w, action = agent.act(runner.learners, runner.obs, k_act, epsilon(t))
        with jax.named_scope("env_step"):
            obs, env_state, r, terminated, truncated, info = env.step(k_env, runner.env_state, action, env_params)
        with jax.named_scope("replay_add"):
            memory = replay.add(runner.memory, transition(runner.obs, w, action, r, info["module_rewards"],
                                                           terminated, info["final_observation"]))
        ready = t >= jnp.maximum(c.learning_starts, c.batch_size)  # t is not batched: a real branch under vmap
        learners, module_loss, arbitrator_loss = jax.lax.cond(
            ready, lambda: update(runner.learners, memory, k_update),
            lambda: (runner.learners, jnp.zeros((agent.num_modules,)), jnp.zeros(())))
        episode_return = runner.episode_return + r
        episode_length = runner.episode_length + 1
        done = jnp.logical_or(terminated, truncated)
        stats = dict(done=done.astype(jnp.float32), episode_return=jnp.where(done, episode_return, 0.0),
                     episode_length=jnp.where(done, episode_length, 0.0), module_loss=module_loss,
                     arbitrator_loss=arbitrator_loss)
        runner = Runner(learners, memory, env_state, obs, jnp.where(done, 0.0, episode_return),
                        jnp.where(done, 0.0, episode_length), key)
        return runner, stats

    return agent, init, train_step


def learning_rates(c: TrainConfig) -> tuple[Any, Any, Any]:
    """(module, arbitrator, DDPG actor or None) learning rates or schedules of a config."""
    module_lr = learning_rate(c.module_lr, c.lr_schedule, c.lr_decay_steps, c.module_lr_exponent)
    arbitrator_lr = learning_rate(c.arbitrator_lr, c.lr_schedule, c.lr_decay_steps, c.arbitrator_lr_exponent)
    actor_lr = None if c.actor_lr is None else learning_rate(c.actor_lr, c.lr_schedule, c.lr_decay_steps,
                                                              c.arbitrator_lr_exponent)
    return module_lr, arbitrator_lr, actor_lr


def run_steps(train_step: Callable, runner: Any, env_params: Any, steps: jax.Array) -> tuple[Any, dict[str, jax.Array]]:
    """`train_step` for every global step in `steps` (one scan); returns the runner and the summed step stats."""

    def step(carry, t):
        runner, totals = carry
        runner, stats = train_step(runner, env_params, t)
        return (runner, jax.tree.map(jnp.add, totals, stats)), None

    _, example = jax.eval_shape(train_step, runner, env_params, jnp.zeros((), jnp.int32))
    totals = jax.tree.map(lambda x: jnp.zeros(x.shape, x.dtype), example)
    (runner, totals), _ = jax.lax.scan(step, (runner, totals), steps)
    return runner, totals


# Metrics that are NaN by design (no training episode finished in that epoch): not checked by `is_healthy`.
MAY_BE_NAN = ("train_return", "train_length")


def is_healthy(learners: Any, metrics: dict[str, jax.Array]) -> jax.Array:
    """True when every parameter, optimiser state and (non-optional) epoch metric is finite: the NaN/Inf guard."""
    checked = [learners] + [v for k, v in metrics.items() if k not in MAY_BE_NAN]
    leaves = [jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(checked) if jnp.issubdtype(x.dtype, jnp.inexact)]
    return jnp.all(jnp.stack(leaves)) if leaves else jnp.bool_(True)


def train_metrics(totals: dict[str, jax.Array], updates: jax.Array) -> dict[str, jax.Array]:
    """An epoch's training metrics from `run_steps`'s summed stats; `updates`: learning updates made.

    `train_return` / `train_length` are NaN when no training episode finished in the epoch.
    """
    episodes = jnp.maximum(totals["done"], 1.0)
    return dict(
        train_return=jnp.where(totals["done"] > 0, totals["episode_return"] / episodes, jnp.nan),
        train_length=jnp.where(totals["done"] > 0, totals["episode_length"] / episodes, jnp.nan),
        train_episodes=totals["done"],
        module_loss=totals["module_loss"] / updates,
        arbitrator_loss=totals["arbitrator_loss"] / updates,
    )


def make_epoch_fns(
    config: TrainConfig, env: Any, pretrained: dict[int, Any] | None = None
) -> tuple[Agent, Callable, Callable]:
    """(agent, init(key, params) -> Runner, epoch(runner, params, epoch_index) -> (Runner, metrics)).

    One epoch: `train_steps_per_epoch` calls of `train_step`, then the test episodes.
    """
    c = config
    agent, init, train_step = make_train_step(config, env, pretrained)
    epsilon = optax.linear_schedule(c.epsilon_start, c.epsilon_end, c.epsilon_decay_steps)

    @jax.named_scope("test_episodes")
    def evaluate(learners: Learners, env_params: Any, key: jax.Array) -> dict[str, jax.Array]:
        """`test_episodes` greedy episodes side by side, each run to its end."""
        n = c.test_episodes
        k_reset, key = jax.random.split(key)
        obs, states = jax.vmap(env.reset, (0, None))(jax.random.split(k_reset, n), env_params)
        zeros = jnp.zeros((n,), jnp.float32)
        carry = (obs, states, jnp.ones((n,), bool), zeros, zeros, jnp.zeros((n, agent.num_modules)), key)

        def step_without_reset(key, state, action, params):
            """gymnax's `step` (the same `step_env` call and key) without its auto-reset: a test episode
            ends at its first done, and a reset computed on every step was most of a test step on a
            Bunny World with 150 food (its reset checks 632 candidate points against every wall)."""
            env.check_inputs(action, params)
            key_step, _ = jax.random.split(key)
            obs, state, r, terminated, _ = env.step_env(key_step, state, action, params)
            return obs, state, r, terminated, env.is_truncated(state, params)

        def body(carry):
            obs, states, alive, ret, length, w_sum, key = carry
            key, k_env = jax.random.split(key)
            w, action = jax.vmap(agent.act, (None, 0, None, None))(learners, obs, key, 0.0)
            obs, states, r, terminated, truncated = jax.vmap(step_without_reset, (0, 0, 0, None))(
                jax.random.split(k_env, n), states, action, env_params)
            live = alive.astype(jnp.float32)
            return (obs, states, alive & ~(terminated | truncated), ret + r * live, length + live,
                    w_sum + w * live[:, None], key)

        _, _, _, ret, length, w_sum, _ = jax.lax.while_loop(lambda carry: jnp.any(carry[2]), body, carry)
        return dict(test_return=ret.mean(), test_length=length.mean(), weights=w_sum.sum(0) / length.sum())

    def epoch(runner: Runner, env_params: Any, epoch_index: jax.Array) -> tuple[Runner, dict[str, jax.Array]]:
        steps = epoch_index * c.train_steps_per_epoch + jnp.arange(c.train_steps_per_epoch)
        runner, totals = run_steps(train_step, runner, env_params, steps)
        key, k_test = jax.random.split(runner.key)
        runner = runner.replace(key=key)
        updates = jnp.clip(steps[-1] + 1 - jnp.maximum(c.learning_starts, c.batch_size), 1, c.train_steps_per_epoch)
        metrics = dict(
            **train_metrics(totals, updates),
            epsilon=epsilon(steps[-1]),
            env_steps=(steps[-1] + 1).astype(jnp.float32),
            **evaluate(runner.learners, env_params, k_test),
        )
        return runner, metrics

    return agent, init, epoch


def make_train(
    config: TrainConfig, env: Any, pretrained: dict[int, Any] | None = None
) -> Callable[[jax.Array, Any], tuple[Learners, dict[str, jax.Array]]]:
    """A pure `train(key, env_params) -> (learners, metrics)`; metrics leaves are [num_epochs, ...]."""
    _, init, epoch = make_epoch_fns(config, env, pretrained)

    def train(key: jax.Array, env_params: Any) -> tuple[Learners, dict[str, jax.Array]]:
        runner = init(key, env_params)
        runner, metrics = jax.lax.scan(lambda r, e: epoch(r, env_params, e), runner, jnp.arange(config.num_epochs))
        return runner.learners, metrics

    return train
