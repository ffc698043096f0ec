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

One trainer serves every domain (`make_loop`: one `init`, `train_step`, `update`,
epoch and test loop); what differs between the vector envs and Qbert's pixels
sits behind two seams:

* **Replay** (`add(memory, Step)`, `sample(memory, key, batch_size) -> Minibatch`,
  one independent minibatch per learner): `FlatReplay` here, a flat store of
  every transition's module inputs, rewards and arbitrator fields
  (`gracias_jax.replay`); `gracias_jax.atari.FrameReplay`, a ring of single
  frames whose stacks are rebuilt at sampling time.
* **Env batching** (reset, act-and-step, test games): `VmapRuns` here, one env
  per run and one game per env (runs are vmapped from outside);
  `gracias_jax.atari.BatchedGames`, one batched ALE env playing E games per run
  (one update per vector step of E env steps), test games on a second env.

The learning rule (`update`: the losses through `QLearner` / `DDPGLearner`) and
acting (`Agent.act`, `joint_action`) exist once, for all domains.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Protocol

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


# --------------------------------------------------------------------------------------------
# The replay seam: what a step hands to the memory, and what a learner draws from it


@struct.dataclass
class Step:
    """One env step as the replay stores it (a leading [E] axis on every field for batched games)."""

    obs: Any  # the observation acted on
    weights: jax.Array  # the executed w [K]
    action: jax.Array
    reward: jax.Array  # the global reward
    module_rewards: jax.Array  # the env's module rewards [M]
    terminated: jax.Array
    next_obs: Any  # the observation the step led to, before any auto-reset
    is_reset_step: Any = None  # batched ALE games: the step only reset a finished game (no transition)


@struct.dataclass
class ArbitratorMinibatch:
    """The arbitrator's own minibatch [B, ...]."""

    obs: Any
    weights: jax.Array  # the executed w [B, K]
    reward: jax.Array  # the global reward
    terminated: jax.Array  # float 0/1
    next_obs: Any


@struct.dataclass
class Minibatch:
    """One independent minibatch per learner: row i of every module field [K, B, ...] is module i's."""

    obs: jax.Array  # module i's input phi_i(s)
    action: jax.Array
    reward: jax.Array  # module i's reward
    terminated: jax.Array  # float 0/1
    next_obs: jax.Array
    arbitrator: ArbitratorMinibatch | None  # None for agents without an arbitrator


class ReplaySeam(Protocol):
    """Where transitions live: `FlatReplay` (vector domains), `atari.FrameReplay` (pixels)."""

    def init(self, first_obs: Any) -> Any: ...  # an empty memory; `first_obs` is the observation after reset
    def add(self, memory: Any, step: Step) -> Any: ...
    def sample(self, memory: Any, key: jax.Array, batch_size: int) -> Minibatch: ...


@dataclass(frozen=True)
class FlatReplay:
    """Vector domains: one flat store (`gracias_jax.replay`) of every transition's module inputs and
    rewards (already per module) and, for arbitrated agents, the arbitrator's fields."""

    agent: Agent
    capacity: int

    def item(self, step: Step) -> dict[str, jax.Array]:
        agent = self.agent
        item = dict(
            module_obs=agent.module_obs(step.obs), next_module_obs=agent.module_obs(step.next_obs),
            action=step.action.astype(jnp.int32), module_rewards=agent.module_rewards(step.reward, step.module_rewards),
            terminated=step.terminated.astype(jnp.float32),
        )
        if agent.kind != "none":
            item.update(arb_obs=step.obs.arbitrator, next_arb_obs=step.next_obs.arbitrator, reward=step.reward,
                        weights=step.weights)
        return item

    def init(self, first_obs: Any) -> replay.Replay:
        example = Step(obs=first_obs, weights=jnp.zeros((self.agent.num_modules,)), action=jnp.zeros((), jnp.int32),
                       reward=jnp.zeros((), jnp.float32), module_rewards=jnp.zeros((self.agent.env.num_modules,)),
                       terminated=jnp.zeros((), bool), next_obs=first_obs)
        return replay.init(self.item(example), self.capacity)

    def add(self, memory: replay.Replay, step: Step) -> replay.Replay:
        return replay.add(memory, self.item(step))

    def sample(self, memory: replay.Replay, key: jax.Array, batch_size: int) -> Minibatch:
        k = self.agent.num_modules
        index = replay.sample_indices(memory, key, (k + 1, batch_size))  # one draw for every learner
        data, rows, module = memory.data, index[:k], jnp.arange(k)[:, None]
        arbitrator = None
        if self.agent.kind != "none":
            b = replay.gather(memory, index[k])
            arbitrator = ArbitratorMinibatch(b["arb_obs"], b["weights"], b["reward"], b["terminated"],
                                             b["next_arb_obs"])
        return Minibatch(  # module i reads its own phi_i and r_i from its own minibatch
            obs=data["module_obs"][rows, module], action=data["action"][rows],
            reward=data["module_rewards"][rows, module], terminated=data["terminated"][rows],
            next_obs=data["next_module_obs"][rows, module], arbitrator=arbitrator)


# --------------------------------------------------------------------------------------------
# The learning rule, once for every domain


def update(agent: Agent, learners: Learners, batch: Minibatch) -> tuple[Learners, jax.Array, jax.Array]:
    """One gradient step of every learner, each on its own minibatch: (learners, module losses [K], arbitrator loss)."""
    c = agent.config
    with jax.named_scope("module_update"):
        modules, module_loss = agent.modules.update(learners.modules, QBatch(
            batch.obs, batch.action, batch.reward, c.module_gamma * (1.0 - batch.terminated), batch.next_obs))
    arbitrator, arbitrator_loss = learners.arbitrator, jnp.zeros(())
    if agent.kind != "none":
        b = batch.arbitrator
        discount = c.arbitrator_gamma * (1.0 - b.terminated)
        with jax.named_scope("arbitrator_update"):
            if agent.kind == "ddpg":
                arbitrator, arbitrator_loss = agent.arbitrator.update(
                    arbitrator, DDPGBatch(b.obs, b.weights, b.reward, discount, b.next_obs))
            else:  # Arbi-Q: a DQN whose actions are module indices
                arbitrator, loss = agent.arbitrator.update(arbitrator, QBatch(
                    b.obs[None], jnp.argmax(b.weights, -1)[None], b.reward[None], discount[None], b.next_obs[None]))
                arbitrator_loss = loss[0]
    return Learners(modules, arbitrator), module_loss, arbitrator_loss


def init_learners(agent: Agent, k_modules: jax.Array, k_arbitrator: jax.Array, pretrained: dict[int, Any]) -> Learners:
    modules = agent.modules.init(k_modules)
    for index, params in pretrained.items():
        modules = agent.modules.with_params(modules, index, params)
    arbitrator = agent.arbitrator.init(k_arbitrator) if agent.arbitrator is not None else None
    return Learners(modules, arbitrator)


# --------------------------------------------------------------------------------------------
# The env-batching seam: how runs, games and test episodes are laid out


class BatchingSeam(Protocol):
    """How acting is batched: `VmapRuns` (vector domains), `atari.BatchedGames` (one ALE env, E games).

    The key layout (`init_keys`, `step_keys`) and the epsilon reported are each domain's as its
    trainer had them before the two trainers merged, so that earlier runs replay bit for bit."""

    num_games: int  # games stepped per train step (one "vector step"); counts in the config are env steps
    max_test_steps: int | None  # None: every test episode runs to its end
    report_updates: bool  # add the epoch's `updates` count to the metrics (and average the losses over it)
    epsilon_after_epoch: bool  # report epsilon after the epoch's last step (else at that step)

    def init_keys(self, key: jax.Array) -> tuple[jax.Array, ...]: ...  # (env, modules, arbitrator, carry)
    def reset(self, key: jax.Array, env_params: Any) -> tuple[Any, Any]: ...  # (obs, env_state)
    def runner(self, learners: Learners, memory: Any, obs: Any, env_state: Any, key: jax.Array) -> Any: ...
    def step_keys(self, key: jax.Array) -> tuple[jax.Array, ...]: ...  # (carry, act, env, update)
    def act_and_step(self, agent: Agent, runner: Any, k_act: jax.Array, k_env: jax.Array, epsilon: jax.Array,
                     env_params: Any) -> tuple[Any, Step, dict[str, jax.Array]]: ...
    def test_reset(self, key: jax.Array, env_params: Any) -> tuple[Any, Any]: ...  # test games' (obs, state)
    def test_step(self, key: jax.Array, state: Any, action: jax.Array,
                  env_params: Any) -> tuple[Any, Any, jax.Array, jax.Array, jax.Array]: ...


@dataclass(frozen=True)
class VmapRuns:
    """Vector domains: one env per run, one game per env; a grid vmaps whole runs from outside.
    Test episodes are `test_episodes` copies of the env, vmapped, each run to its end."""

    env: Any
    test_episodes: int
    num_games: int = 1
    max_test_steps: int | None = None
    report_updates: bool = False
    epsilon_after_epoch: bool = False

    def init_keys(self, key: jax.Array) -> tuple[jax.Array, ...]:
        return tuple(jax.random.split(key, 4))

    def reset(self, key: jax.Array, env_params: Any) -> tuple[Any, Any]:
        return self.env.reset(key, env_params)

    def runner(self, learners: Learners, memory: Any, obs: Any, env_state: Any, key: jax.Array) -> Runner:
        zero = jnp.zeros((), jnp.float32)
        return Runner(learners, memory, env_state, obs, zero, zero, key)

    def step_keys(self, key: jax.Array) -> tuple[jax.Array, ...]:
        key, k_act, k_env, k_update = jax.random.split(key, 4)
        return key, k_act, k_env, k_update

    def act_and_step(self, agent: Agent, runner: Runner, k_act: jax.Array, k_env: jax.Array, epsilon: jax.Array,
                     env_params: Any) -> tuple[Runner, Step, dict[str, jax.Array]]:
        with jax.named_scope("act"):
            w, action = agent.act(runner.learners, runner.obs, k_act, epsilon)
        with jax.named_scope("env_step"):
            obs, env_state, r, terminated, truncated, info = self.env.step(k_env, runner.env_state, action, env_params)
        step = Step(runner.obs, w, action, r, info["module_rewards"], terminated, info["final_observation"])
        episode_return = runner.episode_return + r
        episode_length = runner.episode_length + 1
        done = jnp.logical_or(terminated, truncated)
        stats = dict(done=done.astype(jnp.float32), episode_return=jnp.where(done, episode_return, 0.0),
                     episode_length=jnp.where(done, episode_length, 0.0))
        runner = runner.replace(env_state=env_state, obs=obs, episode_return=jnp.where(done, 0.0, episode_return),
                                episode_length=jnp.where(done, 0.0, episode_length))
        return runner, step, stats

    def test_reset(self, key: jax.Array, env_params: Any) -> tuple[Any, Any]:
        return jax.vmap(self.env.reset, (0, None))(jax.random.split(key, self.test_episodes), env_params)

    def test_step(self, key: jax.Array, state: Any, action: jax.Array,
                  env_params: Any) -> tuple[Any, Any, jax.Array, jax.Array, jax.Array]:
        env = self.env

        def step_without_reset(key, state, action, params):
            """gymnax's `step` (the same `step_env` call and key) without its auto-reset: a test episode
            ends at its first done, and a reset computed on every step was most of a test step on a
            Bunny World with 150 food (its reset checks 632 candidate points against every wall)."""
            env.check_inputs(action, params)
            key_step, _ = jax.random.split(key)
            obs, state, r, terminated, _ = env.step_env(key_step, state, action, params)
            return obs, state, r, terminated, env.is_truncated(state, params)

        return jax.vmap(step_without_reset, (0, 0, 0, None))(
            jax.random.split(key, self.test_episodes), state, action, env_params)


# --------------------------------------------------------------------------------------------
# The trainer: init, train_step, epoch (train steps, then test games), for any pair of seams


def check_pretrained(config: TrainConfig, pretrained: dict[int, Any] | None) -> dict[int, Any]:
    pretrained = dict(pretrained or {})
    missing = [i for i, f in enumerate(config.frozen_modules) if f and i not in pretrained]
    if missing:
        raise ValueError(f"modules {missing} are frozen but no pre-trained parameters were given for them.")
    return pretrained


def make_loop(
    agent: Agent, memory: ReplaySeam, batching: BatchingSeam, pretrained: dict[int, Any] | None = None
) -> tuple[Callable, Callable, Callable]:
    """(init(key, params) -> runner, train_step(runner, params, t) -> (runner, step_stats),
    epoch(runner, params, epoch_index) -> (runner, metrics)) for `agent` on the two seams.

    `train_step` is one vector step (one action in each of the `batching.num_games` games) with
    one update of every learner; `t` counts vector steps and must not be batched (it decides
    epsilon and whether learning has started, the same for every run of a grid). One epoch is
    `train_steps_per_epoch / num_games` train steps, then greedy test games.
    """
    c, e = agent.config, batching.num_games
    pretrained = check_pretrained(c, pretrained)
    epsilon = optax.linear_schedule(c.epsilon_start, c.epsilon_end, c.epsilon_decay_steps)
    start_after = max(c.learning_starts, c.batch_size)  # env steps before the first update
    no_update = lambda learners: (learners, jnp.zeros((agent.num_modules,)), jnp.zeros(()))  # noqa: E731

    def init(key: jax.Array, env_params: Any) -> Any:
        k_env, k_modules, k_arbitrator, key = batching.init_keys(key)
        obs, env_state = batching.reset(k_env, env_params)
        learners = init_learners(agent, k_modules, k_arbitrator, pretrained)
        return batching.runner(learners, memory.init(obs), obs, env_state, key)

    def learn(learners: Learners, replay_memory: Any, key: jax.Array) -> tuple[Learners, jax.Array, jax.Array]:
        with jax.named_scope("replay_sample"):
            batch = memory.sample(replay_memory, key, c.batch_size)
        return update(agent, learners, batch)

    def train_step(runner: Any, env_params: Any, t: jax.Array) -> tuple[Any, dict[str, jax.Array]]:
        key, k_act, k_env, k_update = batching.step_keys(runner.key)
        env_steps = t * e  # before this step
        runner, step, stats = batching.act_and_step(agent, runner, k_act, k_env, epsilon(env_steps), env_params)
        with jax.named_scope("replay_add"):
            replay_memory = memory.add(runner.memory, step)
        ready = env_steps >= start_after  # t is not batched: a real branch under vmap
        learners, module_loss, arbitrator_loss = jax.lax.cond(
            ready, lambda: learn(runner.learners, replay_memory, k_update), lambda: no_update(runner.learners))
        stats = dict(**stats, module_loss=module_loss, arbitrator_loss=arbitrator_loss,
                     updates=ready.astype(jnp.float32))
        return runner.replace(learners=learners, memory=replay_memory, key=key), stats

    @jax.named_scope("test_episodes")
    def evaluate(learners: Learners, env_params: Any, key: jax.Array) -> dict[str, jax.Array]:
        """Greedy games (epsilon 0, no noise on w, no learning) until each has finished once, or
        `max_test_steps` steps; an unfinished game counts with its score so far."""
        k_reset, key = jax.random.split(key)
        obs, state = batching.test_reset(k_reset, env_params)
        n = jax.tree.leaves(obs)[0].shape[0]
        zeros = jnp.zeros((n,), jnp.float32)
        carry = (obs, state, jnp.ones((n,), bool), zeros, zeros, jnp.zeros((n, agent.num_modules)),
                 jnp.zeros((), jnp.int32), key)

        def go_on(carry):
            alive, i = carry[2], carry[6]
            return jnp.any(alive) if batching.max_test_steps is None else jnp.any(alive) & (i < batching.max_test_steps)

        def body(carry):
            obs, state, alive, ret, length, w_sum, i, key = carry
            key, k_step = jax.random.split(key)  # at epsilon 0 no acting key is used: greedy w and action
            w, action = jax.vmap(agent.act, (None, 0, 0, None))(learners, obs, jax.random.split(k_step, n), 0.0)
            obs, state, r, terminated, truncated = batching.test_step(k_step, state, action, env_params)
            live = alive.astype(jnp.float32)
            return (obs, state, alive & ~(terminated | truncated), ret + r * live, length + live,
                    w_sum + w * live[:, None], i + 1, key)

        _, _, alive, ret, length, w_sum, _, _ = jax.lax.while_loop(go_on, body, carry)
        metrics = dict(test_return=ret.mean(), test_length=length.mean(),
                       weights=w_sum.sum(0) / jnp.maximum(length.sum(), 1.0))
        if batching.max_test_steps is not None:
            metrics["test_finished"] = 1.0 - alive.mean()
        return metrics

    vector_steps = c.train_steps_per_epoch // e
    first_update = -(-start_after // e)  # the first train step that updates (ceil)

    def epoch(runner: Any, env_params: Any, epoch_index: jax.Array) -> tuple[Any, dict[str, jax.Array]]:
        ts = epoch_index * vector_steps + jnp.arange(vector_steps)
        runner, totals = run_steps(train_step, runner, env_params, ts)
        key, k_test = jax.random.split(runner.key)
        runner = runner.replace(key=key)
        env_steps = (ts[-1] + 1) * e
        # Each domain divides the summed losses by the count of updates as its trainer did before the
        # two merged, the float32 sum of the step stats (Qbert) or the int count: XLA:CPU may round the
        # two quotients apart in the last bit (it can turn x / float into x * (1 / float)), and the
        # references pin both (tests/test_references.py, tests/test_qbert_train.py).
        if batching.report_updates:
            metrics = dict(**train_metrics(totals, jnp.maximum(totals["updates"], 1.0)), updates=totals["updates"])
        else:
            metrics = train_metrics(totals, jnp.clip(ts[-1] + 1 - first_update, 1, vector_steps))
        metrics.update(
            epsilon=epsilon(env_steps if batching.epsilon_after_epoch else env_steps - e),
            env_steps=env_steps.astype(jnp.float32),
            **evaluate(runner.learners, env_params, k_test),
        )
        return runner, metrics

    return init, train_step, epoch


def make_vector_loop(
    config: TrainConfig, env: Any, pretrained: dict[int, Any] | None = None
) -> tuple[Agent, Callable, Callable, Callable]:
    """(agent, init, train_step, epoch) of `make_loop` on a vector env (`FlatReplay`, `VmapRuns`)."""
    check_pretrained(config, pretrained)
    example_obs, _ = env.reset(jax.random.PRNGKey(0), env.default_params)
    agent = make_agent(config, env, example_obs)
    init, train_step, epoch = make_loop(agent, FlatReplay(agent, config.buffer_size),
                                        VmapRuns(env, config.test_episodes), pretrained)
    return agent, init, train_step, epoch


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
    agent, init, train_step, _ = make_vector_loop(config, env, pretrained)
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
    agent, init, _, epoch = make_vector_loop(config, env, pretrained)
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
