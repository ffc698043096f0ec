"""The arbitrator seam (`gracias_jax.arbitrators`): the rules it moved, stated as tests, and an
arbitrator defined only here, with settings of its own, that trains through `make_trainer` and the sweep
(`--set first_feature.scale=...`) and builds its networks on a pixel domain without a line of the library
changed (the proof that the seam is open)."""

from __future__ import annotations

import csv
import dataclasses
import json
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from flax import struct

import gracias_jax as gj
from envs.core import ModularEnvironment, Observation
from gracias_jax import arbitrators, loop
from gracias_jax.agent import joint_action
from gracias_jax.arbitrators.base import Traits
from gracias_jax.fields import bounded
from gracias_jax.loop import run_steps
from tests.chain_env import Chain
from tests.helpers import GAMMA, TINY_SWEEP, mlp, trees_equal
from tests.hop_env import Hop, HopParams

# --- a test-only arbitrator: w_i = scale * the first feature of phi_AR(s), `scale` its own setting; its
# "learning" counts its updates, splits a PRNG key it keeps in its state (as TD3 and SAC do: the sweep's
# checkpoints must carry it) and keeps a draw from the key the seam hands its update ----------------------


@dataclass(frozen=True)
class FirstFeatureFields:
    scale: float = bounded(1.0, lo=0, hi=1)


@dataclass(frozen=True)
class FirstFeature(Traits):  # learns, free w, explores itself: the default traits
    label = "first feature"
    num_modules: int
    scale: float = 1.0
    networks: tuple[str, ...] = ()  # the names of the networks it was built with

    def init(self, key: jax.Array) -> dict[str, jax.Array]:
        return dict(updates=jnp.zeros((), jnp.int32), key=key, drawn=jnp.zeros(()))

    def act(self, state: Any, obs: jax.Array, key: jax.Array, epsilon: jax.Array) -> jax.Array:
        return jnp.full((self.num_modules,), self.scale * jnp.clip(obs[0], 0.0, 1.0))

    def update(self, state: Any, batch: Any, discount: jax.Array, key: jax.Array) -> tuple[Any, jax.Array]:
        carried, _ = jax.random.split(state["key"])
        new = dict(updates=state["updates"] + 1, key=carried, drawn=jax.random.uniform(key))
        return new, jnp.mean(batch.reward)  # "loss": the mean global reward


def make_first_feature(config, num_modules, obs_dim, nets, obs_shape):
    return FirstFeature(num_modules, config.fields_of("first_feature").scale, tuple(sorted(nets)))


arbitrators.register(
    "first_feature",
    make_first_feature,
    fields=FirstFeatureFields,
    pixel_networks=lambda cnn, config, num_modules: dict(reader=cnn.q(num_modules)),
)


def test_an_unknown_arbitrator_is_refused_in_one_line_that_lists_the_known_ones():
    with pytest.raises(ValueError, match=r"unknown arbitrator 'sarsa'; known: ddpg, .*arbiq, equal"):
        gj.make_config(arbitrator="sarsa")
    with pytest.raises(ValueError, match="applies to agent 'gracias'"):
        gj.make_config(agent="gmq", arbitrator="first_feature")


def test_an_arbitrator_defined_in_a_test_trains_through_make_trainer():
    env = Chain()
    config = gj.make_config(
        agent="gracias",
        arbitrator="first_feature",
        num_epochs=2,
        train_steps_per_epoch=40,
        learning_starts=10,
        batch_size=4,
        buffer_size=64,
        test_episodes=2,
        module_hidden=(8,),
    )
    learners, metrics = jax.jit(gj.make_trainer(config, env).train)(jax.random.PRNGKey(0), env.default_params)
    assert int(learners.arbitrator["updates"]) == 80 - 10  # one update per step from learning_starts on
    w = np.asarray(metrics["weights"])  # both w_i are the position / 10, which starts at 0.5
    assert np.all((w > 0) & (w <= 1)) and np.all(w[:, 0] == w[:, 1])
    loss = np.asarray(metrics["arbitrator_loss"])  # its "loss": mean global rewards, each -1 or +9
    assert np.all((loss >= -1) & (loss <= 9)) and loss[1] != 0


def test_an_arbitrator_defined_in_a_test_runs_through_the_sweep(tmp_path):
    from experiments import sweep

    out = tmp_path / "own"
    flags = TINY_SWEEP + [
        "--agents",
        "gracias",
        "--seeds",
        "1",
        "--settings",
        "1",
        "--episodes",
        "10",
        "--set",
        "arbitrator=first_feature",
        "--set",
        "first_feature.scale=0.5",
        "--out",
        str(out),
    ]
    assert sweep.main(flags) == 0
    with open(out / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert [r["agent"] for r in rows] == ["gracias"] and float(rows[0]["w_finish_race"]) == float(
        rows[0]["w_avoid_collision"]
    )
    assert 0 < float(rows[0]["w_finish_race"]) <= 0.5  # w = 0.5 * a feature in [0, 1]
    record = json.loads((out / "config.json").read_text())
    assert record["spec"]["set"]["first_feature.scale"] == 0.5
    assert record["agents"]["gracias"]["arbitrators"]["first_feature"] == {"scale": 0.5}
    assert (out / "figures" / "rollout_gracias.gif").exists() and (out / "figures" / "weight_map_gracias.png").exists()
    assert "first feature arbitrator's weights w" == __import__("experiments.rollout").rollout.bars_title(
        gj.agent.make_agent(
            gj.make_config(arbitrator="first_feature"),
            Chain(),
            Chain().reset(jax.random.PRNGKey(0), Chain().default_params)[0],
        )
    )


# --- a plug-in's own settings, its update key and its pixel networks ------------------------------------


def test_an_arbitrators_own_settings_are_named_checked_and_recorded_as_every_field_is():
    config = gj.make_config(agent="gracias", arbitrator="first_feature", **{"first_feature.scale": 0.5})
    arb = arbitrators.make("first_feature", config, 2, 3)
    assert config.fields_of("first_feature") == FirstFeatureFields(0.5) and arb.scale == 0.5
    np.testing.assert_allclose(arb.act(None, jnp.array([0.8, 0.0, 0.0]), jax.random.PRNGKey(0), 0.0), [0.4, 0.4])
    record = json.loads(json.dumps(dataclasses.asdict(config)))  # as config.json's "agents" holds it
    assert record["arbitrators"]["first_feature"] == {"scale": 0.5} and gj.make_config(**record) == config
    assert config.replace(module_lr=0.5).fields_of("first_feature").scale == 0.5
    assert gj.make_config().fields_of("first_feature").scale == 1.0  # its default
    with pytest.raises(
        ValueError,
        match=r"^Invalid config: first_feature.scale must be a finite number in \[0, 1\], "
        r"got 2.0.$",
    ):
        gj.make_config(**{"first_feature.scale": 2.0})
    with pytest.raises(
        ValueError,
        match=r"Unknown config key\(s\) \['first_feature.size'\]; valid keys: .*"
        r"first_feature.scale",
    ):
        gj.make_config(**{"first_feature.size": 2.0})


def test_register_refuses_settings_that_do_not_declare_their_type_and_range():
    @dataclass(frozen=True)
    class Undeclared:
        scale: float = 1.0

    @dataclass(frozen=True)
    class OutOfItsRange:
        scale: float = bounded(2.0, lo=0, hi=1)

    with pytest.raises(ValueError, match="declare scale's type and range with gracias_jax.fields.bounded"):
        arbitrators.register("undeclared", make_first_feature, fields=Undeclared)
    with pytest.raises(ValueError, match=r"its default scale must be a finite number in \[0, 1\], got 2.0"):
        arbitrators.register("out_of_range", make_first_feature, fields=OutOfItsRange)
    assert not {"undeclared", "out_of_range"} & set(arbitrators.names())


def test_set_takes_an_arbitrators_own_setting_through_the_sweeps_parser(capsys):
    """No training: the spec, its record as --resume reads it, and the config the plan builds from it."""
    from experiments import presets as P
    from experiments.sweep.flags import parse_args
    from experiments.sweep.spec import from_record

    flags = TINY_SWEEP + ["--agents", "gracias", "--set", "arbitrator=first_feature", "--out", "/nonexistent/x"]
    spec = parse_args(flags + ["--set", "first_feature.scale=0.25"])
    assert dict(spec.set)["first_feature.scale"] == 0.25
    assert from_record(json.loads(json.dumps(spec.record()))) == spec
    assert gj.make_config(**P.agent_config("gracias", spec.overrides)).fields_of("first_feature").scale == 0.25
    for text, message in (
        ("2", "first_feature.scale must be a finite number in [0, 1], got 2.0"),
        ("big", "first_feature.scale=big: not a float"),
    ):
        with pytest.raises(SystemExit) as exit_info:
            parse_args(flags + ["--set", f"first_feature.scale={text}"])
        assert exit_info.value.code == 2 and message in capsys.readouterr().err


def test_update_is_handed_the_steps_update_key_folded_never_a_sampling_key():
    """`loop.update` hands the arbitrator fold_in(k_update, ARBITRATOR_KEY), k_update being the train step's fourth
    key (the one its minibatch is sampled with): the test arbitrator keeps a uniform draw from the key it is given."""
    env, params = Chain(), Chain().default_params
    config = gj.make_config(
        agent="gracias", arbitrator="first_feature", learning_starts=4, batch_size=4, buffer_size=16, module_hidden=(8,)
    )
    trainer = gj.make_trainer(config, env)
    runner, step = jax.jit(trainer.init)(jax.random.PRNGKey(0), params), jax.jit(trainer.train_step)
    for t in range(6):
        k_update = jax.random.split(runner.key, 4)[3]
        runner, _ = step(runner, params, t)
        drawn = float(runner.learners.arbitrator["drawn"])
        if t < 4:  # no update before learning starts
            assert drawn == 0.0
            continue
        assert drawn == float(jax.random.uniform(jax.random.fold_in(k_update, loop.ARBITRATOR_KEY)))
        assert drawn != float(jax.random.uniform(k_update))


class PixelShaped:
    """What `gracias_jax.families.ale.make_cnn_agent` reads of a pixel env (no emulator: nothing is stepped)."""

    name, num_modules, num_actions = "pixels", 2, 3


def test_a_pixel_domain_asks_the_plugin_for_its_networks():
    from gracias_jax.families import ale

    agent = ale.make_cnn_agent(gj.make_config(arbitrator="first_feature"), PixelShaped())
    assert agent.arbitrator.networks == ("module", "reader")  # the modules' CNN and the plug-in's own
    sac = ale.make_cnn_agent(gj.make_config(arbitrator="sac"), PixelShaped()).arbitrator.learner
    assert type(sac.actor).__name__ == "NatureQNet" and sac.actor.num_actions == 2 * 2  # w's mean and log-std
    with pytest.raises(ValueError, match="arbitrator 'scripted_w' has no networks for a pixel domain"):
        ale.make_cnn_agent(gj.make_config(arbitrator="scripted_w"), PixelShaped())


# --- exploration as executed: epsilon per step, and the share of exploratory steps, for every agent ----

RUNS, STEPS, DECAY = 192, 48, 32  # epsilon falls from 1 to 0.25 over 32 steps, then stays


def greedy_choice(agent: Any, learners: Any, data: dict[str, jax.Array]) -> tuple[np.ndarray, np.ndarray]:
    """(executed, greedy) for every stored step: the arbitrator's w (GRACIAS), the module index (Arbi-Q)
    or the action (GM-Q, DDQN), recomputed from the stored inputs at epsilon 0."""
    q = jax.vmap(jax.vmap(agent.modules.q_values, (None, 0)), (0, 0))(learners.modules.params, data["module_obs"])
    if not agent.arbitrator.learns:
        return np.asarray(data["action"]), np.asarray(
            jax.vmap(jax.vmap(joint_action, (None, 0)), (None, 0))(jnp.ones(agent.num_modules), q)
        )
    greedy_w = jax.vmap(jax.vmap(agent.arbitrator.act, (None, 0, None, None)), (0, 0, None, None))(
        learners.arbitrator, data["arb_obs"], jax.random.PRNGKey(0), 0.0
    )
    if agent.arbitrator.one_hot:
        return np.asarray(data["weights"]).argmax(-1), np.asarray(greedy_w).argmax(-1)
    return np.asarray(data["weights"]), np.asarray(greedy_w)


@pytest.mark.parametrize(
    "name, share_if_exploring", [("gracias", 1.0), ("arbiq", 1 / 2), ("gmq", 2 / 3), ("ddqn", 2 / 3)]
)
def test_exploration_follows_the_epsilon_schedule_as_executed(name, share_if_exploring):
    """Nothing learns (learning_starts > STEPS), so step t's executed choice differs from the greedy one
    exactly when it explored and the random pick is not the greedy one: GRACIAS's noisy w always
    differs, Arbi-Q's random index is the greedy one with probability 1/2, GM-Q's and DDQN's random
    action with probability 1/3. Over RUNS runs the share per step follows epsilon(t)."""
    env = Chain()
    config = gj.make_config(
        agent=name,
        epsilon_start=1.0,
        epsilon_end=0.25,
        epsilon_decay_steps=DECAY,
        learning_starts=10 * STEPS,
        buffer_size=STEPS,
        module_hidden=(8,),
        arbitrator_hidden=(8,),
    )
    trainer = gj.make_trainer(config, env)
    agent, init, train_step = trainer.agent, trainer.init, trainer.train_step
    runners = jax.vmap(init, (0, None))(jax.random.split(jax.random.PRNGKey(1), RUNS), env.default_params)
    step_all = jax.vmap(train_step, (0, None, None))
    runners, _ = jax.jit(lambda r: run_steps(step_all, r, env.default_params, jnp.arange(STEPS)))(runners)
    executed, greedy = greedy_choice(agent, runners.learners, runners.memory.data)
    # GRACIAS's w: "differs" means more than 1e-5, far below its exploration noise (width 0.1+) and far above
    # the float32 ulps by which the scan's w and the w recomputed here (two compiled programs) may differ
    differs = (
        np.any(np.abs(executed - greedy) > 1e-5, axis=-1) if executed.ndim == 3 else executed != greedy
    )  # [RUNS, STEPS]
    epsilon = np.asarray(optax.linear_schedule(1.0, 0.25, DECAY)(np.arange(STEPS)))
    expected = epsilon * share_if_exploring
    if name == "gracias":
        np.testing.assert_array_equal(differs[:, 0], True)  # epsilon(0) = 1: every run explored
    for window in (slice(0, 8), slice(12, 20), slice(24, 32), slice(32, 48)):  # a 4-sigma band per window
        got, want = differs[:, window].mean(), expected[window].mean()
        sigma = np.sqrt(want * (1 - want) / (RUNS * (window.stop - window.start))) + 1e-9
        assert abs(got - want) < 4 * sigma + 0.01, (
            f"{name}, steps {window}: explored {got:.3f}, epsilon says {want:.3f}"
        )


# --- when learning starts, and Arbi-Q's update on the index that acted -------------------------------


def hop_runner(agent: str, learning_starts: int, batch_size: int):
    config = gj.make_config(
        agent=agent,
        module_hidden=(8,),
        arbitrator_hidden=(8,),
        batch_size=batch_size,
        buffer_size=64,
        learning_starts=learning_starts,
        epsilon_start=0.0,
        epsilon_end=0.0,
        module_gamma=GAMMA,
        arbitrator_gamma=GAMMA,
    )
    trainer = gj.make_trainer(config, Hop())
    agent_, init, train_step = trainer.agent, trainer.init, trainer.train_step
    params = HopParams(terminal=0.0)  # truncated: the targets bootstrap
    return agent_, jax.jit(init)(jax.random.PRNGKey(0), params), jax.jit(train_step), params


@pytest.mark.parametrize("learning_starts, batch_size", [(6, 4), (2, 4)])
def test_learning_starts_at_the_larger_of_learning_starts_and_batch_size(learning_starts, batch_size):
    _, runner, train_step, params = hop_runner("gracias", learning_starts, batch_size)
    first = runner.learners
    start = max(learning_starts, batch_size)
    for t in range(start):
        runner, stats = train_step(runner, params, t)
        assert trees_equal(runner.learners, first), f"learned at step {t} < {start}"
    runner, stats = train_step(runner, params, start)
    assert not trees_equal(runner.learners.modules.params, first.modules.params)
    assert not trees_equal(runner.learners.arbitrator.critic, first.arbitrator.critic)


def test_arbiq_learns_on_the_index_of_the_module_that_acted():
    """Every Hop transition is the same: x0 -> x1, global reward 1, truncated (bootstrapped). Greedy,
    the arbitrator picks index i* = argmax Q_idx(x0) on every step, so its Double-DQN loss is
    0.5 (y - Q_idx(x0)[i*])^2 with y = 1 + gamma Q_target(x1)[argmax Q_online(x1)], by hand."""
    agent, runner, train_step, params = hop_runner("arbiq", 4, 4)
    a = runner.learners.arbitrator
    x0, x1 = np.array([1.0, 0.0]), np.array([1.0, 1.0])
    net = lambda p, x: mlp(jax.tree.map(lambda v: np.asarray(v)[0], p["params"]), x)  # noqa: E731
    acted = int(net(a.params, x0).argmax())
    for t in range(4):
        runner, _ = train_step(runner, params, t)
    np.testing.assert_array_equal(np.asarray(runner.memory.data["weights"][:4]).argmax(-1), acted)
    runner, stats = train_step(runner, params, 4)
    y = 1.0 + GAMMA * net(a.target_params, x1)[net(a.params, x1).argmax()]
    np.testing.assert_allclose(stats["arbitrator_loss"], 0.5 * (y - net(a.params, x0)[acted]) ** 2, rtol=1e-4)
    other = 1 - acted  # the loss on the index that did not act is another number
    assert abs(0.5 * (y - net(a.params, x0)[other]) ** 2 - float(stats["arbitrator_loss"])) > 1e-3


# --- the corner metrics (w_corner, w0_<module>, w1_<module>) by hand, on a scripted w ------------------


@struct.dataclass
class TimedState:
    time: jax.Array
    length: jax.Array  # 2 or 5, drawn at reset: the test games end at different steps


@struct.dataclass
class TimedParams:
    max_steps_in_episode: int = 50


class Timed(ModularEnvironment):
    """Nothing to learn: one action, zero rewards; the arbitrator sees the step t of the episode."""

    module_names = ("a", "b")
    params_class = TimedParams
    num_actions = 1

    def _obs(self, state: TimedState) -> Observation:
        x = jnp.stack([state.time.astype(jnp.float32), 0.0])
        return Observation(full=x, arbitrator=x, modules=(x, x))

    def reset_env(self, key, params):
        state = TimedState(jnp.zeros((), jnp.int32), jnp.where(jax.random.bernoulli(key), 2, 5))
        return self._obs(state), state

    def step_env(self, key, state, action, params):
        state = state.replace(time=state.time + 1)
        return (
            self._obs(state),
            state,
            jnp.float32(0.0),
            state.time >= state.length,
            {"module_rewards": jnp.zeros(2, jnp.float32)},
        )


# w at step t (rows t = 0..4; then 0.3 everywhere): the corner band is 0.01 (gracias_jax.loop.CORNER)
SCRIPT = np.array(
    [
        [0.0, 1.0],  # exactly at 0 and at 1: a corner
        [0.995, 0.005],  # just inside the band at 1 and at 0: a corner
        [0.985, 0.0],  # 0.985 just outside the band: no corner, though w_b is at 0
        [0.5, 1.0],  # mixed: no corner, w_b at 1
        [1.0, 1.0],  # both at 1: a corner
        [0.3, 0.3],
    ],
    np.float32,
)


@dataclass(frozen=True)
class Scripted(Traits):
    label = "scripted"

    def init(self, key: jax.Array) -> dict[str, jax.Array]:
        return {}

    def act(self, state: Any, obs: jax.Array, key: jax.Array, epsilon: jax.Array) -> jax.Array:
        return jnp.asarray(SCRIPT)[jnp.minimum(obs[0].astype(jnp.int32), len(SCRIPT) - 1)]

    def update(self, state: Any, batch: Any, discount: jax.Array, key: jax.Array) -> tuple[Any, jax.Array]:
        return state, jnp.zeros(())


arbitrators.register("scripted_w", lambda config, num_modules, obs_dim, nets, obs_shape: Scripted())


def test_the_corner_metrics_count_the_scripted_w_of_live_test_steps_only():
    """A game of length L counts its steps t = 0..L-1 (SCRIPT's first L rows); a game that ended (L = 2)
    while the others play on (L = 5) counts nothing more. By hand, per game: corners 2 (L = 2) or 3
    (t = 0, 1, 4); w_a at 0 once (t = 0); w_b at 0 once or twice (t = 1, 2); w_a at 1 once or twice
    (t = 1, 4); w_b at 1 once or three times (t = 0, 3, 4). Each share is over all live steps."""
    from experiments.report import saturation_columns

    n, env = 8, Timed()
    config = gj.make_config(
        agent="gracias", arbitrator="scripted_w", test_episodes=n, module_hidden=(4,), batch_size=4, buffer_size=8
    )
    trainer = gj.make_trainer(config, env)
    learners = trainer.init(jax.random.PRNGKey(0), env.default_params).learners
    metrics = jax.device_get(jax.jit(trainer.evaluate)(learners, env.default_params, jax.random.PRNGKey(3)))
    steps = round(float(metrics["test_length"]) * n)  # 2 n2 + 5 n5 live steps
    n5 = (steps - 2 * n) // 3
    n2 = n - n5
    assert 0 < n5 < n and 2 * n2 + 5 * n5 == steps, f"both lengths must occur, got {steps} steps in {n} games"
    np.testing.assert_allclose(metrics["w_corner"], (2 * n2 + 3 * n5) / steps, rtol=1e-6)
    np.testing.assert_allclose(metrics["w_at0"], [(n2 + n5) / steps, (n2 + 2 * n5) / steps], rtol=1e-6)
    np.testing.assert_allclose(metrics["w_at1"], [(n2 + 2 * n5) / steps, (n2 + 3 * n5) / steps], rtol=1e-6)
    columns = saturation_columns(
        {k: np.asarray(v)[None] for k, v in metrics.items()},
        env.module_names,
        False,
        lambda x: np.asarray(x).reshape(-1),
    )  # the metrics.csv columns
    np.testing.assert_allclose(
        [columns[c][0] for c in ("w_corner", "w0_a", "w0_b", "w1_a", "w1_b")],
        [metrics["w_corner"], *metrics["w_at0"], *metrics["w_at1"]],
    )
