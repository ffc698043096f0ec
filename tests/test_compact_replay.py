"""The compact replay (`gracias_jax.replay.flat`, issue 39): Qbert-RAM's replay keeps each transition's RAM bytes
once, uint8, and builds every learner's view at sample time. Its minibatches are today's float32 ring's, bit for
bit (across auto-resets too), a run trains the very same learners on it, at a twentieth of the observations'
memory; an old checkpoint's float32 ring is refused by name."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tests.optional import require

require("ale_py", "pip install '.[atari]'")

import envs  # noqa: E402
import gracias_jax as gj  # noqa: E402
from benchmarks.replay_memory import field_bytes, replays  # noqa: E402
from envs.qbert_ram import RAM_CONFIG  # noqa: E402
from gracias_jax import checkpoint  # noqa: E402
from gracias_jax.families.host import host_seams  # noqa: E402
from gracias_jax.loop import make_loop  # noqa: E402
from gracias_jax.replay import Step  # noqa: E402
from gracias_jax.replay.flat import FlatReplay, offers_compact  # noqa: E402
from tests.helpers import assert_trees_close  # noqa: E402
from tests.trainer_references import checksum  # noqa: E402

# Episodes of 50 agent steps (truncated), so that a short stream holds several auto-resets.
SHORT = dict(max_episode_frames=200)
SMALL = dict(
    num_epochs=2,
    train_steps_per_epoch=200,
    learning_starts=40,
    buffer_size=150,
    batch_size=8,
    test_episodes=2,
    epsilon_decay_steps=300,
    target_update_period=20,
)


@pytest.mark.parametrize("observation", ["bytes", "bits"])
def test_the_jax_decode_is_the_hosts_encoding_bit_for_bit_and_the_bytes_come_back(observation):
    env, _ = envs.make("qbert_ram", num_envs=1, observation=observation)
    ram = np.arange(256, dtype=np.uint8).reshape(2, 128)  # every byte there is
    host = env.games.encode_many(ram)
    views = env.expand_obs(jnp.asarray(ram))
    for view in (views.full, views.arbitrator, *views.modules):
        assert view.dtype == jnp.float32
        np.testing.assert_array_equal(np.asarray(view).view(np.uint32), host.view(np.uint32))
    compact = env.compact_obs(env.observation(jnp.asarray(host)))
    assert compact.dtype == jnp.uint8
    np.testing.assert_array_equal(np.asarray(compact), ram)
    assert offers_compact(env)


def _stream(env, params, steps: int, num_modules: int) -> list[Step]:
    """`steps` vector steps of random actions and weights, as `HostBatchedGames.transition` stores them."""
    step = jax.jit(env.step)
    obs, state = env.reset(jax.random.PRNGKey(3), params)
    rng = np.random.default_rng(0)
    out = []
    for _ in range(steps):
        action = jnp.asarray(rng.integers(0, env.num_actions, env.num_envs), jnp.int32)
        w = jnp.asarray(rng.random((env.num_envs, num_modules)), jnp.float32)
        next_obs, state, r, terminated, _, info = step(jax.random.PRNGKey(0), state, action, params)
        out.append(Step(obs, w, action, r, info["module_rewards"], terminated, info["final_observation"]))
        obs = next_obs
    return out


@pytest.mark.parametrize("agent", ["gracias", "ddqn", "gmq"])
def test_compact_minibatches_equal_the_float32_rings_across_auto_resets(agent):
    env, params = envs.make("qbert_ram", num_envs=2, **SHORT)
    test_env, _ = envs.make("qbert_ram", num_envs=1, **SHORT)
    config = gj.make_config(**{**RAM_CONFIG, **SMALL, "agent": agent})
    learners, compact, _ = host_seams(config, env, test_env)
    views = FlatReplay(learners, config.buffer_size, batched=True, keep_compact=False)
    assert compact.compact and not views.compact
    stream = _stream(env, params, 120, learners.num_modules)  # 240 transitions: the ring of 150 wraps
    a, b = compact.init(stream[0].obs), views.init(stream[0].obs)
    assert a.data["obs"].dtype == jnp.uint8 and "module_obs" not in a.data
    add_a, add_b = jax.jit(compact.add), jax.jit(views.add)
    for s in stream:
        a, b = add_a(a, s), add_b(b, s)
    # auto-resets in the ring: a finished game's next observation is its true last one, not the new game's first
    e, total = env.num_envs, len(stream) * env.num_envs
    finished = [
        (t, g)
        for t in range(len(stream) - 1)
        for g in range(e)
        if t * e + g >= total - config.buffer_size  # still in the ring
        and not np.array_equal(np.asarray(stream[t].next_obs.full[g]), np.asarray(stream[t + 1].obs.full[g]))
    ]
    assert len(finished) >= 2
    for t, g in finished:
        slot = (t * e + g) % config.buffer_size
        true_last = env.compact_obs(jax.tree.map(lambda x, g=g: x[g], stream[t].next_obs))
        np.testing.assert_array_equal(np.asarray(a.data["next_obs"][slot]), np.asarray(true_last))
        assert not np.array_equal(a.data["next_obs"][slot], a.data["obs"][(slot + e) % config.buffer_size])
    rows = learners.num_modules + 1
    every = jnp.broadcast_to(jnp.arange(config.buffer_size), (rows, config.buffer_size))  # every slot, every row
    assert checksum(compact.minibatch(a, every)) == checksum(views.minibatch(b, every))
    for seed in range(3):
        key = jax.random.PRNGKey(seed)
        got = jax.jit(compact.sample, static_argnums=2)(a, key, config.batch_size)
        want = jax.jit(views.sample, static_argnums=2)(b, key, config.batch_size)
        assert jax.tree.structure(got) == jax.tree.structure(want)
        for x, y in zip(jax.tree.leaves(got), jax.tree.leaves(want)):
            assert x.dtype == y.dtype and x.shape == y.shape
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    env.close()
    test_env.close()


def test_a_gracias_run_on_the_compact_replay_trains_the_same_learners():
    env, params = envs.make("qbert_ram", num_envs=2, **SHORT)
    test_env, _ = envs.make("qbert_ram", num_envs=2, **SHORT)
    config = gj.make_config(**{**RAM_CONFIG, **SMALL, "agent": "gracias"})
    agent, compact, batching = host_seams(config, env, test_env)
    views = FlatReplay(agent, config.buffer_size, batched=True, keep_compact=False)
    key = jax.random.PRNGKey(0)
    trained = [jax.jit(make_loop(agent, memory, batching).train)(key, params) for memory in (compact, views)]
    (learners_a, metrics_a), (learners_b, metrics_b) = trained
    # two compiled programs (the replay layouts differ): equal up to rounding, whatever the CPU
    assert_trees_close(learners_a, learners_b, rtol=1e-5, atol=1e-6)
    assert_trees_close(metrics_a, metrics_b, rtol=1e-5, atol=1e-6)
    assert float(metrics_a["updates"].sum()) > 0
    env.close()
    test_env.close()


def test_the_gracias_replay_is_twenty_times_smaller_in_its_observations():
    compact, views = (field_bytes(m) for m in replays("gracias", "bytes"))
    obs = ("obs", "next_obs")
    views_obs = ("module_obs", "next_module_obs", "arb_obs", "next_arb_obs")
    assert sum(views[k] for k in views_obs) == 20 * sum(compact[k] for k in obs)  # ten float32 copies -> two bytes
    assert {k: v for k, v in compact.items() if k not in obs} == {k: v for k, v in views.items() if k not in views_obs}
    assert sum(views.values()) / sum(compact.values()) > 17  # w, rewards, action, terminated: 44 bytes beside 256


def test_a_checkpoint_of_the_float32_ring_is_refused_naming_the_arrays(tmp_path):
    env, params = envs.make("qbert_ram", num_envs=2, **SHORT)
    test_env, _ = envs.make("qbert_ram", num_envs=1, **SHORT)
    config = gj.make_config(**{**RAM_CONFIG, **SMALL, "agent": "gmq"})
    agent, compact, _ = host_seams(config, env, test_env)
    views = FlatReplay(agent, config.buffer_size, batched=True, keep_compact=False)
    first, _ = jax.eval_shape(env.reset, jax.random.PRNGKey(0), params)
    old = jax.tree.map(lambda x: np.zeros(x.shape, x.dtype), jax.eval_shape(views.init, first))
    checkpoint.save_state(str(tmp_path), 1, dict(memory=old), {})
    with pytest.raises(checkpoint.CheckpointError) as info:
        checkpoint.restore_latest_state(str(tmp_path), dict(memory=jax.eval_shape(compact.init, first)), name="run x")
    message = str(info.value)
    assert "was written by another configuration" in message
    assert "['memory'].data['module_obs']" in message and "['memory'].data['obs']" in message, message
    assert message.endswith(f"delete {tmp_path} to restart run x from its first epoch (nothing else is touched)")
    env.close()
    test_env.close()


def test_a_conditioned_env_keeps_its_views_since_omega_is_in_them():
    class Offers:  # an MO env that offers a compact observation
        default_params = None

        def preference(self, params):
            return jnp.ones(2)

        def compact_obs(self, obs):
            return obs

        def expand_obs(self, compact):
            return compact

    from gracias_jax.preference import Conditioned

    assert offers_compact(Offers()) and not offers_compact(Conditioned(Offers(), draw=True))
