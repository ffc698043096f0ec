"""Every number the docs state about a committed run, written by code from that run's folder.

    python -m experiments.published            # rewrite every generated part of the published docs
    python -m experiments.published --check    # exit 1, naming each difference and each hand-typed number

A doc holds its measured numbers between markers that name the code producing them, so a reader of the
rendered page sees the number and a reader of the source sees where it comes from:

    <!-- gen: final_table("sensitivity-racetrack") -->
    | agent | setting 1 | ... |
    <!-- /gen -->

Inline works the same way: `GRACIAS ends at <!-- gen: final_mean("dst-convex-1000x3", "gracias") -->5.3<!-- /gen -->`.
The call is one generator of `GENERATORS` (registered with `@generator` in this package's section modules)
with literal arguments only. `--check` regenerates every marker and fails on any difference, and fails on any
digit in the prose outside markers, code and the few references that are not measurements (`lint.py`): so
a number cannot be typed by hand and then drift from its folder. tests/test_published.py runs the check.
"""

from experiments.published.core import DOCS, GENERATORS, check, generator, render  # noqa: F401
