"""The MO domains at the discount they train with (issue 36 item 3): their PROTOCOL's discount and exploration
rule, the test games' discounted vector returns, the discounted fronts and optimum, and hypervolume, expected
utility and maximum utility loss (experiments/mo_metrics.py) on fronts worked by hand."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import struct

import envs
from envs.core import ModularEnvironment, Observation
from envs.protocol import Protocol
from experiments import mo_metrics
from experiments.sweep.flags import parse_args
from experiments.sweep.plan import make_plan

# --------------------------------------------------------------------------------------------- the protocol


def _plan(argv):
    return make_plan(parse_args(argv + ["--seeds", "1", "--out", "/nonexistent/never-written"]))


def test_mo_domains_train_at_0_99_and_explore_over_a_tenth_of_the_run():
    for name in ("deep_sea_treasure", "mo:deep-sea-treasure-v0"):
        p = envs.protocol(name)
        assert p.config == {"module_gamma": 0.99, "arbitrator_gamma": 0.99} and p.exploration_fraction == 0.1
    plan = _plan(["--env", "deep_sea_treasure", "--preset", "comparable", "--episodes", "1000"])
    for c in plan.configs.values():  # 100 epochs of 1,000 env steps: epsilon falls over 10,000
        assert (c.module_gamma, c.arbitrator_gamma, c.epsilon_decay_steps) == (0.99, 0.99, 10_000)
    plan = _plan(
        [
            "--env",
            "deep_sea_treasure",
            "--preset",
            "front",
            "--episodes",
            "30",
            "--set",
            "epsilon_decay_steps=77",
            "--set",
            "module_gamma=0.5",
        ]
    )
    assert {(c.module_gamma, c.arbitrator_gamma, c.epsilon_decay_steps) for c in plan.configs.values()} == {
        (0.5, 0.99, 77)
    }  # --set wins
    plan = _plan(["--env", "racetrack", "--preset", "comparable", "--episodes", "20"])
    assert {(c.module_gamma, c.epsilon_decay_steps) for c in plan.configs.values()} == {(0.9, 10_000)}  # unchanged
    assert Protocol(exploration_fraction=0.1).epsilon_decay_steps(20_000) == 2_000
    assert Protocol().epsilon_decay_steps(20_000) is None
    with pytest.raises(ValueError, match="exploration_fraction must be None or a number in"):
        Protocol(exploration_fraction=0.0)


# --------------------------------------------------------------------------------------------- fronts and measures

G = 0.99


def test_the_discounted_deep_sea_treasure_front_is_worked_by_hand_and_is_mo_gymnasiums():
    from envs import deep_sea_treasure as dst

    convex = dst.front(False, G)
    # treasure 0.7 one step away: (0.7, -1); 8.2 three steps: 8.2 g^2, -(1 + g + g^2); 11.5 five steps: 11.5 g^4, ...
    assert convex[0] == pytest.approx((0.7, -1.0))
    assert convex[1] == pytest.approx((8.2 * 0.9801, -(1 + 0.99 + 0.9801)))
    assert convex[2] == pytest.approx((11.5 * 0.99**4, -(1 - 0.99**5) / 0.01))
    assert convex[-1] == pytest.approx((23.7 * 0.99**18, -(1 - 0.99**19) / 0.01))  # 19 steps
    assert dst.front(False) == [(v, -n) for v, n in dst.shortest_paths(False)]  # undiscounted, as before
    # the best discounted return of weights (1, 1): 14 at 7 steps (undiscounted it is 23.7 - 19 = 4.7 < 7.1 at 8.2)
    params = dst.EnvParams(weights=(1.0, 1.0))
    assert dst.optimum(params, G) == pytest.approx(14 * 0.99**6 - sum(0.99**t for t in range(7)))
    assert dst.optimum(params) == pytest.approx(7.1)
    assert dst.optimum(dst.EnvParams(weights=(1.0, 0.0)), G) == pytest.approx(23.7 * 0.99**18)
    mo = pytest.importorskip("mo_gymnasium")
    import warnings

    from envs import mo_gymnasium

    for concave, env_id in ((False, "deep-sea-treasure-v0"), (True, "deep-sea-treasure-concave-v0")):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            theirs = sorted(tuple(map(float, p)) for p in mo.make(env_id).unwrapped.pareto_front(gamma=G))
        np.testing.assert_allclose(dst.front(concave, G), theirs, rtol=0, atol=1e-12)
        adapter = envs.domain(f"mo:{env_id}")
        np.testing.assert_allclose(sorted(adapter.true_front(None, G)), theirs)
    # minecart's and resource-gathering's fronts are known discounted only (the undiscounted optimum stays unknown)
    rg = envs.domain("mo:resource-gathering-v0")
    params = mo_gymnasium.MOParams(weights=(0.0, 0.0, 1.0), module_scales=(1.0, 1.0, 1.0))
    assert rg.optimum(params) is None and rg.optimum(params, G) == pytest.approx(0.99**9)  # the gem, 10 steps
    assert rg.true_front(params) is None and len(rg.true_front(params, G)) == 3


def test_hypervolume_expected_utility_and_maximum_utility_loss_of_a_tiny_front_by_hand():
    ours, true = np.array([(2.0, 0.0), (0.0, 1.0)]), np.array([(2.0, 0.0), (0.0, 2.0), (1.5, 1.5)])
    weights = np.array([(1.0, 0.0), (0.5, 0.5), (0.0, 1.0)])
    # best w . v: ours 2, max(1, 0.5) = 1, 1; the true front's 2, 1.5, 2
    assert mo_metrics.expected_utility(ours, weights) == pytest.approx(4 / 3)
    assert mo_metrics.maximum_utility_loss(ours, true, weights) == pytest.approx(1.0)  # at w = (0, 1)
    assert mo_metrics.maximum_utility_loss(true, true, weights) == 0.0
    # [-1, 2] x [-1, 0] and [-1, 0] x [-1, 1] overlap in one unit square: 3 + 2 - 1
    assert mo_metrics.hypervolume(ours, np.array([-1.0, -1.0])) == pytest.approx(4.0)
    assert mo_metrics.scores(ours, None, None, weights) == dict(hypervolume=None, eum=pytest.approx(4 / 3), mul=None)
    two, three = mo_metrics.weight_grid(2), mo_metrics.weight_grid(3)
    assert two.shape == (101, 2) and tuple(two[0]) == (1.0, 0.0) and tuple(two[50]) == (0.5, 0.5)
    assert three.shape == (231, 3) and np.allclose(three.sum(1), 1) and len({tuple(w) for w in three}) == 231
    for env in ("deep_sea_treasure", "mo:minecart-v0", "mo:resource-gathering-v0"):
        assert env in mo_metrics.REFERENCE_POINTS
    assert "our own" in mo_metrics.REFERENCE_POINTS["mo:resource-gathering-v0"][1]


# --------------------------------------------------------------------------------------------- the test games


def _evaluate(config, env, params, test_env=None, key=0):
    import gracias_jax as gj

    trainer = gj.make_trainer(config, env, test_env=test_env)
    runner = trainer.init(jax.random.PRNGKey(key), params)
    return trainer, runner, jax.device_get(jax.jit(trainer.evaluate)(runner.learners, params, jax.random.PRNGKey(1)))


@pytest.mark.parametrize("name", ["deep_sea_treasure", "mo:deep-sea-treasure-v0"])
def test_test_games_record_vector_returns_undiscounted_and_at_the_training_discount(name):
    """One test game of length L: the time objective's -1s sum to -L, discounted to -(1 - g^L) / (1 - g); a
    treasure found ends the game, on its last step: discounted g^(L - 1) times. The global returns are w . v."""
    import gracias_jax as gj

    if name.startswith("mo:"):
        pytest.importorskip("mo_gymnasium")
        env, params = envs.make(name, num_envs=1, weights=(1.0, 0.5))
        test_env, _ = envs.make(name, num_envs=1)
    else:
        (env, params), test_env = envs.make(name, weights=(1.0, 0.5)), None
    for key in range(4):  # untrained policies: some wander the whole time limit, some find a treasure
        config = gj.make_config(
            agent="gmq", test_episodes=1, module_gamma=G, batch_size=4, buffer_size=8, module_hidden=(8,)
        )
        _, _, m = _evaluate(config, env, params, test_env, key)
        length = float(m["test_length"])
        vec, dvec = np.asarray(m["test_vec"], np.float64), np.asarray(m["test_dvec"], np.float64)
        assert vec[1] == -length and dvec[1] == pytest.approx(-(1 - G**length) / (1 - G), rel=1e-5)
        assert dvec[0] == pytest.approx(vec[0] * G ** (length - 1), rel=1e-5)
        assert float(m["test_return"]) == pytest.approx(vec @ [1.0, 0.5], abs=1e-4)
        assert float(m["test_dreturn"]) == pytest.approx(dvec @ [1.0, 0.5], abs=1e-4)
    if test_env is not None:
        env.close()
        test_env.close()


@struct.dataclass
class TicksState:
    time: jax.Array


@struct.dataclass
class TicksParams:
    length: int = 3
    max_steps_in_episode: int = 50


class Ticks(ModularEnvironment):
    """Nothing to learn: step t (from 0) pays the vector (1, t), the global reward (1, 0.5) . (1, t); the
    episode ends after `length` steps."""

    module_names = ("one", "tick")
    params_class = TicksParams
    num_actions = 2

    def _obs(self, state: TicksState) -> Observation:
        x = jnp.stack([state.time.astype(jnp.float32), 0.0])
        return Observation(full=x, arbitrator=x, modules=(x, x))

    def reset_env(self, key, params):
        state = TicksState(jnp.zeros((), jnp.int32))
        return self._obs(state), state

    def step_env(self, key, state, action, params):
        vector = jnp.stack([1.0, state.time.astype(jnp.float32)])
        state = state.replace(time=state.time + 1)
        return (
            self._obs(state),
            state,
            vector @ jnp.asarray([1.0, 0.5]),
            state.time >= params.length,
            {"module_rewards": vector, "reward_vector": vector},
        )


def test_the_discounted_test_returns_of_a_three_step_game_by_hand():
    """Rewards (1, 0), (1, 1), (1, 2) at gamma 1/2: (3, 3) undiscounted, (1 + 1/2 + 1/4, 1/2 + 2/4) = (1.75, 1)
    discounted; the global reward's: 3 + 1.5 = 4.5 and 1.75 + 0.5 = 2.25."""
    import gracias_jax as gj

    env = Ticks()
    config = gj.make_config(
        agent="gracias",
        test_episodes=3,
        module_gamma=0.5,
        batch_size=4,
        buffer_size=8,
        module_hidden=(4,),
        arbitrator_hidden=(4,),
    )
    _, _, m = _evaluate(config, env, env.default_params)
    np.testing.assert_allclose(m["test_vec"], (3.0, 3.0))
    np.testing.assert_allclose(m["test_dvec"], (1.75, 1.0))
    assert (float(m["test_return"]), float(m["test_dreturn"]), float(m["test_length"])) == (4.5, 2.25, 3.0)
    from experiments import report

    metrics = {k: np.asarray(v)[None, None, None] for k, v in m.items()}  # [S, R, E, ...] of one run and epoch
    metrics.update(
        env_steps=np.zeros((1, 1, 1)),
        train_episodes=np.zeros((1, 1, 1)),
        train_return=np.zeros((1, 1, 1)),
        train_length=np.zeros((1, 1, 1)),
        epsilon=np.zeros((1, 1, 1)),
        arbitrator_loss=np.zeros((1, 1, 1)),
        module_loss=np.zeros((1, 1, 1, 2)),
    )
    table = report.metrics_table("gracias", [1], metrics, env.module_names)
    assert {c: float(table[c][0]) for c in table if c.startswith(("test_vec", "test_dvec", "test_dreturn"))} == {
        "test_dreturn": 2.25,
        "test_vec_one": 3.0,
        "test_vec_tick": 3.0,
        "test_dvec_one": 1.75,
        "test_dvec_tick": 1.0,
    }


def test_domains_without_a_vector_reward_report_no_vector_columns():
    import gracias_jax as gj

    env, params = envs.make("racetrack", max_steps_in_episode=5)
    _, _, m = _evaluate(gj.make_config(agent="gmq", test_episodes=2, batch_size=4, buffer_size=8), env, params)
    assert not {"test_vec", "test_dvec", "test_dreturn"} & set(m)


# --------------------------------------------------------------------------------------------- GM-Q's preference


def test_front_gmq_acts_with_the_preference_and_its_modules_never_see_it():
    import gracias_jax as gj

    plan = _plan(["--env", "deep_sea_treasure", "--preset", "front", "--episodes", "10"])
    assert plan.configs["gmq"].gmq_weights == "preference"
    assert {n: c.gmq_weights for n, c in plan.configs.items() if n != "gmq"} == {
        "gracias": "ones",
        "arbiq": "ones",
        "ddqn": "ones",
    }
    env, _ = envs.make("deep_sea_treasure")
    params = env.default_params.replace(weights=(0.3, 0.7))
    # epsilon 1 throughout: random actions, drawn alike whatever w is, so both runs see the same experience
    fields = dict(
        agent="gmq",
        num_epochs=1,
        train_steps_per_epoch=60,
        learning_starts=20,
        batch_size=4,
        buffer_size=64,
        test_episodes=2,
        module_hidden=(8,),
        epsilon_start=1.0,
        epsilon_end=1.0,
    )
    runs = {}
    for weights in ("ones", "preference"):
        trainer = gj.make_trainer(gj.make_config(**fields, gmq_weights=weights), env)
        runs[weights] = jax.device_get(jax.jit(trainer.train)(jax.random.PRNGKey(0), params))
        assert (
            trainer.agent.preference(params) is None
            if weights == "ones"
            else np.allclose(trainer.agent.preference(params), (0.3, 0.7))
        )
    (ones, m1), (pref, m2) = runs["ones"], runs["preference"]
    np.testing.assert_allclose(m1["weights"][0], (1.0, 1.0))
    np.testing.assert_allclose(m2["weights"][0], (0.3, 0.7), rtol=1e-6)  # GM-Q's acting weights: the preference
    for a, b in zip(jax.tree.leaves(ones.modules), jax.tree.leaves(pref.modules)):
        np.testing.assert_array_equal(a, b)  # the same experience: the modules learnt bit for bit the same
    np.testing.assert_array_equal(m1["module_loss"], m2["module_loss"])
    # DDQN's single net keeps w = 1; an env without a preference is refused in one line
    ddqn = gj.make_trainer(gj.make_config(**{**fields, "agent": "ddqn"}, gmq_weights="preference"), env)
    assert ddqn.agent.preference(params) is None
    race, race_params = envs.make("racetrack", max_steps_in_episode=5)
    with pytest.raises(ValueError, match="needs an env that declares one"):
        jax.eval_shape(
            gj.make_trainer(gj.make_config(**fields, gmq_weights="preference"), race).train,
            jax.random.PRNGKey(0),
            race_params,
        )
