"""The TD3 and SAC arbitrators against numpy hand computations (as tests/test_learners.py checks DDPG):
distinct online and target networks, discount 0.9 with terminal steps, the random draws recomputed
from the key the state carries. Then acting, and one tiny compiled run of each on the Chain env."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gracias_jax as gj
from gracias_jax import arbitrators, losses
from gracias_jax.arbitrators.base import ArbitratorMinibatch
from tests.chain_env import Chain
from tests.helpers import GAMMA, actor_w, assert_trees_close, critic_q, leaves, mlp, trees_equal

TAU = 0.1
B, K, D = 16, 2, 3
LR = 1e-3  # Table 6's arbitrator rate, the default
SEAM_KEY = jax.random.PRNGKey(7)  # the key the seam hands `update`: TD3 and SAC draw from their own instead


def config(name: str, **overrides):
    return gj.make_config(agent="gracias", arbitrator=name, arbitrator_hidden=(6,), tau=TAU, **overrides)


def batch_and_discount(seed: int) -> tuple[ArbitratorMinibatch, jax.Array]:
    rng = np.random.default_rng(seed)
    terminated = (rng.random(B) < 0.3).astype(np.float32)
    batch = ArbitratorMinibatch(
        obs=jnp.asarray(rng.normal(size=(B, D)), jnp.float32),
        weights=jnp.asarray(rng.random((B, K)), jnp.float32),
        reward=jnp.asarray(rng.normal(size=B), jnp.float32),
        terminated=jnp.asarray(terminated),
        next_obs=jnp.asarray(rng.normal(size=(B, D)) * 3.0, jnp.float32),
    )
    return batch, jnp.asarray(GAMMA * (1.0 - terminated), jnp.float32)


def critic(stacked: dict, i: int) -> dict:
    """Critic i of twin critics stacked along a leading axis of 2."""
    return jax.tree.map(lambda p: np.asarray(p)[i], stacked)


def twin_q(stacked: dict, x: np.ndarray, w: np.ndarray) -> np.ndarray:
    return np.stack([critic_q(critic(stacked, i), x, w) for i in range(2)], axis=-1)  # [B, 2]


def squash(u: np.ndarray) -> np.ndarray:
    return (np.tanh(u) + 1.0) / 2.0


def np_log_prob(u: np.ndarray, mean: np.ndarray, log_std: np.ndarray) -> np.ndarray:
    """log pi(w) of w = (tanh(u) + 1) / 2, the textbook formula in float64 (sum over the last axis)."""
    u, mean, log_std = (np.asarray(a, np.float64) for a in (u, mean, log_std))
    std = np.exp(log_std)
    gaussian = -0.5 * ((u - mean) / std) ** 2 - np.log(std * np.sqrt(2.0 * np.pi))
    return np.sum(gaussian - np.log(1.0 - np.tanh(u) ** 2) + np.log(2.0), axis=-1)


# --- TD3 -------------------------------------------------------------------------------------

NOISE, CLIP = 0.5, 0.6  # larger than the defaults so that both clips bind on this batch


@pytest.fixture(scope="module")
def td3():
    arb = arbitrators.make("td3", config("td3", **{"td3.target_noise": NOISE, "td3.noise_clip": CLIP}), K, D)
    state = arb.init(jax.random.PRNGKey(0))
    other = arb.init(jax.random.PRNGKey(1))
    state = state.replace(target_actor=other.actor, target_critics=other.critics)
    batch, discount = batch_and_discount(1)
    update = jax.jit(arb.update)
    first, loss = update(state, batch, discount, SEAM_KEY)
    second, _ = update(first, batch, discount, SEAM_KEY)
    return arb, state, batch, discount, (first, loss), second


def test_td3_smoothed_clipped_double_q_target_and_critic_loss_match_numpy(td3):
    _, state, batch, discount, (_, loss), _ = td3
    x, x_next = np.asarray(batch.obs), np.asarray(batch.next_obs)
    _, k_noise = jax.random.split(state.key)  # the draw `update` makes
    noise = NOISE * np.asarray(jax.random.normal(k_noise, (B, K)))
    mu = actor_w(state.target_actor, x_next)
    assert np.any(np.abs(noise) > CLIP)  # the noise clip binds somewhere
    shifted = mu + np.clip(noise, -CLIP, CLIP)
    assert np.any(shifted > 1) and np.any(shifted < 0)  # and so does the box [0, 1]
    q_next = twin_q(state.target_critics, x_next, np.clip(shifted, 0.0, 1.0))
    assert len(set(q_next.argmin(1))) == 2  # each critic is the minimum somewhere
    y = np.asarray(batch.reward) + np.asarray(discount) * q_next.min(1)
    q = twin_q(state.critics, x, np.asarray(batch.weights))
    expected = np.mean(np.sum((y[:, None] - q) ** 2, axis=1))
    np.testing.assert_allclose(loss, expected, rtol=1e-5)
    # the per-example loss on its own
    one = losses.td3_critic_loss(
        jnp.asarray(q[0], jnp.float32), batch.reward[0], discount[0], jnp.asarray(q_next[0], jnp.float32)
    )
    np.testing.assert_allclose(one, np.sum((y[0] - q[0]) ** 2), rtol=1e-5)


def test_td3_delays_the_actor_and_targets_to_every_second_critic_update(td3):
    arb, state, batch, _, (first, _), second = td3
    assert arb.policy_delay == 2 and int(first.updates) == 1 and int(second.updates) == 2
    # first update: the critics move, nothing else does (the actor's Adam state included)
    assert not trees_equal(first.critics, state.critics)
    for name in ("actor", "actor_opt", "target_actor", "target_critics"):
        assert trees_equal(getattr(first, name), getattr(state, name)), name
    # second update: everything moves; the targets soft-update once, from the untouched first targets
    assert not trees_equal(second.critics, first.critics)
    assert not trees_equal(second.actor, state.actor)
    for online, target in (("actor", "target_actor"), ("critics", "target_critics")):
        expected = jax.tree.map(
            lambda n, o: TAU * np.asarray(n) + (1 - TAU) * np.asarray(o),
            getattr(second, online),
            getattr(state, target),
        )
        assert_trees_close(getattr(second, target), expected, rtol=1e-5, atol=1e-7)
    # the actor's step is Adam's first (its state was kept): lr * sign of the gradient of Q1, not of Q2
    base = arb.learner

    def q_of_actor(actor, i):
        return base.critic.apply(critic(second.critics, i), batch.obs, base.actor.apply(actor, batch.obs)).mean()

    ascent, other = map(leaves, jax.jit(lambda a: [jax.grad(q_of_actor)(a, i) for i in range(2)])(state.actor))
    step = [n - o for n, o in zip(leaves(second.actor), leaves(state.actor))]
    disagree = 0
    for g, g2, s in zip(ascent, other, step):
        big = np.abs(g) > 1e-5
        np.testing.assert_allclose(s[big], LR * np.sign(g[big]), rtol=1e-2)
        disagree += np.sum(big & (np.sign(g) != np.sign(g2)))
    assert disagree > 0  # Q2 would have stepped otherwise


def test_td3_explores_exactly_as_ddpg(td3):
    arb, state, batch, _, _, _ = td3
    ddpg = arbitrators.make("ddpg", config("ddpg"), K, D)
    ddpg_state = ddpg.init(jax.random.PRNGKey(5)).replace(actor=state.actor)
    keys = jax.random.split(jax.random.PRNGKey(6), 256)
    obs = batch.obs[0]
    act, act_ddpg = (jax.jit(jax.vmap(a.act, (None, None, 0, None))) for a in (arb, ddpg))
    for epsilon in (0.0, 0.3, 1.0):
        w = act(state, obs, keys, epsilon)
        # the same noise and clip; to 1e-6, not bit for bit: two compiled programs
        np.testing.assert_allclose(w, act_ddpg(ddpg_state, obs, keys, epsilon), rtol=0, atol=1e-6)
    greedy = act(state, obs, keys, 0.0)
    np.testing.assert_allclose(greedy, np.broadcast_to(actor_w(state.actor, np.asarray(obs)), (256, K)), rtol=1e-5)
    assert np.all((w >= 0) & (w <= 1)) and np.mean(w == 1) > 0.1  # epsilon 1: noise reached the clip


# --- SAC -------------------------------------------------------------------------------------

ALPHA = 0.5


@pytest.fixture(scope="module")
def sac():
    arb = arbitrators.make("sac", config("sac"), K, D)
    state = arb.init(jax.random.PRNGKey(0))
    state = state.replace(target_critics=arb.init(jax.random.PRNGKey(1)).critics, log_alpha=jnp.log(jnp.float32(ALPHA)))
    batch, discount = batch_and_discount(2)
    new_state, loss = jax.jit(arb.update)(state, batch, discount, SEAM_KEY)
    return arb, state, batch, discount, new_state, loss


def np_policy(actor: dict, x: np.ndarray, eps: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(w, log pi(w), mean) of the Gaussian actor MLP(hidden, 2K) at x with standard normal draws eps."""
    out = mlp(actor["params"], x)
    mean, log_std = out[:, :K], np.clip(out[:, K:], -20.0, 2.0)
    u = mean + np.exp(log_std) * eps
    return squash(u), np_log_prob(u, mean, log_std), mean


def test_sac_log_prob_has_both_jacobians():
    rng = np.random.default_rng(3)
    u = np.concatenate([rng.normal(size=(64, 3)) * 2.0, [[8.0, -8.0, 0.0]]])  # one far into the tanh's tails
    mean, log_std = rng.normal(size=u.shape), rng.normal(size=u.shape) * 0.5
    got = jax.vmap(losses.squashed_log_prob)(*(jnp.asarray(a, jnp.float32) for a in (u, mean, log_std)))
    np.testing.assert_allclose(got, np_log_prob(u, mean, log_std), rtol=1e-4, atol=1e-4)
    # stable where float32's tanh has reached 1: log(1 - tanh(30)^2) = 2 log 2 - 60 + O(e^-60)
    far = losses.squashed_log_prob(jnp.array([30.0]), jnp.array([29.0]), jnp.array([0.0]))
    np.testing.assert_allclose(far, -0.5 - 0.5 * np.log(2 * np.pi) - (2 * np.log(2) - 60) + np.log(2), rtol=1e-6)


@pytest.mark.parametrize("mean, log_std", [(0.0, 0.0), (0.8, -0.7), (-1.5, 0.4)])
def test_sac_density_on_the_unit_interval_integrates_to_one_and_matches_samples(mean, log_std):
    """A second check, by change of variables on [0, 1] in 1-D: exp(log pi(w)) integrates to 1 over w,
    and the share of squashed Gaussian draws in a few bins is that bin's integral."""
    edges = np.linspace(0.0, 1.0, 400_001)
    w = (edges[1:] + edges[:-1]) / 2
    u = np.arctanh(2.0 * w - 1.0)
    density = np.exp(
        np.asarray(
            jax.vmap(losses.squashed_log_prob, (0, None, None))(
                jnp.asarray(u[:, None], jnp.float32), jnp.full(1, mean, jnp.float32), jnp.full(1, log_std, jnp.float32)
            ),
            np.float64,
        )
    )
    mass = density * np.diff(edges)
    np.testing.assert_allclose(mass.sum(), 1.0, atol=2e-3)
    draws = squash(mean + np.exp(log_std) * np.random.default_rng(4).normal(size=200_000))
    for lo, hi in [(0.0, 0.1), (0.1, 0.4), (0.4, 0.6), (0.6, 0.9), (0.9, 1.0)]:
        inside = (w >= lo) & (w < hi)
        np.testing.assert_allclose(np.mean((draws >= lo) & (draws < hi)), mass[inside].sum(), atol=5e-3)


def test_sac_critic_target_has_the_entropy_term_and_critics_soft_update(sac):
    arb, state, batch, discount, new_state, loss = sac
    x, x_next = np.asarray(batch.obs), np.asarray(batch.next_obs)
    _, k_next, _ = jax.random.split(state.key, 3)  # the draws `update` makes
    w_next, log_prob_next, _ = np_policy(state.actor, x_next, np.asarray(jax.random.normal(k_next, (B, K))))
    q_next = twin_q(state.target_critics, x_next, w_next)
    assert len(set(q_next.argmin(1))) == 2  # each critic is the minimum somewhere
    entropy_term = np.asarray(discount) * ALPHA * log_prob_next
    assert np.mean(np.abs(entropy_term)) > 0.1  # dropping it would change the loss
    y = np.asarray(batch.reward) + np.asarray(discount) * (q_next.min(1) - ALPHA * log_prob_next)
    q = twin_q(state.critics, x, np.asarray(batch.weights))
    np.testing.assert_allclose(loss, np.mean(np.sum((y[:, None] - q) ** 2, axis=1)), rtol=1e-4)
    expected = jax.tree.map(
        lambda n, o: TAU * np.asarray(n) + (1 - TAU) * np.asarray(o), new_state.critics, state.target_critics
    )
    assert_trees_close(new_state.target_critics, expected, rtol=1e-5, atol=1e-7)
    assert not trees_equal(new_state.critics, state.critics)


def test_sac_actor_loss_matches_numpy_and_the_update_descends_it(sac):
    arb, state, batch, _, new_state, _ = sac
    x = np.asarray(batch.obs)
    _, _, k_actor = jax.random.split(state.key, 3)
    w, log_prob, _ = np_policy(state.actor, x, np.asarray(jax.random.normal(k_actor, (B, K))))
    q = twin_q(new_state.critics, x, w)  # the critics after their step: SAC's order
    (loss, got_log_prob), grads = jax.jit(jax.value_and_grad(arb.actor_loss, has_aux=True))(
        state.actor, new_state.critics, jnp.float32(ALPHA), batch.obs, k_actor
    )
    np.testing.assert_allclose(got_log_prob, log_prob, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(loss, np.mean(ALPHA * log_prob - q.min(1)), rtol=1e-4, atol=1e-5)
    # the update took Adam's first step down this very loss: -lr * sign(gradient)
    grads = leaves(grads)
    moved = 0
    for g, s in zip(grads, [n - o for n, o in zip(leaves(new_state.actor), leaves(state.actor))]):
        big = np.abs(g) > 1e-5
        np.testing.assert_allclose(s[big], -LR * np.sign(g[big]), rtol=1e-2)
        moved += big.sum()
    assert moved > 10


def test_sac_alpha_loss_matches_numpy_and_alpha_steps_towards_the_target_entropy(sac):
    arb, state, batch, _, new_state, _ = sac
    assert arb.target_entropy == -K
    _, _, k_actor = jax.random.split(state.key, 3)
    _, log_prob, _ = np_policy(state.actor, np.asarray(batch.obs), np.asarray(jax.random.normal(k_actor, (B, K))))
    log_alpha = np.log(ALPHA)
    got = jax.vmap(losses.sac_alpha_loss, (None, 0, None))(
        jnp.float32(log_alpha), jnp.asarray(log_prob, jnp.float32), -K
    )
    np.testing.assert_allclose(got, -log_alpha * (log_prob - K), rtol=1e-4)
    # d/dlog_alpha of the mean loss is -mean(log pi + target entropy); Adam's first step is -lr * its sign
    gradient = -np.mean(log_prob - K)
    np.testing.assert_allclose(new_state.log_alpha, log_alpha - LR * np.sign(gradient), rtol=1e-5)


@pytest.fixture(scope="module")
def sac_acting(sac):
    arb, state, batch, _, _, _ = sac
    act = jax.jit(jax.vmap(jax.vmap(arb.act, (None, None, 0, None)), (None, 0, None, None)))  # [obs, key]
    return arb, state, batch.obs[:4], act, jax.random.split(jax.random.PRNGKey(7), 4096)


def test_sac_greedy_is_the_squashed_mean_and_exploration_is_its_own_sampling(sac_acting):
    arb, state, obs, act, keys = sac_acting
    out = mlp(state.actor["params"], np.asarray(obs))
    mean, std = out[:, :K], np.exp(np.clip(out[:, K:], -20, 2))
    greedy = np.asarray(act(state, obs, keys, 0.0))
    np.testing.assert_allclose(greedy, np.broadcast_to(squash(mean)[:, None], greedy.shape), rtol=1e-5)
    sampled = np.asarray(act(state, obs, keys, 0.05))  # any epsilon > 0 samples: the draw N(0, 1)^K of each key
    eps = np.asarray(jax.vmap(lambda k: jax.random.normal(k, (K,)))(keys))
    np.testing.assert_allclose(sampled, squash(mean[:, None] + std[:, None] * eps[None]), rtol=1e-5, atol=1e-6)
    assert np.all(sampled.std(1) > 0.05)


def test_sac_w_stays_in_the_unit_box_with_finite_log_prob_at_the_clipped_extremes(sac_acting):
    arb, state, obs, act, keys = sac_acting
    # an actor whose output is constant: means (12, -6), log-stds 10 and -30, beyond SAC's clip [-20, 2]
    params = jax.tree.map(lambda p: p, state.actor)
    last = params["params"]["Dense_1"]
    last["kernel"] = jnp.zeros_like(last["kernel"])
    last["bias"] = jnp.array([12.0, -6.0, 10.0, -30.0])
    state = state.replace(actor=params)
    _, log_std = arb.distribution(params, obs)
    np.testing.assert_array_equal(log_std, np.tile([2.0, -20.0], (4, 1)))
    w = np.asarray(act(state, obs, keys, 1.0))
    assert np.all((w >= 0) & (w <= 1))
    assert np.mean(w[..., 0] == 1.0) > 0.3  # float32's tanh saturated: the corner itself, still inside
    _, log_prob = jax.jit(arb.sample)(params, jnp.tile(obs[:1], (4096, 1)), jax.random.PRNGKey(8))
    assert np.all(np.isfinite(log_prob))


# --- every arbitrator that carries a PRNG key advances it ---------------------------------------


def _is_key(path: tuple, leaf: Any) -> bool:
    """A carried key: a leaf named `key` (a field or a dict entry), or a typed PRNG key array."""
    name = getattr(path[-1], "name", getattr(path[-1], "key", None)) if path else None
    return name == "key" or jax.dtypes.issubdtype(getattr(leaf, "dtype", np.float32), jax.dtypes.prng_key)


def _key_data(leaf: jax.Array) -> np.ndarray:
    return np.asarray(jax.random.key_data(leaf) if jax.dtypes.issubdtype(leaf.dtype, jax.dtypes.prng_key) else leaf)


def carried_keys(state: Any) -> list[Any]:
    """The key leaves' data (or, on an abstract state from `jax.eval_shape`, their shapes)."""
    return [
        x if isinstance(x, jax.ShapeDtypeStruct) else _key_data(x)
        for p, x in jax.tree_util.tree_leaves_with_path(state)
        if _is_key(p, x)
    ]


def with_keys(state: Any, like: Any) -> Any:
    """`state` with the carried keys of `like`, every other leaf its own."""
    return jax.tree_util.tree_map_with_path(lambda p, x, y: y if _is_key(p, x) else x, state, like)


def others(state: Any) -> list[np.ndarray]:
    return [np.asarray(x) for p, x in jax.tree_util.tree_leaves_with_path(state) if not _is_key(p, x)]


@pytest.mark.parametrize("name", arbitrators.names())  # the whole table: an arbitrator registered later too
def test_an_arbitrator_that_carries_a_key_draws_each_update_from_a_new_one(name):
    """An update that handed back the key it was given would draw the same noise on every update (a
    persistent bias the losses do not show). So: the carried key changes on every update (k0, k1, k2
    all differ), and an update's draws come from the key it is handed: the second update, given k1,
    is another update than the same step given k0 again. TD3 and SAC draw in `update`, so for them
    the second part must hold (an update that ignored its key would skip it otherwise)."""
    arb = arbitrators.make(name, config(name), K, D)
    if not carried_keys(jax.eval_shape(arb.init, jax.random.PRNGKey(0))):  # DDPG, Arbi-Q, equal w: nothing to advance
        assert name not in ("td3", "sac"), f"{name} carries no key"
        return
    batch, discount = batch_and_discount(3)
    update = jax.jit(lambda state: arb.update(state, batch, discount, SEAM_KEY)[0])
    state0 = jax.jit(arb.init)(jax.random.PRNGKey(0))
    state1 = update(state0)
    state2 = update(state1)
    k0, k1, k2 = map(carried_keys, (state0, state1, state2))
    for a, b, what in ((k0, k1, "first"), (k1, k2, "second"), (k0, k2, "first and second")):
        assert all(not np.array_equal(x, y) for x, y in zip(a, b)), f"{name}: the {what} update kept its key"
    replayed = update(with_keys(state1, state0))  # the second step, drawing from k0 again
    draws = any(not np.array_equal(x, y) for x, y in zip(others(state2), others(replayed)))
    assert draws or name not in ("td3", "sac"), f"{name}'s update does not draw from the key it carries"


# --- the seam's checks and one compiled run each ---------------------------------------------


def test_sac_and_td3_refuse_what_they_cannot_do():
    with pytest.raises(ValueError, match="cannot normalize_weights"):
        arbitrators.make("sac", config("sac", normalize_weights=True), K, D)
    for name in ("td3", "sac"):
        with pytest.raises(ValueError, match="DDPG's penalty"):
            arbitrators.make(name, config(name, actor_preactivation_l2=0.1), K, D)
    with pytest.raises(ValueError, match="gaussian_actor"):
        arbitrators.make("sac", config("sac"), K, D, nets=dict(critic=None), obs_shape=(4, 4))


@pytest.mark.parametrize("name", ["td3", "sac"])
def test_gracias_trains_with_the_arbitrator_under_jit(name):
    env = Chain()
    c = gj.make_config(
        agent="gracias",
        arbitrator=name,
        num_epochs=1,
        train_steps_per_epoch=16,
        learning_starts=8,
        batch_size=8,
        buffer_size=64,
        test_episodes=1,
        module_hidden=(8,),
        arbitrator_hidden=(8,),
    )
    learners, metrics = jax.jit(gj.make_trainer(c, env).train)(jax.random.PRNGKey(0), env.default_params)
    assert type(learners.arbitrator).__name__ == f"{name.upper()}State"
    for key, value in metrics.items():
        assert np.all(np.isfinite(np.asarray(value))), key
    assert float(metrics["arbitrator_loss"][0]) > 0  # it learnt
