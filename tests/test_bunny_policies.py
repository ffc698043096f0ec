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
    """The property the defaults were chosen for (docs/deviations.md table, 2048 episodes): flee is caught less
    than food-greedy, food-or-flee wins and earns far more than either. 128 episodes, one compile."""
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


def test_out_writes_the_rows_with_the_settings_they_were_measured_at(tmp_path, monkeypatch):
    """--out: the record docs/deviations.md's table is generated from (the rows as measured, here stubbed, with
    the domain's defaults and the command)."""
    import json

    from experiments.diagnostics import bunny_policies

    rows = [dict(policy="flee", won=0.0, caught=0.25, truncated=0.75, food=3.0, episode_return=-9.0, length=8.0)]
    monkeypatch.setattr(bunny_policies, "measure_policies", lambda episodes, seed: rows)
    path = tmp_path / "sub" / "policies.json"
    assert main(["--episodes", "8", "--seed", "2", "--out", str(path)]) == 0
    record = json.loads(path.read_text())
    assert record["rows"] == rows and record["episodes"] == 8 and record["seed"] == 2
    assert record["params"]["num_food"] == PARAMS.num_food and record["command"].endswith(f"--out {path}")


def test_the_tradeoff_words_name_the_policy_of_highest_return(monkeypatch):
    """docs' 'the policy that both eats and flees has the highest mean return' is computed, and says otherwise."""
    from experiments.published.sections import bunny_policies as section

    def rows(best: str) -> dict:
        return {"rows": [dict(policy=p, episode_return=10.0 if p == best else 1.0) for p in section.NAMES]}

    monkeypatch.setattr(section, "_record", lambda: rows("food_or_flee"))
    assert section.bunny_policies_tradeoff().startswith("the policy that both eats and flees has the highest")
    monkeypatch.setattr(section, "_record", lambda: rows("flee"))
    assert section.bunny_policies_tradeoff().endswith("10, not the policy that both eats and flees")
