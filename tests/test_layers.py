"""Layers in one direction: importing `gracias_jax` or `envs` changes nothing in JAX and loads no
trainer, building a trainer switches the CPU Threefry lowering on (or leaves it off on request),
a JAX without the internals falls back with one warning, and no module of `gracias_jax` imports `envs`."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
import warnings

import pytest

from gracias_jax import cpu_rng

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# Prints whether the CPU lowering of threefry2x32 is JAX's rolled loop, before and after a trainer is built.
PROBE = """
import sys, jax, jax.numpy as jnp
import gracias_jax, envs
from gracias_jax import fields
def rolled(n):  # a fresh function and shape each time: no cached lowering
    key = jnp.zeros(2, jnp.uint32)
    lowered = jax.jit(lambda c: jax.extend.random.threefry_2x32(key, c)).lower(jnp.zeros(n, jnp.uint32))
    return "while" in lowered.as_text()
import jax.extend
loaded = sorted(m for m in ("gracias_jax.loop", "gracias_jax.families.vector", "gracias_jax.agent") if m in sys.modules)
print("imports", rolled(2), loaded)
from tests.chain_env import Chain
gracias_jax.make_trainer(gracias_jax.make_config(num_epochs=1, train_steps_per_epoch=8, learning_starts=4,
                         batch_size=4, buffer_size=16, test_episodes=1), Chain())
print("trainer", rolled(4))
"""


def _probe(**env: str) -> list[str]:
    done = subprocess.run(
        [sys.executable, "-c", PROBE],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "JAX_PLATFORMS": "cpu", **env},
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout.splitlines()


def test_imports_register_no_lowering_and_a_trainer_does_unless_told_not_to():
    assert _probe() == ["imports True []", "trainer False"]
    assert _probe(**{cpu_rng.ENV_VAR: "0"}) == ["imports True []", "trainer True"]


def test_a_jax_without_the_internals_keeps_its_lowering_and_warns_once(monkeypatch):
    from jax._src.random import threefry2x32

    monkeypatch.setattr(cpu_rng, "_done", None)  # as if no trainer had been built in this process
    monkeypatch.delattr(threefry2x32, "_threefry2x32_lowering_rule")
    with pytest.warns(RuntimeWarning, match="using JAX's own"):
        assert cpu_rng.unroll_threefry_on_cpu() is False
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a second trainer: no second warning
        assert cpu_rng.unroll_threefry_on_cpu() is False


def test_the_env_var_leaves_the_lowering_alone(monkeypatch):
    from jax._src.interpreters import mlir

    monkeypatch.setattr(cpu_rng, "_done", None)
    monkeypatch.setenv(cpu_rng.ENV_VAR, "0")
    monkeypatch.setattr(mlir, "register_lowering", lambda *a, **k: pytest.fail("registered a lowering"))
    assert cpu_rng.unroll_threefry_on_cpu() is False


def test_no_module_of_gracias_jax_imports_envs():
    package = os.path.join(ROOT, "gracias_jax")
    offenders = []
    for folder, _, files in os.walk(package):
        for name in (f for f in files if f.endswith(".py")):
            path = os.path.join(folder, name)
            with open(path) as f:
                tree = ast.parse(f.read(), path)
            for node in ast.walk(tree):
                names = (
                    [a.name for a in node.names]
                    if isinstance(node, ast.Import)
                    else [node.module or ""]
                    if isinstance(node, ast.ImportFrom) and not node.level
                    else []
                )
                offenders += [
                    f"{os.path.relpath(path, ROOT)}:{node.lineno} imports {n}"
                    for n in names
                    if n == "envs" or n.startswith("envs.")
                ]
    assert offenders == []
