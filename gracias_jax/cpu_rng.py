"""Threefry's unrolled lowering on the CPU: the same random bits from fewer, larger XLA kernels.

JAX lowers its `threefry2x32` primitive unrolled on GPU/TPU but as a rolled loop on the CPU
(`use_rolled_loops=True` in jax/_src/random/threefry2x32.py: a `while` of 5 iterations, each a
few small kernels). A GRACIAS training step makes about 8 random calls per run; on this project's
2-core CPU their loops were 164 of the step's 438 XLA ops (`benchmarks/train_profile.py`,
docs/benchmarks.md). Registering the unrolled lowering for the CPU too changes only the code XLA
runs: the bits are the same (tests/test_trainer.py checks the Threefry-2x32 known-answer vector).

Importing `gracias_jax` changes nothing in JAX. Building a trainer (`gracias_jax.make_trainer`)
calls `unroll_threefry_on_cpu()`, which registers the lowering once for
the process (JAX has no way to scope a lowering rule); programs lowered before that keep theirs.
To leave JAX's own lowering alone, set `GRACIAS_JAX_UNROLL_THREEFRY=0` before building a trainer.
The rule uses JAX internals (checked for jax 0.10): a JAX without them keeps its own lowering and
warns once; the numbers are the same, only the CPU step is slower.
"""

from __future__ import annotations

import os
import warnings

import jax

ENV_VAR = "GRACIAS_JAX_UNROLL_THREEFRY"  # "0": keep JAX's own (rolled) CPU lowering
_done: bool | None = None  # None: not tried yet; True: registered; False: left off or fell back


def unroll_threefry_on_cpu() -> bool:
    """Lower `threefry2x32` on the CPU the way JAX lowers it on accelerators (one out-of-line
    function), once per process; returns whether the unrolled lowering is in place.

    Idempotent. Left off when `GRACIAS_JAX_UNROLL_THREEFRY=0`; a JAX without the internals this
    uses keeps its own lowering, with one warning.
    """
    global _done
    if _done is not None:
        return _done
    if os.environ.get(ENV_VAR, "1").strip() == "0":
        _done = False
        return _done
    try:
        from jax._src.interpreters import mlir
        from jax._src.random import threefry2x32

        primitive, rule = threefry2x32.threefry2x32_p, threefry2x32._threefry2x32_lowering_rule
        register = mlir.register_lowering
    except (ImportError, AttributeError) as e:
        warnings.warn(
            f"gracias_jax.cpu_rng: jax {jax.__version__} moved the Threefry lowering this module replaces on the "
            f"CPU ({e}); using JAX's own (same numbers, slower CPU steps). Update gracias_jax/cpu_rng.py for this "
            f"JAX, or set {ENV_VAR}=0 to silence this.",
            RuntimeWarning,
            stacklevel=2,
        )
        _done = False
        return _done
    register(primitive, rule, platform="cpu", inline=False)
    _done = True
    return _done
