"""The Qbert trainer (gracias_jax.families.ale, `experiments.sweep --env qbert`): a smoke sweep, the frame ring
(exact stacks, reset steps never sampled, frames stored once), the CNNs and every agent's shapes."""

from __future__ import annotations

import dataclasses
import json
import math
import os

import pytest

from tests.helpers import Killed, metrics_rows, raise_killed
from tests.optional import require

require("ale_py", "pip install '.[atari]'")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import envs  # noqa: E402
import gracias_jax as gj  # noqa: E402
from envs import qbert  # noqa: E402
from gracias_jax import families, networks  # noqa: E402
from gracias_jax.families import ale  # noqa: E402
from gracias_jax.replay import frames as frame_replay  # noqa: E402

GAMES = 2
SMOKE_GAMES = 4
SMOKE = [
    "--env",
    "qbert",
    "--steps",
    "3000",
    "--epoch-steps",
    "1000",
    "--num-envs",
    str(SMOKE_GAMES),
    "--test-episodes",
    "2",
    "--max-test-steps",
    "30",
    "--buffer-size",
    "2000",
    "--batch-size",
    "8",
    "--learning-starts",
    "2900",
    "--agents",
    "gracias",
    "--settings",
    "1",
    "--seeds",
    "1",
    "--num-threads",
    "1",
    "--set",
    "epsilon_decay_steps=3000",
    "--set",
    "target_update_period=50",
    "--quiet",
    "--map-episodes",
    "0",
    "--gif-frames",
    "0",
]


def _saved(state_dir: str) -> dict:
    """A run's latest checkpoint, read without a template (orbax's own structure): its replay ring and its
    metrics so far."""
    import orbax.checkpoint as ocp

    with ocp.CheckpointManager(os.path.abspath(state_dir)) as manager:
        state = manager.restore(manager.latest_step(), args=ocp.args.Composite(state=ocp.args.StandardRestore()))
    ring = state["state"]["carry"]["runners"]["memory"]
    ring = {k: jnp.asarray(v[0]) for k, v in ring.items()}  # the batch of one run
    return dict(
        memory=frame_replay.FrameRing(**ring),
        metrics={k: np.asarray(v[0]) for k, v in state["state"]["metrics"].items()},
    )


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    """4 games x 750 vector steps of GRACIAS (the last 25 with updates) through `experiments.sweep --env qbert`,
    killed after the checkpoint of epoch 2 and resumed (`killed`: what the folder held in between, and the
    checkpoint's replay; `restarts`: how often the resumed run built new games)."""
    from experiments import sweep

    out = str(tmp_path_factory.mktemp("qbert"))
    state_dir = os.path.join(out, "checkpoints", "gracias", "run0", "state")
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(os, "kill", raise_killed)
        with pytest.raises(Killed):
            sweep.run(SMOKE + ["--out", out, "--checkpoint-every", "1", "--debug-kill-after-checkpoints", "2"])
    killed = dict(
        _saved(state_dir),
        checkpoint_steps=sorted(os.listdir(state_dir)),
        csv=os.path.exists(os.path.join(out, "metrics.csv")),
    )
    restarts = []
    with pytest.MonkeyPatch.context() as patch:
        counted = dataclasses.replace(ale.FAMILY, restart=lambda *a: restarts.append(1) or ale.restart_games(*a))
        patch.setitem(families._TABLE, "ale", counted)
        result = sweep.run(["--resume", out, "--quiet"])
    assert result.exit_code == 0
    result.killed, result.restarts = killed, len(restarts)
    return result


@pytest.mark.slow  # the module's `smoke` fixture: a killed and resumed Qbert sweep
def test_smoke_training_writes_finite_metrics(smoke):
    rows = metrics_rows(smoke.out)
    assert [int(r["epoch"]) for r in rows] == [1, 2, 3]
    assert [float(r["env_steps"]) for r in rows] == [1000.0, 2000.0, 3000.0]
    last = rows[-1]
    assert float(last["updates"]) == 25  # (3000 - 2900) env steps / 4 games: one update per vector step
    for name in (
        "test_return",
        "test_length",
        "loss_arbitrator",
        "loss_life",
        "loss_color_transition",
        "loss_disc",
        "loss_green",
        "w_life",
        "w_green",
        "epsilon",
    ):
        assert math.isfinite(float(last[name])), name
    assert float(rows[0]["loss_life"]) == 0.0  # no update before learning_starts
    assert float(last["loss_life"]) > 0.0
    assert (
        sum(float(r["train_episodes"]) for r in rows) >= 1
    )  # mostly random play (epsilon 1 -> 0.1 over the run) loses its lives
    weights = [float(last[f"w_{m}"]) for m in qbert.Qbert.module_names]
    assert all(0.0 <= w <= 1.0 for w in weights)
    for r in rows:  # what the epoch's training games paid each module for (envs.qbert_rewards.EVENT_COLUMNS)
        assert all(float(r[c]) >= 0.0 for c in qbert.Qbert.event_columns)
        assert float(r["events_lives_lost"]) >= float(r["train_episodes"])  # every game over is a life lost
    with open(os.path.join(smoke.out, "config.json")) as f:
        config = json.load(f)
    assert (
        config["agents"]["gracias"]["buffer_size"] == 2000 and config["spec"]["domain_set"]["num_envs"] == SMOKE_GAMES
    )


@pytest.mark.slow  # the module's `smoke` fixture: a killed and resumed Qbert sweep
def test_smoke_run_writes_the_sweeps_summary_and_figures(smoke):
    """The run folder of every domain: summary.md with the final returns and problems, and the figures."""
    from experiments.figures import is_png

    for name in ("learning_curves.png", "final_returns.png", "weights.png"):
        assert is_png(os.path.join(smoke.out, "figures", name)), name
    with open(os.path.join(smoke.out, "summary.md")) as f:
        summary = f.read()
    assert summary.startswith("# Sweep `default` on qbert")
    assert "| GRACIAS |" in summary and "3 epochs x 1000 env steps" in summary
    assert "![weights.png](figures/weights.png)" in summary
    with open(os.path.join(smoke.out, "config.json")) as f:
        assert "figures/learning_curves.png" in json.load(f)["summary"]["figures"]  # what run_folder redraws


@pytest.mark.slow  # the module's `smoke` fixture: a killed and resumed Qbert sweep
def test_killed_sweep_resumes_with_new_games_and_finishes(smoke):
    from experiments import sweep

    assert smoke.killed["checkpoint_steps"] == ["2"]  # the latest only
    assert not smoke.killed["csv"]  # the sweep writes an agent's rows when its grid is done
    saved = smoke.killed["metrics"]["test_return"]  # epochs 1, 2 in the checkpoint, NaN after
    assert np.isfinite(saved[:2]).all() and np.isnan(saved[2:]).all()
    rows = metrics_rows(smoke.out)
    assert [r["test_return"] for r in rows[:2]] == pytest.approx(saved[:2].tolist(), rel=1e-5)  # kept as saved
    assert smoke.restarts == 1  # the run went on from its checkpoint, with new ALE games
    run = os.path.join(smoke.out, "checkpoints", "gracias", "run0")
    assert os.listdir(run) == ["final"]  # finished: the resumable state (and its replay) dropped
    path = os.path.join(smoke.out, "metrics.csv")
    with open(path) as f:
        written = f.read()
    again = sweep.run(["--resume", smoke.out, "--quiet"])  # a finished folder: nothing reruns
    assert again.results["gracias"].resumed_at == 3
    with open(path) as f:
        assert f.read() == written


@pytest.mark.slow  # the module's `smoke` fixture: a killed and resumed Qbert sweep
def test_resume_refuses_other_flags(smoke, capsys):
    from experiments import qbert as alias, sweep

    for main, argv in (
        (sweep.main, ["--resume", smoke.out, "--steps", "4000"]),
        (alias.main, ["--resume", smoke.out, "--num-envs", "2"]),
    ):
        with pytest.raises(SystemExit) as exit_info:
            main(argv)
        assert exit_info.value.code == 2
        assert "cannot change" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:  # a sweep into the folder with another record
        sweep.main([*SMOKE, "--num-envs", "2", "--out", smoke.out])
    assert exit_info.value.code == 2
    assert "domain_set.num_envs (4 there, 2 here)" in capsys.readouterr().err


@pytest.mark.slow
def test_a_diverging_run_is_stopped_and_the_next_one_runs(tmp_path):
    from experiments import sweep

    result = sweep.run(
        [
            "--env",
            "qbert",
            "--steps",
            "300",
            "--epoch-steps",
            "100",
            "--num-envs",
            "2",
            "--test-episodes",
            "1",
            "--max-test-steps",
            "5",
            "--buffer-size",
            "200",
            "--batch-size",
            "4",
            "--learning-starts",
            "100",
            "--agents",
            "arbiq",
            "--settings",
            "1",
            "--seeds",
            "2",
            "--num-threads",
            "1",
            "--set",
            "arbitrator_lr=1e38",
            "--quiet",
            "--out",
            str(tmp_path),
        ]
    )
    assert result.exit_code == 0
    rows = metrics_rows(str(tmp_path))
    assert [(r["seed"], r["epoch"], r["diverged"]) for r in rows] == [(0, e, 1) for e in (1, 2, 3)] + [
        (1, e, 1) for e in (1, 2, 3)
    ]  # a diverged run: every row diverged=1, NaN from its epoch on
    assert [math.isnan(r["test_return"]) for r in rows[:3]] == [False, True, True]
    assert len(result.problems) == 2 and "setting 1, seed 0" in result.problems[0]
    assert "NaN/Inf in epoch 1" in result.problems[0]  # 0-based: the second epoch


@pytest.mark.slow  # the module's `smoke` fixture: a killed and resumed Qbert sweep
def test_smoke_run_is_bit_identical_to_its_reference(smoke):
    """The smoke sweep's every metric and its final learners, bit for bit, as recorded on the one trainer's
    key layout (issue 22; tests/trainer_references.py says how to rerecord; `GRACIAS_WRITE_REFERENCES=1`
    rewrites the file, then this test fails to say so). The reference holds per CPU and per number of cores the
    process may use: pinned to one core (`taskset -c 0`) on a two-core machine it differs (measured 2026-12-25),
    so a record that says its cores skips elsewhere (`trainer_references.require_cores`)."""
    from tests import trainer_references as refs

    got = refs.smoke_record(metrics_rows(smoke.out), smoke.results["gracias"].learners)
    if os.environ.get("GRACIAS_WRITE_REFERENCES") == "1":
        os.makedirs(os.path.dirname(refs.SMOKE_PATH), exist_ok=True)
        with open(refs.SMOKE_PATH, "w") as f:
            json.dump(
                dict(
                    cpu=refs.cpu_fingerprint(),
                    jax=jax.__version__,
                    devices=jax.device_count(),
                    cores=refs.usable_cores(),
                    argv=SMOKE,
                    run=got,
                ),
                f,
                indent=1,
            )
        pytest.fail(f"rewrote {refs.SMOKE_PATH}; unset GRACIAS_WRITE_REFERENCES")
    refs.require(refs.SMOKE_PATH)
    with open(refs.SMOKE_PATH) as f:
        expected = json.load(f)
    refs.require_cores(expected)
    assert expected["devices"] == jax.device_count(), "the reference holds for its device count only"
    got["metrics"] = {k: v for k, v in got["metrics"].items() if k in expected["run"]["metrics"]}
    assert refs.differences(expected["run"], got) == []


@pytest.mark.slow  # the module's `smoke` fixture: a killed and resumed Qbert sweep
def test_replay_estimate_matches_the_allocated_bytes(smoke):
    memory = smoke.killed["memory"]
    estimate = frame_replay.replay_bytes(2000, SMOKE_GAMES, num_env_modules=4, num_weights=4)
    assert sum(x.nbytes for x in jax.tree.leaves(memory)) == estimate["total"]
    assert memory.frames.nbytes == estimate["frames"] == memory.steps * SMOKE_GAMES * 84 * 84
    assert memory.frames.dtype == jnp.uint8


@pytest.mark.slow  # the module's `smoke` fixture: a killed and resumed Qbert sweep
def test_reset_steps_are_stored_but_never_sampled(smoke):
    memory = smoke.killed["memory"]
    n = int(frame_replay.available(memory))
    tau = int(memory.count) - 1 - np.arange(n)
    resets = ~np.asarray(frame_replay.is_transition(memory, jnp.asarray(tau)[:, None], jnp.arange(SMOKE_GAMES)[None]))
    assert resets.sum() >= 1, "the smoke run should contain at least one ALE reset step"
    t, e = jax.jit(lambda m, k: frame_replay.sample(m, k, (64, 64)))(memory, jax.random.PRNGKey(1))
    assert np.asarray(frame_replay.is_transition(memory, t, e)).all()


def test_sampler_is_uniform_over_real_transitions():
    """A ring where every other transition of game 0 is a reset step: those are never drawn."""
    steps, games = 24, 2
    frames = jnp.zeros((games, 84, 84, 4), jnp.uint8)
    ring = frame_replay.ring_init(steps, frames, num_env_modules=4, num_weights=None)
    zeros = jnp.zeros((games,))
    add = jax.jit(
        lambda ring, reset: frame_replay.ring_add(
            ring, frames, reset, jnp.zeros(games, jnp.int32), zeros, jnp.zeros((games, 4)), jnp.zeros(games, bool), None
        )
    )
    for t in range(40):  # wraps around the ring
        ring = add(ring, jnp.array([t % 2 == 1, False]))  # game 0's obs t+1 starts an episode when t is odd
    tau, env = jax.jit(lambda ring, key: frame_replay.sample(ring, key, (20_000,)))(ring, jax.random.PRNGKey(0))
    tau, env = np.asarray(tau), np.asarray(env)
    assert np.all((tau >= 40 - (steps - frame_replay.STACK)) & (tau < 40))  # only intact transitions
    assert not np.any((env == 0) & (tau % 2 == 1))  # no reset step
    counts = np.bincount(((tau - 20) * games + env)[~((env == 0) & (tau % 2 == 1))], minlength=40)
    real = counts[counts > 0]
    assert len(real) == 30 and real.min() > 0.75 * real.mean()  # 20 of game 1 + 10 of game 0, about uniform


def test_ring_rebuilds_exactly_the_stacks_ale_returned():
    """700 played steps (4 game overs) through a 500-step ring: every sampleable stack is ALE's own,
    across the wrap-around and the zero-padded first stacks after each reset."""
    env, params = envs.make("qbert", num_envs=GAMES, num_threads=1)
    steps, capacity = 700, 500

    @jax.jit
    def play(key):
        _, state = env.reset(key, params)
        first = state.frames

        def body(carry, key):
            state, ring = carry
            action = jax.random.randint(key, (GAMES,), 0, env.num_actions)
            _, state, r, term, _, info = env.step(key, state, action, params)
            ring = frame_replay.ring_add(
                ring, state.frames, info["is_reset_step"], action, r, info["module_rewards"], term, None
            )
            return (state, ring), (state.frames, info["is_reset_step"])

        ring = frame_replay.ring_init(capacity, first, env.num_modules, None)
        (_, ring), (frames, reset) = jax.lax.scan(body, (state, ring), jax.random.split(key, steps))
        return ring, jnp.concatenate([first[None], frames]), reset

    ring, obs, reset = play(jax.random.PRNGKey(0))  # obs[t] = observation t, t = 0..steps
    env.close()
    n = int(frame_replay.available(ring))
    assert n == capacity - frame_replay.STACK
    tau = jnp.asarray(steps - 1 - np.arange(n))[:, None].repeat(GAMES, 1)
    game = jnp.broadcast_to(jnp.arange(GAMES), tau.shape)
    assert int(reset[steps - n :].sum()) >= 2  # resets inside the window (and ALE zero-pads after them)
    o, o_next = jax.jit(frame_replay.stacks)(ring, tau, game)
    np.testing.assert_array_equal(o, obs[tau, game])
    np.testing.assert_array_equal(o_next, obs[tau + 1, game])


def test_frames_are_stored_once_whatever_the_number_of_modules():
    four = frame_replay.replay_bytes(50_000, 4, num_env_modules=4, num_weights=4)  # GRACIAS: 4 modules + arbitrator
    one = frame_replay.replay_bytes(50_000, 4, num_env_modules=4, num_weights=None)  # DDQN: one network
    slots = frame_replay.ring_steps(50_000, 4) * 4
    assert four["frames"] == one["frames"] == slots * 84 * 84  # one 84x84 frame per transition, shared
    assert four["total"] - one["total"] == slots * 4 * 4  # only the executed w (4 floats) differs
    assert four["total"] / slots < 84 * 84 + 64  # everything but the frame: under 64 bytes a transition


def test_slice_conv_equals_lax_conv():
    x = jax.random.randint(jax.random.PRNGKey(0), (3, 84, 84, 4), 0, 256).astype(jnp.uint8)
    fast, lax_conv = networks.NatureTorso(), networks.NatureTorso(lax_conv=True)
    params = jax.jit(fast.init)(jax.random.PRNGKey(1), x)
    assert jax.tree.structure(params) == jax.tree.structure(jax.eval_shape(lax_conv.init, jax.random.PRNGKey(1), x))
    y = jax.jit(fast.apply)(params, x)
    np.testing.assert_allclose(y, jax.jit(lax_conv.apply)(params, x), rtol=1e-4, atol=1e-5)
    assert y.shape == (3, 7 * 7 * 64)


def test_nature_qnet_lax_conv_gives_the_same_q_values():
    """`lax_conv` reaches the Q-network (make_trainer's option for the GPU check): same parameters, same Q."""
    x = jax.random.randint(jax.random.PRNGKey(2), (2, 84, 84, 4), 0, 256).astype(jnp.uint8)
    fast, lax_conv = networks.NatureQNet(5), networks.NatureQNet(5, lax_conv=True)
    params = jax.jit(fast.init)(jax.random.PRNGKey(3), x)
    q = jax.jit(fast.apply)(params, x)
    np.testing.assert_allclose(q, jax.jit(lax_conv.apply)(params, x), rtol=1e-4, atol=1e-5)
    assert q.shape == (2, 5)


def test_nature_network_sizes():
    key, frames = jax.random.PRNGKey(0), jnp.zeros((2, 84, 84, 4), jnp.uint8)
    params = jax.eval_shape(networks.NatureQNet(5).init, key, frames[0])
    assert sum(x.size for x in jax.tree.leaves(params)) == 1_686_693  # Mnih et al. 2015 with 5 actions
    critic = jax.eval_shape(networks.CNNCritic().init, key, frames[0], jnp.zeros(4))
    assert critic["params"]["Dense_0"]["kernel"].shape == (3136 + 4, 512)  # w joins after the torso
    actor = networks.CNNActor(4)
    assert jax.eval_shape(actor.apply, jax.eval_shape(actor.init, key, frames), frames).shape == (2, 4)


def test_cnn_actor_sows_its_pre_tanh_outputs_for_the_penalty():
    key = jax.random.PRNGKey(0)
    frames = jax.random.randint(key, (2, 84, 84, 4), 0, 256).astype(jnp.uint8)
    actor = networks.CNNActor(4)
    w, sown = jax.jit(lambda p: actor.apply(p, frames, mutable=["intermediates"]))(jax.jit(actor.init)(key, frames))
    z = sown["intermediates"]["preactivation"][0]
    np.testing.assert_allclose(w, (np.tanh(z) + 1) / 2, rtol=1e-6)
    env, _ = envs.make("qbert", num_envs=GAMES, num_threads=1)
    agent = ale.make_cnn_agent(gj.make_config(actor_preactivation_l2=0.01), env)
    env.close()
    assert agent.arbitrator.learner.preactivation_l2 == 0.01


@pytest.mark.parametrize("agent, num_nets, arbitrator", [("gmq", 4, "NoneType"), ("arbiq", 4, "QState")])
def test_gmq_and_arbiq_trace_with_the_right_shapes(agent, num_nets, arbitrator):
    """(GRACIAS and DDQN are compiled and run by the smoke and fused tests.)"""
    env, params = envs.make("qbert", num_envs=GAMES, num_threads=1)
    test_env, _ = envs.make("qbert", num_envs=2, num_threads=1)
    config = gj.make_config(
        agent=agent,
        num_epochs=3,
        train_steps_per_epoch=8,
        test_episodes=2,
        buffer_size=32,
        batch_size=4,
        learning_starts=4,
    )
    train = gj.make_trainer(config, env, test_env=test_env, max_test_steps=5, verbose=False).train
    learners, metrics = jax.eval_shape(train, jax.random.PRNGKey(0), params)
    env.close()
    test_env.close()
    assert jax.tree.leaves(learners.modules.params)[0].shape[0] == num_nets
    assert type(learners.arbitrator).__name__ == arbitrator
    assert metrics["test_return"].shape == (3,)
    assert metrics["module_loss"].shape == metrics["weights"].shape == (3, num_nets)


def test_fused_train_runs_in_one_jit():
    """make_trainer(...).train: init, 2 epochs of acting, ALE, replay, DDQN updates and test games, one call;
    the run is the reference "qbert/ddqn" of this CPU's file under tests/data/references/, bit for bit."""
    from tests import trainer_references as refs

    spec = refs.QBERT_RUNS["ddqn"]  # 2 games, 2 epochs of 60 env steps, learning from step 90, batch 4
    env, params = envs.make("qbert", num_envs=spec["num_envs"], num_threads=1)
    test_env, _ = envs.make("qbert", num_envs=spec["test_games"], num_threads=1)
    config = gj.make_config(**spec["config"])
    trainer = gj.make_trainer(config, env, test_env=test_env, max_test_steps=spec["max_test_steps"], verbose=False)
    train = jax.jit(trainer.train)
    learners, metrics = train(jax.random.PRNGKey(0), params)
    env.close()
    test_env.close()
    np.testing.assert_array_equal(metrics["env_steps"], [60, 120])
    np.testing.assert_array_equal(metrics["updates"], [0, 15])  # (120 - 90) env steps / 2 games
    assert int(learners.modules.updates) == 15
    assert np.isfinite(np.asarray(metrics["module_loss"])).all()
    np.testing.assert_array_equal(metrics["test_length"], [20, 20])  # bounded by max_test_steps
    refs.require()
    refs.require_cores(refs.load())
    assert refs.differences(refs.load()["runs"]["qbert/ddqn"], refs.record(learners, metrics)) == []


def test_cli_refuses_bad_flags_before_compiling(capsys):
    from experiments import qbert as alias, sweep

    for argv, message in (
        (["--epoch-steps", "1001", "--num-envs", "4"], "multiple of --num-envs"),
        (["--steps", "500", "--epoch-steps", "1000"], "less than one epoch"),
        (["--steps", "5000", "--episodes", "10"], "give one"),
        (["--sticky-actions", "2"], "--sticky-actions"),
        (["--agents", "gracias,solo"], "--agents"),
    ):
        with pytest.raises(SystemExit) as exit_info:
            alias.main(argv + ["--out", "/nonexistent/never-written"])
        assert exit_info.value.code == 2
        assert message in capsys.readouterr().err.strip().splitlines()[-1]
    with pytest.raises(SystemExit) as exit_info:  # a Qbert flag on a vector domain
        sweep.main(["--env", "racetrack", "--num-envs", "4"])
    assert exit_info.value.code == 2
    assert "unrecognized arguments: --num-envs 4" in capsys.readouterr().err
