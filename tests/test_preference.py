"""The preference-conditioned agents (`gracias_jax.preference`): omega drawn per episode and seen by the arbitrator
and DDQN-PC alone, relabelling by hand, and one training evaluated at every preference of the grid."""

from __future__ import annotations

import json
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
import gracias_jax as gj
from experiments import front, sweep
from gracias_jax import preference
from gracias_jax.arbitrators.base import ArbitratorMinibatch
from gracias_jax.replay import Minibatch, Step
from gracias_jax.replay.flat import FlatReplay
from tests.optional import require

SMALL = dict(num_epochs=1, train_steps_per_epoch=200, learning_starts=50, test_episodes=2, batch_size=8)


def test_the_env_draws_omega_per_episode_and_the_reward_is_its_scalarisation():
    env, params = envs.make("deep_sea_treasure")
    train, test = preference.conditioned(env)
    obs, state = train.reset(jax.random.PRNGKey(0), params)
    omega = state.omega
    assert omega.shape == (2,) and bool(jnp.all(omega >= 0)) and float(omega.sum()) == pytest.approx(1.0, abs=1e-6)
    # the arbitrator's and DDQN's views end with omega; the modules' are the plain env's
    plain_obs, _ = env.reset(jax.random.split(jax.random.PRNGKey(0))[0], params)
    assert np.array_equal(obs.arbitrator, np.concatenate([plain_obs.arbitrator, omega]))
    assert np.array_equal(obs.full, np.concatenate([plain_obs.full, omega]))
    assert all(np.array_equal(a, b) for a, b in zip(obs.modules, plain_obs.modules))
    # one step down from (0, 0) lands on the 0.7 treasure: r = (0.7, -1), the reward omega . r, a new omega after it
    obs, new, r, terminated, _, info = train.step(jax.random.PRNGKey(1), state, jnp.int32(1), params)
    assert bool(terminated)
    assert float(r) == pytest.approx(0.7 * float(omega[0]) - float(omega[1]), abs=1e-6)
    assert np.array_equal(info["final_observation"].arbitrator[-2:], omega)  # the finished episode's own omega
    assert not np.array_equal(new.omega, omega) and np.array_equal(obs.arbitrator[-2:], new.omega)
    # the test games play the params' weights: the plain env's reward
    _, fixed = test.reset(jax.random.PRNGKey(0), params.replace(weights=(0.3, 0.7)))
    assert np.allclose(fixed.omega, [0.3, 0.7])
    _, _, r_test, _, _, _ = test.step(jax.random.PRNGKey(1), fixed, jnp.int32(1), params.replace(weights=(0.3, 0.7)))
    assert float(r_test) == pytest.approx(0.3 * 0.7 - 0.7, abs=1e-6)


def test_relabelling_by_hand_draws_from_the_simplex_and_scalarises_the_reward_vector():
    obs = jnp.array([[0.1, 0.2, 0.25, 0.75], [0.3, 0.4, 1.0, 0.0]])  # state (2) then omega (2)
    next_obs = obs + jnp.array([[0.5, 0.5, 0.0, 0.0]])
    vector = jnp.array([[8.2, -1.0], [0.0, -1.0]])
    o, n, r = preference.relabelled(obs, next_obs, vector, jax.random.PRNGKey(3), copies=3)
    assert o.shape == (8, 4) and n.shape == (8, 4) and r.shape == (8,)
    omegas = np.asarray(o[:, 2:]).reshape(2, 4, 2)
    assert np.array_equal(omegas[:, 0], obs[:, 2:])  # each transition first under its own omega
    assert np.all(omegas >= 0) and np.allclose(omegas.sum(-1), 1.0, atol=1e-6)  # the others on the simplex
    assert np.array_equal(o[:, 2:], n[:, 2:])  # omega' in the observation and the next one alike
    assert np.array_equal(np.asarray(o[:, :2]).reshape(2, 4, 2), np.repeat(np.asarray(obs[:, None, :2]), 4, 1))
    assert np.array_equal(np.asarray(n[:, :2]).reshape(2, 4, 2), np.repeat(np.asarray(next_obs[:, None, :2]), 4, 1))
    expected = (omegas * np.asarray(vector)[:, None]).sum(-1).reshape(-1)  # omega' . r
    assert np.allclose(r, expected, atol=1e-6)
    assert r[0] == pytest.approx(0.25 * 8.2 - 0.75, abs=1e-6) and r[4] == pytest.approx(0.0, abs=1e-6)
    # Dirichlet(1) on two objectives: omega_0 uniform on [0, 1]
    many = np.asarray(preference.draw(jax.random.PRNGKey(4), (4000,), 2))
    assert abs(many[:, 0].mean() - 0.5) < 0.02 and abs(np.mean(many[:, 0] < 0.25) - 0.25) < 0.03


def test_the_critics_target_uses_the_relabelled_reward_and_omega():
    """DDPG's critic loss on a relabelled minibatch, by hand: y = omega' . r + gamma Q'(s', omega', mu'(s', omega'))."""
    config = gj.make_config(agent="gracias_pc", **SMALL)
    env, params = envs.make("deep_sea_treasure")
    trainer = gj.make_trainer(config, env)
    arbitrator = trainer.agent.arbitrator
    state = arbitrator.init(jax.random.PRNGKey(0))
    obs = jnp.array([[0.1, 0.2, 0.25, 0.75], [0.3, 0.4, 1.0, 0.0]])
    batch = Minibatch(
        obs=jnp.zeros((2, 2, 2)),
        action=jnp.zeros((2, 2), jnp.int32),
        reward=jnp.zeros((2, 2)),
        terminated=jnp.zeros((2, 2)),
        next_obs=jnp.zeros((2, 2, 2)),
        arbitrator=ArbitratorMinibatch(
            obs,
            jnp.array([[0.2, 0.9], [1.0, 0.0]]),
            jnp.zeros(2),
            jnp.array([0.0, 1.0]),
            obs + 0.1,
            None,
            jnp.array([[8.2, -1.0], [0.0, -1.0]]),
        ),
        reward_vector=jnp.zeros((2, 2, 2)),
    )
    relabelled = preference.relabel(batch, jax.random.PRNGKey(5), 3, modules_read_preference=False)
    assert np.array_equal(relabelled.obs, batch.obs) and np.array_equal(relabelled.reward, batch.reward)  # modules
    b = relabelled.arbitrator
    gamma = 0.99 * (1.0 - b.terminated)
    _, loss = arbitrator.update(state, b, gamma, jax.random.PRNGKey(6))
    learner = arbitrator.learner
    omega_next = b.next_obs[:, -2:]
    reward = (b.next_obs[:, -2:] * jnp.repeat(jnp.array([[8.2, -1.0], [0.0, -1.0]]), 4, 0)).sum(-1)
    assert np.allclose(b.reward, reward, atol=1e-6) and np.array_equal(b.obs[:, -2:], omega_next)
    q_next = learner.critic.apply(state.target_critic, b.next_obs, learner.actor.apply(state.target_actor, b.next_obs))
    y = reward + gamma * q_next.reshape(-1)
    q = learner.critic.apply(state.critic, b.obs, b.weights).reshape(-1)
    assert float(loss) == pytest.approx(float(jnp.mean((y - q) ** 2)), rel=1e-5)


def test_omega_reaches_the_arbitrator_and_ddqn_never_a_module():
    env, params = envs.make("deep_sea_treasure")
    trainer = gj.make_trainer(gj.make_config(agent="gracias_pc", **SMALL), env)
    agent, learners = trainer.agent, trainer.init(jax.random.PRNGKey(0), params).learners
    plain, _ = env.reset(jax.random.PRNGKey(0), params)
    obs, other = (preference.with_preference(plain, jnp.array(p)) for p in ([0.2, 0.8], [1.0, 0.0]))
    w1 = agent.arbitrator.act(learners.arbitrator, obs.arbitrator, jax.random.PRNGKey(1), 0.0)
    w2 = agent.arbitrator.act(learners.arbitrator, other.arbitrator, jax.random.PRNGKey(1), 0.0)
    assert not np.allclose(w1, w2)  # the actor reads omega

    def q(o):
        return agent.modules.q_values(learners.modules.params, agent.module_obs(o))

    assert np.array_equal(q(obs), q(other))  # the modules do not

    def step(o):
        vector = jnp.array([0.7, -1.0])
        return Step(o, w1, jnp.int32(1), jnp.float32(0.0), vector, jnp.bool_(True), o, reward_vector=vector)

    memory = FlatReplay(agent, 10)  # what the replay stores for the modules does not depend on omega
    a, b = memory.item(step(obs)), memory.item(step(other))
    for name in ("module_obs", "next_module_obs", "module_rewards"):
        assert np.array_equal(a[name], b[name]), name
    assert not np.array_equal(a["arb_obs"], b["arb_obs"])
    # DDQN-PC's one net reads omega
    ddqn = gj.make_trainer(gj.make_config(agent="ddqn_pc", **SMALL), env).agent
    assert ddqn.module_obs(obs).shape == (1, 4) and np.allclose(ddqn.module_obs(obs)[0, -2:], [0.2, 0.8])


def test_conditioned_agents_are_refused_where_they_cannot_run():
    env, _ = envs.make("racetrack")
    with pytest.raises(ValueError, match="declares no preference"):
        gj.make_trainer(gj.make_config(agent="gracias_pc", **SMALL), env)
    with pytest.raises(ValueError, match="preference_relabel"):
        gj.make_config(agent="gracias_pc", replay="prioritized")
    gj.make_config(agent="gracias_pc", replay="prioritized", preference_relabel=0)  # fine without relabelling


def test_one_training_is_evaluated_at_every_preference_of_the_grid(tmp_path):
    out = str(tmp_path / "run")
    argv = [
        "--env",
        "deep_sea_treasure",
        "--preset",
        "conditioned",
        "--agents",
        "gracias_pc",
        "--seeds",
        "1",
        "--episodes",
        "10",
        "--steps-per-epoch",
        "300",
        "--test-episodes",
        "2",
        "--set",
        "learning_starts=50",
        "--map-episodes",
        "0",
        "--gif-frames",
        "0",
        "--quiet",
        "--cache-dir",
        "",
        "--out",
        out,
    ]
    assert sweep.main(argv) == 0
    with open(os.path.join(out, "config.json")) as f:
        record = json.load(f)
    assert record["spec"]["settings"] == [1]  # one training per seed
    grid = front.preferences(2)
    result = record["summary"]["front"]
    assert result["preferences"] == {str(i + 1): list(p) for i, p in enumerate(grid)}
    for name in ("gracias_pc", "gracias_pc:w=omega"):
        points = result["agents_discounted"][name]
        assert sorted(points, key=int) == [str(i + 1) for i in range(len(grid))]
        assert all(len(seeds) == 1 and len(seeds[0]) == 2 for seeds in points.values())
    # each point a discounted (treasure, time) return: at most the deepest treasure, at least 100 steps' cost
    for seeds in result["agents_discounted"]["gracias_pc"].values():
        treasure, time = seeds[0]
        assert 0.0 <= treasure <= 23.7 and -63.4 <= time <= -0.99, seeds
    assert set(result["numbers"]["discounted"]) == {"gracias_pc", "gracias_pc:w=omega"}


def test_a_conditioned_agent_trains_on_host_games_and_plays_any_preference():
    """The host family (MO-Gymnasium's games, batched on the host): omega drawn per game and episode."""
    require("mo_gymnasium", 'pip install -e ".[mo]"')
    env, params = envs.make("mo:deep-sea-treasure-v0", num_envs=2)
    test_env, _ = envs.make("mo:deep-sea-treasure-v0", num_envs=2)
    config = gj.make_config(agent="gracias_pc", **{**SMALL, "train_steps_per_epoch": 100, "learning_starts": 20})
    trainer = gj.make_trainer(config, env, test_env=test_env)
    runner = trainer.init(jax.random.PRNGKey(0), params)
    assert runner.env_state.omega.shape == (2, 2) and not np.allclose(*runner.env_state.omega)  # one omega per game
    runner, metrics = jax.jit(trainer.epoch)(runner, params, 0)
    assert float(metrics["updates"]) > 0 and np.isfinite(float(metrics["arbitrator_loss"]))
    at = jax.jit(trainer.evaluate)
    for omega in ((1.0, 0.0), (0.0, 1.0)):
        out = at(runner.learners, params.replace(weights=omega), jax.random.PRNGKey(1))
        assert float(out["test_return"]) == pytest.approx(float(np.dot(omega, out["test_vec"])), abs=1e-4)


@pytest.mark.parametrize("agent, learner", [("gracias_pc", "arbitrator"), ("ddqn_pc", "modules")])
def test_the_trainer_learns_from_the_relabelled_minibatch(agent, learner):
    """The same run with and without relabelling: the learner that reads omega (the arbitrator; DDQN-PC's net)
    learns from other minibatches, so its parameters differ after the first updates."""
    env, params = envs.make("deep_sea_treasure")
    config = dict(SMALL, train_steps_per_epoch=60, learning_starts=50)
    trained = []
    for copies in (3, 0):
        trainer = gj.make_trainer(gj.make_config(agent=agent, preference_relabel=copies, **config), env)
        runner = trainer.init(jax.random.PRNGKey(0), params)
        runner, metrics = jax.jit(trainer.train_step)(runner, params, jnp.int32(50))  # one step, one update
        assert float(metrics["updates"]) == 1.0
        trained.append(getattr(runner.learners, learner))
    assert not all(np.array_equal(a, b) for a, b in zip(jax.tree.leaves(trained[0]), jax.tree.leaves(trained[1])))
