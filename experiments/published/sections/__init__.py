"""The generators, one module per part of the docs; importing this package registers them all.

`common` holds what every section uses (a run's final-return table, its budget and time, the claims table);
each other module holds the numbers of one part of docs/results.md, the README or docs/deviations.md.
"""

import importlib
import pkgutil

for _info in pkgutil.iter_modules(__path__):
    importlib.import_module(f"{__name__}.{_info.name}")
