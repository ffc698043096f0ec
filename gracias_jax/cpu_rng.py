"""Threefry's unrolled lowering on the CPU: the same random bits from fewer, larger XLA kernels.

JAX lowers its `threefry2x32` primitive unrolled on GPU/TPU but as a rolled loop on the CPU
(`use_rolled_loops=True` in jax/_src/random/threefry2x32.py: a `while` of 5 iterations, each a
few small kernels). A GRACIAS training step makes about 8 random calls per run; on this project's
2-core CPU their loops were 164 of the step's 438 XLA ops (`benchmarks/train_profile.py`,
docs/benchmarks.md). Registering the unrolled lowering for the CPU too changes only the code XLA
runs: the bits are the same (tests/test_trainer.py checks the Threefry-2x32 known-answer vector).

`import gracias_jax` calls `unroll_threefry_on_cpu()`; it uses JAX internals (checked for jax 0.10),
so a JAX without them gets a clear error instead of silently slower code.
"""

from __future__ import annotations

import jax


def unroll_threefry_on_cpu() -> None:
    """Lower `threefry2x32` on the CPU the way JAX lowers it on accelerators (one out-of-line function)."""
    try:
        from jax._src.interpreters import mlir
        from jax._src.random import threefry2x32
        primitive, rule = threefry2x32.threefry2x32_p, threefry2x32._threefry2x32_lowering_rule
    except (ImportError, AttributeError) as e:
        raise RuntimeError(
            f"gracias_jax.cpu_rng: jax {jax.__version__} moved the Threefry lowering this module replaces on "
            f"the CPU ({e}); update gracias_jax/cpu_rng.py for this JAX, or use the jax version of pyproject.toml."
        ) from e
    mlir.register_lowering(primitive, rule, platform="cpu", inline=False)
