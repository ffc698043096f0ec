"""Prioritised replay (`gracias_jax.replay.prioritized`): the sampling rule, the importance weights, the
priorities per learner and the weighted losses against hand computations on tiny cases; the slot views of
both stores; and short prioritised runs of the trainer families."""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gracias_jax as gj
from gracias_jax import losses
from gracias_jax.arbitrators.base import ArbitratorMinibatch
from gracias_jax.learners import DDPGBatch, DDPGLearner, QBatch, QLearner
from gracias_jax.replay import Minibatch, init
from gracias_jax.replay.flat import FlatReplay
from gracias_jax.replay.frames import FrameReplay, ring_add, ring_init
from gracias_jax.replay.prioritized import Prioritized, check_update
from tests.helpers import GAMMA, critic_q, mlp

# --- a store of 4 slots whose minibatch is the slots themselves ---------------------------------


@dataclass(frozen=True)
class FourSlots:
    """The slot view alone: `size` valid slots of 4; `minibatch` hands back the indices as observations."""

    def init(self, first_obs):
        return dict(size=jnp.zeros((), jnp.int32), position=jnp.zeros((), jnp.int32))

    def add(self, memory, step):
        return dict(size=jnp.minimum(memory["size"] + 1, 4), position=(memory["position"] + 1) % 4)

    def num_slots(self, memory):
        return 4

    def valid(self, memory):
        return jnp.arange(4) < memory["size"]

    def added_slots(self, memory, step):
        return memory["position"][None]

    def index_of(self, memory, slots):
        return slots

    def minibatch(self, memory, index):
        zeros = jnp.zeros(index.shape, jnp.float32)
        return Minibatch(
            index,
            index,
            zeros,
            zeros,
            index,
            ArbitratorMinibatch(index[-1], zeros[-1], zeros[-1], zeros[-1], index[-1]),
        )


def four(alpha=0.5, beta_start=0.4, beta_steps=10, rows=2):
    seam = Prioritized(FourSlots(), rows=rows, alpha=alpha, beta_start=beta_start, beta_steps=beta_steps, epsilon=0.01)
    return seam, seam.init(None)


def test_sampling_probabilities_and_importance_weights_by_hand():
    seam, memory = four()
    for _ in range(3):
        memory = seam.add(memory, None)  # slots 0, 1, 2 valid; slot 3 never written
    # p^alpha by hand: row 0 (1, 2, 5, 9: slot 3 invalid, so its mass never counts), row 1 all equal
    memory = memory.replace(priorities=jnp.asarray([[1.0, 2.0, 5.0, 9.0], [3.0, 3.0, 3.0, 3.0]]))
    slots, probabilities, n = seam.draw(memory, jax.random.PRNGKey(0), (2, 40_000))
    assert int(n) == 3
    want = np.array([1.0, 2.0, 5.0]) / 8.0
    np.testing.assert_allclose(np.bincount(np.asarray(slots[0]), minlength=4) / 40_000, [*want, 0.0], atol=0.01)
    np.testing.assert_allclose(
        np.bincount(np.asarray(slots[1]), minlength=4) / 40_000, [1 / 3, 1 / 3, 1 / 3, 0.0], atol=0.01
    )
    np.testing.assert_allclose(probabilities[0], want[np.asarray(slots[0])], rtol=1e-6)
    np.testing.assert_allclose(probabilities[1], 1 / 3, rtol=1e-6)
    # (N P(i))^-beta / max, beta = 0.4 + 0.6 * 3 / 10 after 3 adds of a 10-step run
    beta = 0.4 + 0.6 * 0.3
    p = jnp.asarray([want, [1 / 3] * 3], jnp.float32)
    raw = (3 * np.asarray(p, np.float64)) ** -beta
    np.testing.assert_allclose(seam.importance_weights(p, n, memory.adds), raw / raw.max(1, keepdims=True), rtol=1e-5)
    batch = seam.sample(memory, jax.random.PRNGKey(1), 8)
    assert batch.indices.shape == batch.probabilities.shape == batch.importance_weights.shape == (2, 8)
    np.testing.assert_array_equal(batch.arbitrator.importance_weights, batch.importance_weights[-1])
    np.testing.assert_array_equal(batch.obs, batch.indices)  # the inner minibatch of the slots drawn
    assert float(jnp.max(batch.importance_weights)) == 1.0


def test_beta_anneals_linearly_to_one_and_stays():
    seam, _ = four(beta_start=0.4, beta_steps=10)
    np.testing.assert_allclose(
        [float(seam.beta(jnp.asarray(t))) for t in (0, 5, 10, 25)], [0.4, 0.7, 1.0, 1.0], rtol=1e-6
    )


def test_new_transitions_at_each_rows_max_and_priorities_per_learner_row():
    seam, memory = four(alpha=0.5)
    memory = seam.add(memory, None)
    np.testing.assert_array_equal(memory.priorities, [[1, 0, 0, 0], [1, 0, 0, 0]])  # first: p^alpha = 1
    memory = seam.add(memory, None)
    batch = Minibatch(*(None,) * 6, indices=jnp.asarray([[0, 1], [1, 1]]))
    td = jnp.asarray([[3.99, -0.24], [0.0, 8.99]])  # row 1 draws slot 1 twice: one of its two values stays
    memory = seam.set_priorities(memory, batch, td)
    row0 = np.sqrt([3.99 + 0.01, 0.24 + 0.01])  # (|td| + epsilon)^alpha
    np.testing.assert_allclose(memory.priorities[0, :2], row0, rtol=1e-6)
    assert float(memory.priorities[1, 0]) == 1.0  # row 1 never learnt from slot 0
    assert float(memory.priorities[1, 1]) in (pytest.approx(0.1), pytest.approx(3.0))
    np.testing.assert_allclose(memory.max_priority, [2.0, 3.0], rtol=1e-6)  # each row's own max
    memory = seam.add(memory, None)  # slot 2: every row's largest p^alpha so far
    np.testing.assert_allclose(memory.priorities[:, 2], [2.0, 3.0], rtol=1e-6)
    assert int(memory.adds) == 3


def test_the_draw_never_lands_on_a_slot_without_mass():
    seam, memory = four()
    memory = seam.add(seam.add(memory, None), None)
    memory = memory.replace(priorities=jnp.asarray([[0.0, 1e-30, 0.0, 0.0], [7.0, 0.0, 0.0, 5.0]]))
    slots, probabilities, _ = seam.draw(memory, jax.random.PRNGKey(3), (2, 5000))
    assert set(np.asarray(slots[0]).tolist()) == {1} and set(np.asarray(slots[1]).tolist()) == {0}
    np.testing.assert_allclose(probabilities, 1.0)


def test_a_large_store_never_draws_a_slot_without_mass():
    """50,000 slots, a third never written and some zeroed inside: XLA's parallel cumsum rises by a few ulps over
    some massless slots, which a plain inverse-CDF draw then picks with P = 0 (an infinite weight)."""
    rng = np.random.default_rng(0)
    mass = np.zeros((2, 50_000), np.float32)
    mass[:, :30_000] = rng.random((2, 30_000)) ** 3 * 10 + 1e-4
    mass[:, rng.integers(0, 30_000, 500)] = 0.0

    @dataclass(frozen=True)
    class Big(FourSlots):
        def num_slots(self, memory):
            return 50_000

        def valid(self, memory):
            return jnp.ones((50_000,), bool)

    seam = Prioritized(Big(), rows=2)
    memory = seam.init(None).replace(priorities=jnp.asarray(mass))
    slots, probabilities, n = jax.jit(seam.draw, static_argnums=2)(memory, jax.random.PRNGKey(0), (2, 200_000))
    assert (np.take_along_axis(mass, np.asarray(slots), 1) > 0).all()
    assert (np.asarray(probabilities) > 0).all()
    assert np.isfinite(np.asarray(seam.importance_weights(probabilities, n, memory.adds))).all()


def test_the_two_level_draw_across_blocks_is_proportional():
    """700 slots (three blocks of `BLOCK`, the last one short), masses 1, 2, 3 by block and a massless stretch
    inside the second: each slot's frequency is its mass over the total, and its P(i) exactly that."""
    from gracias_jax.replay.prioritized import BLOCK

    mass = np.repeat(np.array([1.0, 2.0, 3.0], np.float32), BLOCK)[:700]
    mass[300:400] = 0.0

    @dataclass(frozen=True)
    class Seven(FourSlots):
        def num_slots(self, memory):
            return 700

        def valid(self, memory):
            return jnp.ones((700,), bool)

    seam = Prioritized(Seven(), rows=1)
    memory = seam.init(None).replace(priorities=jnp.asarray(mass[None]))
    slots, probabilities, _ = jax.jit(seam.draw, static_argnums=2)(memory, jax.random.PRNGKey(2), (1, 400_000))
    want = mass / mass.sum()
    np.testing.assert_allclose(probabilities[0], want[np.asarray(slots[0])], rtol=1e-5)
    by_block = np.bincount(np.asarray(slots[0]) // BLOCK, minlength=3) / 400_000
    np.testing.assert_allclose(
        by_block, [want[:BLOCK].sum(), want[BLOCK : 2 * BLOCK].sum(), want[2 * BLOCK :].sum()], atol=0.003
    )
    counts = np.bincount(np.asarray(slots[0]), minlength=700)
    assert counts[300:400].sum() == 0 and (counts[mass > 0] > 0).all()


def test_check_update_names_an_arbitrator_that_returns_no_td():
    class Mine:
        label = "mine"

    with pytest.raises(ValueError, match=r"arbitrator 'mine' \(Mine\) returned 2 values.*\(state, loss, td\)"):
        check_update(Mine(), (None, jnp.zeros(())))
    assert len(check_update(Mine(), (None, jnp.zeros(()), jnp.zeros((3,))))) == 3


# --- the weighted losses, by hand -------------------------------------------------------------------


def test_weighted_double_dqn_loss_and_td_by_hand():
    learner = QLearner(num_nets=2, obs_dim=3, num_actions=4, hidden=(5,), learning_rate=1e-2, target_update_period=3)
    state = learner.init(jax.random.PRNGKey(0)).replace(target_params=learner.init(jax.random.PRNGKey(1)).params)
    rng = np.random.default_rng(0)
    k, b = 2, 6
    batch = QBatch(
        jnp.asarray(rng.normal(size=(k, b, 3)), jnp.float32),
        jnp.asarray(rng.integers(0, 4, (k, b))),
        jnp.asarray(rng.normal(size=(k, b)), jnp.float32),
        jnp.asarray(GAMMA * (rng.random((k, b)) > 0.3), jnp.float32),
        jnp.asarray(rng.normal(size=(k, b)) * 2, jnp.float32)[..., None].repeat(3, -1),
    )
    w = jnp.asarray(rng.random((k, b)), jnp.float32)
    _, (per_net, td) = learner.weighted_loss(state.params, state.target_params, batch, w)
    for i in range(k):
        net = lambda params, x, i=i: mlp(jax.tree.map(lambda p: np.asarray(p)[i], params["params"]), x)  # noqa: E731
        q, q_online, q_target = (
            net(state.params, batch.obs[i]),
            net(state.params, batch.next_obs[i]),
            net(state.target_params, batch.next_obs[i]),
        )
        y = np.asarray(batch.reward[i]) + np.asarray(batch.discount[i]) * q_target[np.arange(b), q_online.argmax(1)]
        delta = y - q[np.arange(b), np.asarray(batch.action[i])]
        np.testing.assert_allclose(td[i], delta, rtol=1e-4, atol=1e-6)
        np.testing.assert_allclose(per_net[i], np.mean(np.asarray(w[i]) * 0.5 * delta**2), rtol=1e-4)
    # weights of 1: the unweighted loss; and the update takes the same step as `update` then
    _, unweighted = learner.loss(state.params, state.target_params, batch)
    np.testing.assert_allclose(
        learner.weighted_loss(state.params, state.target_params, batch, jnp.ones((k, b)))[1][0], unweighted, rtol=1e-6
    )
    a, loss_a = learner.update(state, batch)
    c, loss_c, td_c = learner.update_weighted(state, batch, jnp.ones((k, b)))
    np.testing.assert_allclose(loss_a, loss_c, rtol=1e-6)
    for x, y in zip(jax.tree.leaves(a.params), jax.tree.leaves(c.params)):
        np.testing.assert_allclose(x, y, rtol=1e-5, atol=1e-7)
    assert td_c.shape == (k, b)


def test_weighted_ddpg_critic_loss_and_td_by_hand():
    learner = DDPGLearner(obs_dim=3, num_modules=2, hidden=(5,), learning_rate=1e-3, tau=0.01)
    state = learner.init(jax.random.PRNGKey(2))
    rng = np.random.default_rng(1)
    b = 6
    batch = DDPGBatch(
        jnp.asarray(rng.normal(size=(b, 3)), jnp.float32),
        jnp.asarray(rng.random((b, 2)), jnp.float32),
        jnp.asarray(rng.normal(size=b), jnp.float32),
        jnp.full((b,), GAMMA, jnp.float32),
        jnp.asarray(rng.normal(size=(b, 3)), jnp.float32),
    )
    w = jnp.asarray(rng.random(b), jnp.float32)
    _, loss, td = learner.update_weighted(state, batch, w)
    next_w = np.asarray(learner.weights(state.target_actor, batch.next_obs))
    y = np.asarray(batch.reward) + GAMMA * critic_q(state.target_critic, batch.next_obs, next_w)
    delta = y - critic_q(state.critic, batch.obs, batch.weights)
    np.testing.assert_allclose(td, delta, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(loss, np.mean(np.asarray(w) * delta**2), rtol=1e-4)
    _, unweighted = learner.update(state, batch)
    np.testing.assert_allclose(learner.update_weighted(state, batch, jnp.ones((b,)))[1], unweighted, rtol=1e-6)


def test_twin_critics_priority_is_the_mean_size_of_both_errors():
    td = losses.twin_critic_td(jnp.asarray([1.0, 4.0]), jnp.asarray(2.0))
    np.testing.assert_allclose(td, [1.0, -2.0])
    assert float(losses.twin_priority_td(td)) == 1.5
    np.testing.assert_allclose(jnp.sum(td**2), losses.twin_critic_loss(jnp.asarray([1.0, 4.0]), jnp.asarray(2.0)))


@pytest.mark.parametrize("name", ["ddpg", "td3", "sac", "arbiq"])
def test_each_arbitrator_returns_its_td_when_given_weights_and_a_pair_without(name):
    config = gj.make_config(
        agent="arbiq" if name == "arbiq" else "gracias",
        **({} if name == "arbiq" else {"arbitrator": name}),
        arbitrator_hidden=(4,),
    )
    arb = gj.arbitrators.make("arbiq" if name == "arbiq" else name, config, 2, 3)
    state = arb.init(jax.random.PRNGKey(0))
    rng = np.random.default_rng(0)
    b = 5
    weights = jax.nn.one_hot(rng.integers(0, 2, b), 2) if name == "arbiq" else jnp.asarray(rng.random((b, 2)))
    batch = ArbitratorMinibatch(
        jnp.asarray(rng.normal(size=(b, 3)), jnp.float32),
        jnp.asarray(weights, jnp.float32),
        jnp.asarray(rng.normal(size=b), jnp.float32),
        jnp.zeros((b,)),
        jnp.asarray(rng.normal(size=(b, 3)), jnp.float32),
    )
    discount = jnp.full((b,), GAMMA)
    plain = arb.update(state, batch, discount, jax.random.PRNGKey(1))
    weighted = arb.update(state, batch.replace(importance_weights=jnp.ones((b,))), discount, jax.random.PRNGKey(1))
    assert len(plain) == 2 and len(weighted) == 3 and weighted[2].shape == (b,)
    np.testing.assert_allclose(weighted[1], plain[1], rtol=1e-5)  # weights of 1: the same loss
    half = arb.update(state, batch.replace(importance_weights=jnp.full((b,), 0.5)), discount, jax.random.PRNGKey(1))
    np.testing.assert_allclose(half[1], 0.5 * plain[1], rtol=1e-5)
    np.testing.assert_allclose(half[2], weighted[2], rtol=1e-5)
    if name in ("td3", "sac"):
        assert bool(jnp.all(weighted[2] >= 0))  # the mean of two magnitudes


# --- the slot views -------------------------------------------------------------------------------


def test_frame_ring_slot_view_is_what_the_uniform_sampler_can_draw():
    """Slots valid exactly where `frame_replay.sample` can land: the newest `available` transitions of each game,
    not a reset step; `index_of` gives each slot's (tau, game), `added_slots` the cells the next add writes."""
    steps, e = 7, 2
    frames = jnp.zeros((e, 84, 84, 4), jnp.uint8)
    ring = ring_init(steps, frames, 1, None)
    seam = FrameReplay(agent=None, steps=steps)
    for t in range(9):
        np.testing.assert_array_equal(seam.added_slots(ring, None), (t % steps) * e + np.arange(e))
        reset = jnp.asarray([t == 4, False])  # game 0's step 4 only reset it
        ring = ring_add(
            ring, frames, reset, jnp.zeros((e,)), jnp.zeros((e,)), jnp.zeros((e, 1)), jnp.zeros((e,), bool), None
        )
    valid = np.asarray(seam.valid(ring))
    tau, game = (np.asarray(x) for x in seam.index_of(ring, jnp.arange(steps * e)))
    drawable = {(8 - i, g) for i in range(steps - 4) for g in range(e)} - {(4, 0)}  # the last 3: 8, 7, 6
    assert {(int(t), int(g)) for t, g, v in zip(tau, game, valid) if v} == drawable
    assert (tau % steps == np.arange(steps * e) // e).all() and (game == np.arange(steps * e) % e).all()


def test_flat_store_slot_view():
    seam = FlatReplay(agent=None, capacity=5, batched=True)
    memory = init(dict(x=jnp.zeros(())), 5).replace(position=jnp.asarray(3), size=jnp.asarray(4))

    class Step:
        action = jnp.zeros((3,))

    np.testing.assert_array_equal(seam.added_slots(memory, Step()), [3, 4, 0])
    np.testing.assert_array_equal(seam.valid(memory), [True, True, True, True, False])


# --- through the trainer: every family, the plug-in rule, the command line ------------------------------

TINY = dict(
    num_epochs=2,
    train_steps_per_epoch=40,
    learning_starts=8,
    batch_size=8,
    buffer_size=64,
    test_episodes=2,
    epsilon_decay_steps=50,
    target_update_period=10,
    module_hidden=(8,),
    arbitrator_hidden=(8,),
    replay="prioritized",
)


def _learnt_priorities(memory, rows):
    """Each row's priorities moved off the max somewhere (its learner's TD errors came back), and stay > 0."""
    p = np.asarray(memory.priorities)
    assert p.shape[0] == rows
    for row in range(rows):
        written = p[row][p[row] > 0]
        assert written.size and len(np.unique(written)) > 1, f"row {row}: no TD error came back"
    assert np.isfinite(p).all()


@pytest.mark.parametrize("agent, rows", [("gracias", 3), ("arbiq", 3), ("gmq", 2), ("ddqn", 1)])
def test_a_prioritised_vector_run_learns_and_sets_every_learners_priorities(agent, rows):
    from tests.chain_env import Chain

    env = Chain()
    trainer = gj.make_trainer(gj.make_config(agent=agent, **TINY), env)
    runner = jax.jit(trainer.init)(jax.random.PRNGKey(0), env.default_params)
    epoch = jax.jit(trainer.epoch)
    for i in range(2):
        runner, metrics = epoch(runner, env.default_params, i)
    assert float(metrics["updates"]) == 40 and np.isfinite(float(metrics["module_loss"].sum()))
    assert int(runner.memory.adds) == 80 and int(runner.memory.inner.size) == 64
    _learnt_priorities(runner.memory, rows)


def test_a_prioritised_host_run_trains():
    import envs

    env, params = envs.make("examples.forage", num_envs=2)
    test_env, _ = envs.make("examples.forage", num_envs=2)
    trainer = gj.make_trainer(gj.make_config(agent="gracias", **TINY), env, test_env=test_env)
    runner = trainer.init(jax.random.PRNGKey(0), params)
    for i in range(2):
        runner, metrics = jax.jit(trainer.epoch)(runner, params, i)
    assert float(metrics["updates"]) == 20 and np.isfinite(float(metrics["arbitrator_loss"]))
    assert int(runner.memory.adds) == 40  # 2 games a vector step
    _learnt_priorities(runner.memory, 3)


@pytest.mark.slow  # a pixel CNN's compile
def test_a_prioritised_ale_run_trains_and_never_draws_a_reset_step():
    pytest.importorskip("ale_py")
    import envs

    env, params = envs.make("qbert", num_envs=2, num_threads=1)
    test_env, _ = envs.make("qbert", num_envs=2, num_threads=1)
    config = gj.make_config(
        agent="ddqn",
        num_epochs=2,
        train_steps_per_epoch=60,
        test_episodes=2,
        buffer_size=64,
        batch_size=4,
        learning_starts=90,
        target_update_period=5,
        replay="prioritized",
    )
    trainer = gj.make_trainer(config, env, test_env=test_env, max_test_steps=20, verbose=False)
    runner = trainer.init(jax.random.PRNGKey(0), params)
    for i in range(2):
        runner, metrics = jax.jit(trainer.epoch)(runner, params, i)
    env.close()
    test_env.close()
    assert float(metrics["updates"]) == 15 and np.isfinite(float(metrics["module_loss"].sum()))
    _learnt_priorities(runner.memory, 1)
    seam = Prioritized(FrameReplay(None, runner.memory.inner.steps), rows=1)
    slots, _, _ = seam.draw(runner.memory, jax.random.PRNGKey(1), (1, 2000))
    assert bool(jnp.all(seam.inner.valid(runner.memory.inner)[slots]))


@dataclass(frozen=True)
class _PairsOnly:
    """A plug-in whose update returns (state, loss) alone: DDPG's, cut."""

    inner: object
    label = "pairs only"
    one_hot, learns, explores_actions, uses_preference = False, True, False, False

    def init(self, key):
        return self.inner.init(key)

    def act(self, state, obs, key, epsilon):
        return self.inner.act(state, obs, key, epsilon)

    def update(self, state, batch, discount, key):
        return self.inner.update(state, batch.replace(importance_weights=None), discount, key)[:2]


def test_a_plug_in_without_td_errors_trains_uniform_and_prioritised_replay_names_it():
    from gracias_jax import arbitrators
    from gracias_jax.arbitrators import ddpg
    from tests.chain_env import Chain

    arbitrators.register("pairs_only", lambda *a: _PairsOnly(ddpg.make(*a)))
    try:
        env = Chain()
        plain = {**TINY, "replay": "uniform"}
        uniform = gj.make_trainer(gj.make_config(agent="gracias", arbitrator="pairs_only", **plain), env)
        jax.eval_shape(uniform.train, jax.random.PRNGKey(0), env.default_params)  # traces: the seam takes it
        prioritised = gj.make_trainer(gj.make_config(agent="gracias", arbitrator="pairs_only", **TINY), env)
        with pytest.raises(
            ValueError,
            match=r"replay='prioritized': arbitrator 'pairs only' \(_PairsOnly\) returned 2 "
            r"values from update.*\(state, loss, td\)",
        ):
            jax.eval_shape(prioritised.train, jax.random.PRNGKey(0), env.default_params)
    finally:
        arbitrators._TABLE.pop("pairs_only")


def test_the_sweep_takes_replay_prioritized():
    from experiments import sweep

    spec = sweep.parse_args(
        [
            "--env",
            "racetrack",
            "--episodes",
            "20",
            "--seeds",
            "1",
            "--agents",
            "gmq",
            "--quiet",
            "--set",
            "replay=prioritized",
            "--set",
            "priority_alpha=0.7",
            "--out",
            "/nonexistent/x",
        ]
    )
    assert dict(spec.set)["replay"] == "prioritized" and dict(spec.set)["priority_alpha"] == 0.7
    with pytest.raises(ValueError, match="replay must be one of"):
        gj.make_config(replay="ranked")
