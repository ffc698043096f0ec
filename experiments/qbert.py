"""`python -m experiments.qbert ARGS`: the same as `python -m experiments.sweep --env qbert ARGS` (docs/qbert.md).

python -m experiments.qbert --preset comparable --seeds 1        # the paper's run: 30M steps, setting 1
python -m experiments.qbert --steps 400000 --agents gracias,ddqn --buffer-size 100000
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from experiments import sweep


def main(argv: Sequence[str] | None = None) -> int:
    return sweep.main(["--env", "qbert", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
