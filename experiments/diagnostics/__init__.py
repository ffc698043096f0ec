"""One-off measurements behind the docs, not part of the experiment pipeline.

python -m experiments.diagnostics.bunny_policies  # the heuristic policies' table (docs/deviations.md, Bunny World)
python -m experiments.diagnostics.solo_modules    # does each Bunny World module learn its sub-task alone?
python -m experiments.diagnostics.qbert_weights   # how fast the DDPG arbitrator's w saturates on Qbert
python -m experiments.diagnostics.overhead        # what the progress display's host callback costs
"""
