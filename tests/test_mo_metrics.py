"""The MO domains at the discount they train with (issue 36 item 3): their PROTOCOL's discount and exploration
rule, the test games' discounted vector returns, the discounted fronts and optimum, and hypervolume, expected
utility and maximum utility loss (experiments/mo_metrics.py) on fronts worked by hand."""

from __future__ import annotations

import pytest

import envs
from envs.protocol import Protocol
from experiments.sweep import parse
from experiments.sweep.plan import make_plan


# --------------------------------------------------------------------------------------------- the protocol

def _plan(argv):
    return make_plan(parse.parse_args(argv + ["--seeds", "1", "--out", "/nonexistent/never-written"]))


def test_mo_domains_train_at_0_99_and_explore_over_a_tenth_of_the_run():
    for name in ("deep_sea_treasure", "mo:deep-sea-treasure-v0"):
        p = envs.protocol(name)
        assert p.config == {"module_gamma": 0.99, "arbitrator_gamma": 0.99} and p.exploration_fraction == 0.1
    plan = _plan(["--env", "deep_sea_treasure", "--preset", "comparable", "--episodes", "1000"])
    for c in plan.configs.values():  # 100 epochs of 1,000 env steps: epsilon falls over 10,000
        assert (c.module_gamma, c.arbitrator_gamma, c.epsilon_decay_steps) == (0.99, 0.99, 10_000)
    plan = _plan(["--env", "deep_sea_treasure", "--preset", "front", "--episodes", "30", "--set",
                  "epsilon_decay_steps=77", "--set", "module_gamma=0.5"])
    assert {(c.module_gamma, c.arbitrator_gamma, c.epsilon_decay_steps) for c in plan.configs.values()} \
        == {(0.5, 0.99, 77)}  # --set wins
    plan = _plan(["--env", "racetrack", "--preset", "comparable", "--episodes", "20"])
    assert {(c.module_gamma, c.epsilon_decay_steps) for c in plan.configs.values()} == {(0.9, 10_000)}  # unchanged
    assert Protocol(exploration_fraction=0.1).epsilon_decay_steps(20_000) == 2_000
    assert Protocol().epsilon_decay_steps(20_000) is None
    with pytest.raises(ValueError, match="exploration_fraction must be None or a number in"):
        Protocol(exploration_fraction=0.0)
