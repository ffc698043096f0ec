"""Each learner's update against a numpy hand computation, with non-trivial inputs: distinct online
and target networks, discount 0.9, terminal and truncated steps. The compiled-run tests of
test_trainer.py compare the code with itself; these check the learning rule."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gracias_jax as gj
from gracias_jax import replay
from gracias_jax.agent import joint_action, make_agent
from gracias_jax.learners import DDPGBatch, DDPGLearner, QBatch, QLearner
from gracias_jax.networks import normalize_weights
from tests.chain_env import Chain
from tests.helpers import GAMMA, actor_w, assert_trees_close, critic_q, leaves, mlp, trees_equal
from tests.hop_env import Hop, HopParams

# --- numpy forward passes of the flax MLPs (the rest in tests/helpers.py) ---------------------


def module_q(params: dict, net: int, x: np.ndarray) -> np.ndarray:
    """Q of stacked module `net` (QLearner parameters, every leaf [K, ...])."""
    return mlp(jax.tree.map(lambda p: np.asarray(p)[net], params["params"]), x)


# --- Double-DQN ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def dqn():
    learner = QLearner(num_nets=2, obs_dim=3, num_actions=4, hidden=(6,), learning_rate=1e-2, target_update_period=3)
    state = learner.init(jax.random.PRNGKey(0))
    state = state.replace(target_params=learner.init(jax.random.PRNGKey(1)).params)  # a target unlike the online net
    rng = np.random.default_rng(0)
    k, b = 2, 16
    terminated = rng.random((k, b)) < 0.3
    batch = QBatch(
        obs=jnp.asarray(rng.normal(size=(k, b, 3)), jnp.float32),
        action=jnp.asarray(rng.integers(0, 4, (k, b)), jnp.int32),
        reward=jnp.asarray(rng.normal(size=(k, b)), jnp.float32),
        discount=jnp.asarray(GAMMA * (1.0 - terminated), jnp.float32),
        next_obs=jnp.asarray(rng.normal(size=(k, b, 3)) * 3.0, jnp.float32),
    )
    return learner, state, batch


def test_double_dqn_loss_matches_numpy(dqn):
    learner, state, batch = dqn
    _, per_net = learner.loss(state.params, state.target_params, batch)
    for i in range(2):
        q = module_q(state.params, i, batch.obs[i])
        q_next_online = module_q(state.params, i, batch.next_obs[i])
        q_next_target = module_q(state.target_params, i, batch.next_obs[i])
        # the test needs the two networks to disagree on the next action somewhere
        assert np.any(q_next_online.argmax(1) != q_next_target.argmax(1))
        best = q_next_online.argmax(1)  # chosen by the online net, valued by the target net
        y = np.asarray(batch.reward[i]) + np.asarray(batch.discount[i]) * q_next_target[np.arange(16), best]
        expected = np.mean(0.5 * (y - q[np.arange(16), np.asarray(batch.action[i])]) ** 2)
        np.testing.assert_allclose(per_net[i], expected, rtol=1e-5)


def test_dqn_target_is_copied_every_period_and_frozen_between(dqn):
    learner, state, batch = dqn
    update = jax.jit(learner.update)
    for n in range(1, 8):
        before = state
        state, _ = update(state, batch)
        assert int(state.updates) == n
        assert not trees_equal(state.params, before.params)
        if n % learner.target_update_period == 0:
            assert trees_equal(state.target_params, state.params), n
        else:
            assert trees_equal(state.target_params, before.target_params), n


# --- DDPG ------------------------------------------------------------------------------------

TAU = 0.1


@pytest.fixture(scope="module")
def ddpg():
    learner = DDPGLearner(obs_dim=3, num_modules=2, hidden=(6,), learning_rate=1e-3, tau=TAU)
    state = learner.init(jax.random.PRNGKey(0))
    other = learner.init(jax.random.PRNGKey(1))
    state = state.replace(target_actor=other.actor, target_critic=other.critic)
    rng = np.random.default_rng(1)
    b = 16
    terminated = rng.random(b) < 0.3
    batch = DDPGBatch(
        obs=jnp.asarray(rng.normal(size=(b, 3)), jnp.float32),
        weights=jnp.asarray(rng.random((b, 2)), jnp.float32),
        reward=jnp.asarray(rng.normal(size=b), jnp.float32),
        discount=jnp.asarray(GAMMA * (1.0 - terminated), jnp.float32),
        next_obs=jnp.asarray(rng.normal(size=(b, 3)) * 3.0, jnp.float32),
    )
    new_state, loss = jax.jit(learner.update)(state, batch)
    return learner, state, batch, new_state, loss


def test_ddpg_critic_loss_matches_numpy(ddpg):
    _, state, batch, _, loss = ddpg
    x, x_next = np.asarray(batch.obs), np.asarray(batch.next_obs)
    q_next = critic_q(state.target_critic, x_next, actor_w(state.target_actor, x_next))
    y = np.asarray(batch.reward) + np.asarray(batch.discount) * q_next
    expected = np.mean((y - critic_q(state.critic, x, np.asarray(batch.weights))) ** 2)
    np.testing.assert_allclose(loss, expected, rtol=1e-5)
    # the online networks would give another number: the test tells them apart
    q_online = critic_q(state.critic, x_next, actor_w(state.actor, x_next))
    assert not np.allclose(q_online, q_next, atol=1e-3)


def test_ddpg_actor_steps_up_the_critic(ddpg):
    """Adam's first step is lr * sign(gradient): every actor parameter moves the way that raises
    the (updated) critic's Q(s, mu(s))."""
    learner, state, batch, new_state, _ = ddpg

    def q_of_actor(actor):
        return learner.critic.apply(new_state.critic, batch.obs, learner.actor.apply(actor, batch.obs)).mean()

    ascent = leaves(jax.grad(q_of_actor)(state.actor))
    step = [new - old for new, old in zip(leaves(new_state.actor), leaves(state.actor))]
    moved = 0
    for g, s in zip(ascent, step):
        big = np.abs(g) > 1e-5
        np.testing.assert_allclose(s[big], 1e-3 * np.sign(g[big]), rtol=1e-2)
        moved += big.sum()
    assert moved > 10
    assert q_of_actor(new_state.actor) > q_of_actor(state.actor)


def test_ddpg_targets_are_soft_updated_leaf_by_leaf(ddpg):
    _, state, _, new_state, _ = ddpg
    for name in ("actor", "critic"):
        new, old_target = getattr(new_state, name), getattr(state, f"target_{name}")
        expected = jax.tree.map(lambda n, o: TAU * np.asarray(n) + (1 - TAU) * np.asarray(o), new, old_target)
        assert_trees_close(getattr(new_state, f"target_{name}"), expected, rtol=1e-5, atol=1e-7)
        assert not trees_equal(getattr(new_state, f"target_{name}"), old_target)


# --- replay ----------------------------------------------------------------------------------


def test_replay_samples_only_stored_items_and_reaches_every_slot():
    memory = replay.init(dict(x=jnp.zeros(())), 64)
    add = jax.jit(replay.add)
    for i in range(5):
        memory = add(memory, dict(x=jnp.float32(i + 1)))
    draws = np.asarray(replay.sample_indices(memory, jax.random.PRNGKey(0), (3, 4000)))
    assert draws.max() < 5 and set(draws.ravel()) == set(range(5))
    # each learner's row is its own draw: rows differ and are uncorrelated
    assert not np.array_equal(draws[0], draws[1])
    assert abs(np.corrcoef(draws[0], draws[1])[0, 1]) < 0.1
    for i in range(5, 70):  # wrap: items 65..70 overwrite the oldest slots
        memory = add(memory, dict(x=jnp.float32(i + 1)))
    assert int(memory.size) == 64 and int(memory.position) == 70 % 64
    np.testing.assert_array_equal(memory.data["x"][:6], np.arange(65, 71))
    draws = np.asarray(replay.sample_indices(memory, jax.random.PRNGKey(1), (4000,)))
    assert set(draws) == set(range(64))


# --- acting ----------------------------------------------------------------------------------


def test_all_zero_weights_act_as_equal_weights():
    """The zero-weight rule (docs/deviations.md): w = 0 is GM-Q's joint action, not action 0."""
    q = np.random.default_rng(2).normal(size=(20, 3, 7)).astype(np.float32)  # 20 states, 3 modules, 7 actions
    act = jax.jit(jax.vmap(joint_action, (None, 0)))
    zero = act(jnp.zeros(3), q)
    np.testing.assert_array_equal(zero, act(jnp.ones(3), q))
    np.testing.assert_array_equal(zero, act(jnp.full(3, 1 / 3), q))  # uniform weights
    np.testing.assert_array_equal(zero, q.sum(1).argmax(1))
    assert len(set(np.asarray(zero))) > 1  # not a forced action
    w = normalize_weights(jnp.zeros(3))
    np.testing.assert_allclose(w, np.full(3, 1 / 3), rtol=1e-6)
    assert np.all(np.isfinite(jax.grad(lambda w: normalize_weights(w)[0])(jnp.zeros(3))))


@pytest.fixture(scope="module")
def chain_agents():
    env = Chain()
    obs, _ = env.reset(jax.random.PRNGKey(0), env.default_params)
    agents = {}
    for name in ("gracias", "arbiq"):
        agent = make_agent(gj.make_config(agent=name, module_hidden=(8,), arbitrator_hidden=(8,)), env, obs)
        learners = jax.jit(
            lambda k1, k2, agent=agent: gj.agent.Learners(agent.modules.init(k1), agent.arbitrator.init(k2))
        )(jax.random.PRNGKey(1), jax.random.PRNGKey(2))
        agents[name] = agent, learners, jax.jit(jax.vmap(agent.act, (None, None, 0, None)))
    return obs, agents


def test_gracias_acts_on_the_actors_weights_and_noisy_weights_stay_in_the_unit_box(chain_agents):
    obs, agents = chain_agents
    agent, learners, act = agents["gracias"]
    keys = jax.random.split(jax.random.PRNGKey(3), 256)
    actor = agent.arbitrator.learner.weights(learners.arbitrator.actor, obs.arbitrator)
    q = agent.modules.q_values(learners.modules.params, agent.module_obs(obs))
    w, action = act(learners, obs, keys, 0.0)
    # epsilon 0: the actor's w, to 1e-6 (the vmapped, jitted act and the eager actor are two compiled programs)
    np.testing.assert_allclose(w, np.broadcast_to(actor, w.shape), rtol=0, atol=1e-6)
    np.testing.assert_array_equal(action, np.full(256, joint_action(actor, q)))
    noisy, action = act(learners, obs, keys, 1.0)
    assert np.all((noisy >= 0) & (noisy <= 1))
    assert np.mean(noisy == 0) > 0.1 and np.mean(noisy == 1) > 0.1  # U(-1, 1) noise did reach the clip
    np.testing.assert_array_equal(action, jax.vmap(joint_action, (0, None))(noisy, q))


def test_arbiq_takes_the_chosen_modules_greedy_action(chain_agents):
    obs, agents = chain_agents
    agent, learners, act = agents["arbiq"]
    q = np.asarray(agent.modules.q_values(learners.modules.params, agent.module_obs(obs)))
    q_index = np.asarray(agent.arbitrator.q.q_values(learners.arbitrator.params, obs.arbitrator[None])[0])
    keys = jax.random.split(jax.random.PRNGKey(4), 64)
    w, action = act(learners, obs, keys, 0.0)
    np.testing.assert_array_equal(w, np.tile(np.eye(2)[q_index.argmax()], (64, 1)))
    np.testing.assert_array_equal(action, np.full(64, q[q_index.argmax()].argmax()))
    w, action = act(learners, obs, keys, 1.0)
    chosen = np.asarray(w).argmax(1)
    assert set(chosen) == {0, 1} and np.all(np.asarray(w).sum(1) == 1)
    np.testing.assert_array_equal(action, q[chosen].argmax(1))


# --- the trainer's step: what it stores, when it learns, what its targets bootstrap ----------

LEARNING_STARTS = 4


@pytest.fixture(scope="module")
def hop():
    env = Hop()
    config = gj.make_config(
        agent="gracias",
        module_hidden=(8,),
        arbitrator_hidden=(8,),
        batch_size=4,
        buffer_size=64,
        learning_starts=LEARNING_STARTS,
        epsilon_start=0.0,
        epsilon_end=0.0,
        module_gamma=GAMMA,
        arbitrator_gamma=GAMMA,
    )
    trainer = gj.make_trainer(config, env)
    agent, init, train_step = trainer.agent, trainer.init, trainer.train_step
    return env, agent, jax.jit(init), jax.jit(train_step)


@pytest.mark.parametrize("terminal", [True, False], ids=["terminated", "truncated"])
def test_train_step_stores_final_obs_learns_from_learning_starts_and_bootstraps_only_truncation(hop, terminal):
    env, agent, init, train_step = hop
    params = HopParams(terminal=float(terminal))
    runner = init(jax.random.PRNGKey(0), params)
    first = runner.learners
    for t in range(LEARNING_STARTS):
        runner, stats = train_step(runner, params, t)
        assert trees_equal(runner.learners, first), f"learned at step {t} < learning_starts"
        assert float(stats["arbitrator_loss"]) == 0.0
    x0, x1 = np.array([1.0, 0.0]), np.array([1.0, 1.0])
    data = runner.memory.data
    np.testing.assert_array_equal(data["next_arb_obs"][:LEARNING_STARTS], np.tile(x1, (LEARNING_STARTS, 1)))
    np.testing.assert_array_equal(data["next_module_obs"][0], [x1, x1[::-1]])  # the final obs, not the reset x0
    np.testing.assert_array_equal(data["terminated"][:LEARNING_STARTS], float(terminal))
    np.testing.assert_allclose(
        data["weights"][0], actor_w(first.arbitrator.actor, x0), rtol=1e-6
    )  # epsilon 0: the actor's w

    runner, stats = train_step(runner, params, LEARNING_STARTS)  # 5 stored items, capacity 64
    assert not trees_equal(runner.learners.modules.params, first.modules.params)
    discount = 0.0 if terminal else GAMMA
    m = first.modules
    for i, (reward, s, s_next) in enumerate([(1.0, x0, x1), (-2.0, x0[::-1], x1[::-1])]):
        y = reward + discount * module_q(m.target_params, i, s_next)[0]
        np.testing.assert_allclose(stats["module_loss"][i], 0.5 * (y - module_q(m.params, i, s)[0]) ** 2, rtol=1e-4)
    a = first.arbitrator
    y = 1.0 + discount * critic_q(a.target_critic, x1, actor_w(a.target_actor, x1))
    expected = (y - critic_q(a.critic, x0, actor_w(a.actor, x0))) ** 2
    np.testing.assert_allclose(stats["arbitrator_loss"], expected, rtol=1e-4)
