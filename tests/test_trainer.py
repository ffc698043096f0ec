"""The trainer: losses against hand-computed values, the paper's propositions, and
the compiled run checked against eager execution, per-run execution and learning."""

from __future__ import annotations

import chex
import jax
import jax.extend
import jax.flatten_util
import jax.numpy as jnp
import numpy as np
import optax
import pytest

import gracias_jax as gj
from gracias_jax import losses, replay
from gracias_jax.agent import joint_action
from gracias_jax.checkpoint import load_module, save_module
from gracias_jax.grids.layout import make_grid, run_keys
from tests.chain_env import Chain

TINY = dict(
    num_epochs=2,
    train_steps_per_epoch=40,
    learning_starts=8,
    batch_size=8,
    buffer_size=64,
    test_episodes=2,
    epsilon_decay_steps=50,
    target_update_period=10,
)


# --- losses, by hand -------------------------------------------------------------------------


def test_double_q_target_uses_online_argmax_and_target_value():
    # online net prefers action 2 at s'; the target net values it at 4.0 (its own max is 7.0 at 0).
    q_next_online = jnp.array([1.0, 0.0, 3.0])
    q_next_target = jnp.array([7.0, 1.0, 4.0])
    target = losses.double_q_target(jnp.float32(-1.0), jnp.float32(0.9), q_next_target, q_next_online)
    assert target == pytest.approx(-1.0 + 0.9 * 4.0)
    q = jnp.array([0.5, 2.0, -1.0])
    loss = losses.double_q_loss(q, 1, jnp.float32(-1.0), jnp.float32(0.9), q_next_target, q_next_online)
    assert loss == pytest.approx(0.5 * (2.6 - 2.0) ** 2)
    # terminal transition: discount 0, the target is the reward alone
    assert losses.double_q_target(jnp.float32(3.0), jnp.float32(0.0), q_next_target, q_next_online) == 3.0


def test_double_q_loss_gradient_flows_only_through_q_of_s():
    q_next = jnp.array([1.0, 2.0])
    grad = jax.grad(losses.double_q_loss, argnums=(0, 4, 5))(
        jnp.array([0.0, 1.0]), 0, jnp.float32(1.0), jnp.float32(0.5), q_next, q_next
    )
    np.testing.assert_allclose(grad[0], [-(1.0 + 0.5 * 2.0), 0.0])  # d/dq0 of 0.5 (2 - q0)^2 at q0 = 0
    np.testing.assert_allclose(grad[1], [0.0, 0.0])
    np.testing.assert_allclose(grad[2], [0.0, 0.0])


def test_threefry_lowers_unrolled_on_the_cpu_with_the_known_answer():
    """gracias_jax.cpu_rng swaps the CPU lowering only: the Threefry-2x32 known-answer vector holds."""
    from gracias_jax.cpu_rng import unroll_threefry_on_cpu

    assert unroll_threefry_on_cpu()  # what building a trainer does (no import does it)
    key = jnp.array([0x13198A2E, 0x03707344], jnp.uint32)
    count = jnp.array([0x243F6A88, 0x85A308D3], jnp.uint32)
    bits = jax.jit(jax.extend.random.threefry_2x32)(key, count)
    assert [int(b) for b in bits] == [0xC4923A9C, 0x483DF7A0]  # Random123's kat_vectors, 20 rounds
    assert "while" not in jax.jit(jax.extend.random.threefry_2x32).lower(key, count).as_text()


def test_replay_indices_are_uniform_over_the_stored_slots():
    memory = replay.init(dict(x=jnp.zeros(2)), capacity=100)
    for _ in range(7):
        memory = replay.add(memory, dict(x=jnp.ones(2)))
    index = np.asarray(replay.sample_indices(memory, jax.random.PRNGKey(0), (70_000,)))
    assert index.min() == 0 and index.max() == 6  # only the 7 written slots
    np.testing.assert_allclose(np.bincount(index) / len(index), np.full(7, 1 / 7), atol=0.005)  # ~4 standard errors


def test_ddpg_losses():
    # y = 2 + 0.9 * 5 = 6.5; (6.5 - 4)^2 = 6.25
    assert losses.ddpg_critic_loss(
        jnp.float32(4.0), jnp.float32(2.0), jnp.float32(0.9), jnp.float32(5.0)
    ) == pytest.approx(6.25)
    assert jax.grad(losses.ddpg_critic_loss, argnums=3)(4.0, 2.0, 0.9, 5.0) == 0.0  # target held fixed
    assert losses.ddpg_actor_loss(jnp.float32(3.0)) == -3.0
    # -3 + 0.5 * (1^2 + (-2)^2) = -0.5; the penalty's gradient in z is 2 * 0.5 * z
    z = jnp.array([1.0, -2.0])
    assert losses.ddpg_actor_loss(jnp.float32(3.0), z, 0.5) == pytest.approx(-0.5)
    np.testing.assert_allclose(jax.grad(losses.ddpg_actor_loss, argnums=1)(3.0, z, 0.5), [1.0, -2.0])


def test_ddpg_actor_step_moves_weights_uphill_on_the_critic():
    """With a critic that rewards w_0 and penalises w_1, one actor step raises w_0 and lowers w_1."""
    learner = gj.learners.DDPGLearner(obs_dim=3, num_modules=2, hidden=(8,), learning_rate=1e-2, tau=0.01)
    state = learner.init(jax.random.PRNGKey(0))
    obs = jnp.ones((16, 3))
    before = learner.weights(state.actor, obs).mean(0)
    # Fit the critic to Q = w0 - w1 for a few hundred steps from random w, then compare the actor.
    key, update = jax.random.PRNGKey(1), jax.jit(learner.update)
    for _ in range(200):
        key, k = jax.random.split(key)
        w = jax.random.uniform(k, (16, 2))
        batch = gj.learners.DDPGBatch(obs, w, w[:, 0] - w[:, 1], jnp.zeros(16), obs)
        state, _ = update(state, batch)
    after = learner.weights(state.actor, obs).mean(0)
    assert after[0] > before[0] + 0.05 and after[1] < before[1] - 0.05


def test_preactivation_penalty_keeps_the_weights_off_the_corners():
    """A critic that keeps rewarding w_0 drives Adam's actor into tanh saturation; the penalty on
    the pre-tanh outputs stops w_0 short of it while still moving it the critic's way."""
    common = dict(obs_dim=3, num_modules=2, hidden=(8,), learning_rate=1e-2, tau=0.01)
    plain = gj.learners.DDPGLearner(**common)
    penalised = gj.learners.DDPGLearner(**common, preactivation_l2=0.2)
    obs = jnp.ones((16, 3))
    batches = [
        gj.learners.DDPGBatch(obs, w, w[:, 0], jnp.zeros(16), obs)
        for w in jax.random.uniform(jax.random.PRNGKey(1), (300, 16, 2))
    ]
    final = {}
    for name, learner in (("plain", plain), ("penalised", penalised)):
        state, update = learner.init(jax.random.PRNGKey(0)), jax.jit(learner.update)
        start = learner.weights(state.actor, obs)[0, 0]
        for batch in batches:
            state, _ = update(state, batch)
        final[name] = learner.weights(state.actor, obs)[0, 0]
    assert final["plain"] > 0.99
    assert start + 0.05 < final["penalised"] < 0.95
    config = gj.make_config(**TINY, actor_preactivation_l2=0.1)
    assert gj.make_trainer(config, Chain()).agent.arbitrator.learner.preactivation_l2 == 0.1
    with pytest.raises(ValueError, match="actor_preactivation_l2 must be a finite number >= 0"):
        gj.make_config(actor_preactivation_l2=-1.0)


def test_ddpg_actor_learning_rate_is_the_actors_own():
    """actor_learning_rate changes the actor's steps only; None keeps one rate for both networks."""
    common = dict(obs_dim=3, num_modules=2, hidden=(8,), learning_rate=1e-2, tau=0.01)
    one_rate = gj.learners.DDPGLearner(**common)
    same = gj.learners.DDPGLearner(**common, actor_learning_rate=1e-2)
    still = gj.learners.DDPGLearner(**common, actor_learning_rate=0.0)
    state = one_rate.init(jax.random.PRNGKey(0))
    obs = jnp.ones((16, 3))
    w = jax.random.uniform(jax.random.PRNGKey(1), (16, 2))
    batch = gj.learners.DDPGBatch(obs, w, w[:, 0] - w[:, 1], jnp.zeros(16), obs)
    a, _ = one_rate.update(state, batch)
    b, _ = same.update(state, batch)
    c, _ = still.update(state, batch)
    chex.assert_trees_all_equal(a, b)
    chex.assert_trees_all_equal(c.critic, a.critic)
    chex.assert_trees_all_equal(c.actor, state.actor)  # Adam at rate 0: the actor does not move
    assert not np.allclose(jax.flatten_util.ravel_pytree(a.actor)[0], jax.flatten_util.ravel_pytree(state.actor)[0])
    assert gj.make_config(actor_lr=1e-4).actor_lr == 1e-4
    with pytest.raises(ValueError, match="actor_lr must be positive"):
        gj.make_config(actor_lr=0.0)


# --- the paper's propositions ----------------------------------------------------------------


def test_proposition_1_one_hot_weights_select_arbiq_choice():
    q = jax.random.normal(jax.random.PRNGKey(0), (3, 7))  # 3 modules, 7 actions
    for i in range(3):
        assert joint_action(jax.nn.one_hot(i, 3), q) == jnp.argmax(q[i])


def test_proposition_2_constant_weights_select_gm_choice():
    q = jax.random.normal(jax.random.PRNGKey(1), (4, 9))
    for c in (1.0, 0.25, 3.0):
        assert joint_action(jnp.full((4,), c), q) == jnp.argmax(q.sum(0))


# --- config ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "bad, message",
    [
        (dict(agent="sarsa"), "agent"),
        (dict(bogus=1), "Unknown config key"),
        (dict(module_lr=-1e-3), "module_lr"),
        (dict(batch_size=128, buffer_size=64), "larger than buffer_size"),
        (dict(weight_noise=2.0), "weight_noise"),
        (dict(lr_schedule="two_timescale", module_lr_exponent=1.0, arbitrator_lr_exponent=0.6), "Assumption 1"),
    ],
)
def test_bad_config_is_refused_before_compiling(bad, message):
    with pytest.raises(ValueError, match=message):
        gj.make_config(**bad)


def test_frozen_modules_need_parameters():
    with pytest.raises(ValueError, match="no pre-trained parameters"):
        gj.make_trainer(gj.make_config(frozen_modules=(True, False), **TINY), Chain())


# --- the compiled run ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def chain():
    env = Chain()
    return env, env.default_params


@pytest.mark.parametrize("agent", [pytest.param("gracias", marks=pytest.mark.slow), "arbiq"])  # eager GRACIAS: minutes
def test_jit_equals_eager(chain, agent):
    env, params = chain
    config = gj.make_config(agent=agent, **{**TINY, "num_epochs": 1, "train_steps_per_epoch": 16})
    train = gj.make_trainer(config, env).train
    key = jax.random.PRNGKey(3)
    jitted = jax.jit(train)(key, params)
    with jax.disable_jit():
        eager = train(key, params)
    jax.tree.map(
        lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-5), jitted, eager
    )  # float rounding differs between XLA fusions and op-by-op


def test_grid_equals_runs_one_by_one(chain):
    env, params = chain
    train = gj.make_trainer(gj.make_config(agent="gracias", **TINY), env).train
    settings = jax.tree.map(
        lambda *x: jnp.stack([jnp.asarray(v) for v in x]), params, params.replace(finish_reward=2.0)
    )
    keys = run_keys(0, 2)
    _, grid_metrics = make_grid(train)(keys, settings)
    single = jax.jit(train)
    for s, setting in enumerate([params, params.replace(finish_reward=2.0)]):
        for r in range(2):
            _, metrics = single(keys[r], setting)
            for name in metrics:
                np.testing.assert_allclose(
                    grid_metrics[name][s, r],
                    metrics[name],
                    rtol=1e-5,
                    atol=1e-6,
                    err_msg=f"{name} of setting {s}, seed {r}",
                )
    # different seeds and settings are different runs
    assert not np.allclose(grid_metrics["module_loss"][0, 0], grid_metrics["module_loss"][0, 1])


def test_seeds_give_distinct_initial_parameters(chain):
    env, params = chain
    config = gj.make_config(agent="gracias", **TINY)
    init = gj.make_trainer(config, env).init
    a, b = (jax.jit(init)(k, params) for k in run_keys(0, 2))
    for name, x, y in [
        ("modules", a.learners.modules.params, b.learners.modules.params),
        ("actor", a.learners.arbitrator.actor, b.learners.arbitrator.actor),
    ]:
        kernels = [
            (a, b)
            for (path, a), b in zip(jax.tree_util.tree_leaves_with_path(x), jax.tree.leaves(y))
            if "kernel" in jax.tree_util.keystr(path)
        ]  # biases start at zero
        assert kernels and all(not np.allclose(a, b) for a, b in kernels), name
    # and the N stacked modules of one run are not copies of each other
    kernel = a.learners.modules.params["params"]["Dense_1"]["kernel"]
    assert not np.allclose(kernel[0], kernel[1])


def test_one_trainer_for_every_env_family(chain):
    """`make_trainer` picks the seams by the env's `trainer_family` (none: the vector domains'; others:
    tests/test_trainer_family.py), and reports `updates` and the epsilon the epoch's last step acted with."""
    env, params = chain
    config = gj.make_config(agent="ddqn", **TINY)
    trainer = gj.make_trainer(config, env)
    assert isinstance(trainer, gj.Trainer) and type(trainer.agent.modules).__name__ == "QLearner"
    runner, metrics = jax.jit(trainer.epoch)(jax.jit(trainer.init)(jax.random.PRNGKey(0), params), params, 0)
    assert (
        float(metrics["updates"]) == TINY["train_steps_per_epoch"] - TINY["learning_starts"]
    )  # one per step from 8 on
    schedule = optax.linear_schedule(config.epsilon_start, config.epsilon_end, config.epsilon_decay_steps)
    assert float(metrics["epsilon"]) == pytest.approx(float(schedule(TINY["train_steps_per_epoch"] - 1)), rel=1e-6)
    assert set(trainer.evaluate(runner.learners, params, jax.random.PRNGKey(1))) <= set(metrics)


def test_pretrained_frozen_module_is_loaded_and_never_changes(chain, tmp_path):
    env, params = chain
    solo = gj.make_config(agent="solo", solo_module=0, **TINY)
    solo_learners, _ = jax.jit(gj.make_trainer(solo, env).train)(jax.random.PRNGKey(0), params)
    path = save_module(str(tmp_path / "goal"), solo_learners.modules.params, env="chain", module="goal")
    loaded, meta = load_module(path)
    assert meta == {"env": "chain", "module": "goal"}
    config = gj.make_config(agent="gracias", frozen_modules=(True, False), **TINY)
    learners, _ = jax.jit(gj.make_trainer(config, env, pretrained={0: loaded}).train)(jax.random.PRNGKey(1), params)
    for saved, final in zip(jax.tree.leaves(solo_learners.modules.params), jax.tree.leaves(learners.modules.params)):
        np.testing.assert_array_equal(final[0], saved[0])  # frozen module: bit-identical
    untouched = gj.make_trainer(config, env, pretrained={0: loaded}).init(jax.random.PRNGKey(1), params)
    moved = [
        not np.allclose(a[1], b[1])
        for a, b in zip(jax.tree.leaves(learners.modules.params), jax.tree.leaves(untouched.learners.modules.params))
    ]
    assert any(moved)  # the other module learned


def test_a_runs_own_pretrained_module_replaces_the_trainers(chain):
    """`init(key, params, pretrained)`: a grid gives each run its own pre-trained module (the sweep's
    pretrained presets), over the one `make_trainer` was given; the other modules are the key's own."""
    env, params = chain
    config = gj.make_config(agent="gracias", frozen_modules=(True, False), **TINY)
    ones, twos = (
        jax.tree.map(
            lambda x, v=v: jnp.full(x.shape[1:], v, x.dtype),
            gj.make_trainer(gj.make_config(agent="gracias", **TINY), env)
            .init(jax.random.PRNGKey(0), params)
            .learners.modules.params,
        )
        for v in (1.0, 2.0)
    )
    trainer = gj.make_trainer(config, env, pretrained={0: ones})
    modules = trainer.init(jax.random.PRNGKey(1), params, {0: twos}).learners.modules
    plain = trainer.init(jax.random.PRNGKey(1), params).learners.modules
    for own, target, template, other in zip(
        *(jax.tree.leaves(t) for t in (modules.params, modules.target_params, plain.params, plain.params))
    ):
        assert np.all(own[0] == 2.0) and np.all(target[0] == 2.0) and np.all(template[0] == 1.0)
        np.testing.assert_array_equal(own[1], other[1])


def test_missing_checkpoint_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="not a module checkpoint"):
        load_module(str(tmp_path / "nothing"))
