"""Bunny World's heuristic policies (experiments.diagnostics.bunny_policies): the episode scan
counts what stepping counts, and the defaults reward eating while fleeing."""

from __future__ import annotations

import jax
import numpy as np
import pytest

import envs
from experiments.diagnostics.bunny_policies import episode_stats, heuristic_policies, main

ENV, PARAMS = envs.make("bunny_world")
step_env = jax.jit(ENV.step_env)


def test_episode_stats_match_a_python_loop_of_steps():
    """`episode_stats` (the scan of the heuristics' table and experiments.diagnostics.solo_modules) counts the same
    length, food, capture and win as stepping the same keys one by one."""
    params = PARAMS.replace(max_steps_in_episode=300)
    policy = jax.jit(heuristic_policies(params)["closest_food"])
    key = jax.random.PRNGKey(3)
    stats = jax.jit(lambda k: episode_stats(ENV, params, policy, k, 3))(key)
    for i, episode_key in enumerate(jax.random.split(key, 3)):
        k_reset, k_run = jax.random.split(episode_key)
        _, state = ENV.reset_env(k_reset, params)
        length, info = 0, {"caught": False, "won": False}
        for k in jax.random.split(k_run, params.max_steps_in_episode):
            k_policy, k_step = jax.random.split(k)
            _, state, _, done, info = step_env(k_step, state, policy(k_policy, state), params)
            length += 1
            if done:
                break
        assert int(stats["length"][i]) == length
        assert int(stats["food"][i]) == int(state.food_eaten.sum())
        assert bool(stats["caught"][i]) == bool(info["caught"]) and bool(stats["won"][i]) == bool(info["won"])
    assert int(stats["food"].sum()) > 0  # the food count is exercised


def test_default_domain_rewards_eating_while_fleeing():
    """The property the defaults were chosen for (docs/deviations.md table, 2048 episodes): flee survives, food-greedy
    is caught, food-or-flee wins and earns far more than either. 128 episodes, one compile."""
    policies = heuristic_policies(PARAMS)
    run = jax.jit(lambda key: {name: episode_stats(ENV, PARAMS, p, key, 128) for name, p in policies.items()})
    stats = jax.device_get(run(jax.random.PRNGKey(11)))
    share = lambda name, k: float(stats[name][k].mean())  # noqa: E731
    ret = {name: float(s["episode_return"].mean()) for name, s in stats.items()}
    assert share("flee", "caught") < 0.45 and share("closest_food", "caught") > 0.6
    assert share("food_or_flee", "caught") < 0.2 and share("food_or_flee", "won") > 0.3
    assert ret["food_or_flee"] > 2 * ret["closest_food"] > 0 > ret["random"] > ret["flee"]
    # The return is the global reward: -1 per step, +10 per food, -20 on capture.
    s = stats["closest_food"]
    np.testing.assert_allclose(s["episode_return"], -s["length"] + 10.0 * s["food"] - 20.0 * s["caught"])


def test_the_command_renders_a_reset_state_and_refuses_no_episodes(tmp_path, capsys):
    path = str(tmp_path / "reset.png")
    assert main(["--render", path]) == 0
    with open(path, "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(SystemExit) as exit_info:
        main(["--episodes", "0"])
    assert exit_info.value.code == 2
    assert "--episodes must be at least 1, got 0" in capsys.readouterr().err
