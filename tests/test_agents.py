"""The agent table: every entry makes a config with its arbitrator, and it loads before JAX does."""

from __future__ import annotations

import os
import subprocess
import sys

import gracias_jax as gj
from experiments import presets as P
from gracias_jax.agent import arbitrator_name
from gracias_jax.agents import AGENTS, LIBRARY_AGENTS

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_every_agent_makes_a_config_that_trains_with_its_arbitrator():
    for name, spec in AGENTS.items():
        config = gj.make_config(**P.agent_config(name, {"arbitrator": "sac"}))
        assert config.agent == spec.trains_as and config.agent in LIBRARY_AGENTS
        assert arbitrator_name(config) == (spec.arbitrator or "sac"), name  # GRACIAS's own: the --set one


def test_the_table_and_the_presets_load_without_jax():
    probe = "import sys, gracias_jax.agents, experiments.presets; print('jax' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip() == "False"
