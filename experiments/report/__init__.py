"""The run folder's report (split into its ideas in the next commit)."""

from experiments.report.table import *  # noqa: F401,F403
from experiments.report.table import _cell, _episodes, _mean, _protocol, _seconds  # noqa: F401
