"""A grid's runs (reward settings x seeds): how they are laid out and driven.

* `layout`: one run axis (setting-major), keys per seed, padding and sharding over devices; `make_grid`, the
  whole grid as one compiled call;
* `chunked`: what `python -m experiments.sweep` runs each agent's grid with: compiled chunks of epochs,
  checkpoints after each, the NaN/Inf guard, the memory check before anything is allocated;
* `one_by_one`: the runs of games that live outside JAX (ALE's, the host's) one after another through
  `chunked`, each resumed run on new games (or its saved ones).
"""
