"""The run folder's report, one module per idea: the tidy metrics table (metrics.csv: `table`), the claims rule
(the paper's claims as a run tests them: `claims`) and the reproduction report (summary.md: `summary`).

Every public name is here too, so `from experiments import report; report.X` reads as before the split. The
verdict words and the rule's comparisons are experiments/verdicts.py's, named here for the claims' callers.
"""

from experiments.report.claims import (
    CLAIMS_HEADING,
    GRACIAS_VARIANTS,
    MODULAR_RIVALS,
    RULE_WORDS,
    Claim,
    claims,
    claims_markdown,
    claims_section,
    equivalence_bound,
    in_ses,
    tally,
    verdict,
)
from experiments.report.summary import (
    budget_markdown,
    discounted_optimum_markdown,
    final_table_markdown,
    optimum_markdown,
    plus_minus,
    write_summary,
)
from experiments.report.table import (
    FINAL_WINDOW,
    INT_COLUMNS,
    OPTIONAL_COLUMNS,
    Table,
    agents_of,
    concat,
    curves,
    final_returns,
    final_window_words,
    mean_returns,
    metrics_table,
    read_csv,
    saturation_columns,
    settings_of,
    table_from_rows,
    vector_columns,
    write_csv,
)
from experiments.verdicts import (
    CONFIRMED,
    NOISE_SE,
    NOT_CONFIRMED,
    UNCLEAR,
    above,
    as_good_as,
    difference,
    equivalence_margin,
    side,
)

__all__ = [
    # the table (table.py)
    "Table",
    "FINAL_WINDOW",
    "INT_COLUMNS",
    "OPTIONAL_COLUMNS",
    "metrics_table",
    "saturation_columns",
    "vector_columns",
    "concat",
    "write_csv",
    "read_csv",
    "table_from_rows",
    "agents_of",
    "settings_of",
    "curves",
    "final_returns",
    "final_window_words",
    "mean_returns",
    # the claims rule (claims.py; the verdicts from experiments/verdicts.py)
    "RULE_WORDS",
    "Claim",
    "MODULAR_RIVALS",
    "GRACIAS_VARIANTS",
    "claims",
    "claims_markdown",
    "claims_section",
    "CLAIMS_HEADING",
    "tally",
    "in_ses",
    "equivalence_bound",
    "verdict",
    "CONFIRMED",
    "NOT_CONFIRMED",
    "UNCLEAR",
    "NOISE_SE",
    "above",
    "as_good_as",
    "difference",
    "equivalence_margin",
    "side",
    # the summary (summary.md: summary.py)
    "write_summary",
    "final_table_markdown",
    "plus_minus",
    "budget_markdown",
    "optimum_markdown",
    "discounted_optimum_markdown",
]
