"""Hand-typed numbers: any digit in a doc's prose outside a generated marker, code, a link target, or one of
the few references below that name something rather than measure it.

A measured number (a return, a standard error, a share, an epoch, a wall time, a rate, a count, a budget)
goes through a generator (experiments/published/sections); a constant of the code (a learning rate, a field's
value) is written as code, `module_lr=3e-4`, where it names the field it is.
"""

from __future__ import annotations

import re

from experiments.published.core import MARKER

# Spans removed before looking for digits: the generated markers, code, comments and link targets.
_STRIP = (  # code first: a span blanked before it must not turn into indentation
    re.compile(r"^```.*?^```", re.DOTALL | re.MULTILINE),  # fenced code
    re.compile(r"(?:^(?: {4}|\t).*\n?)+", re.MULTILINE),  # indented code (commands)
    MARKER,
    re.compile(r"`[^`\n]*`"),  # inline code
    re.compile(r"<!--.*?-->", re.DOTALL),  # comments
    re.compile(r"\]\([^)\s]*\)"),  # link and image targets
    re.compile(r"https?://\S+"),
)
# References that contain digits but state no measurement (each a name of something).
NAMES = re.compile(
    "|".join(
        (
            r"\b(?:[Ii]ssues?|[Ii]tems?|[Tt]ables?|[Ff]igures?|[Ss]ections?|[Pp]aper|[Aa]ppendix|[Ss]tops?)"
            r" \d+(?:\.\d+)?(?:(?:, | and | or |-)\d+(?:\.\d+)?)*",  # issue 36, Table 2, paper 5.4, figures 4 and 5
            r"\b[Ss]ettings? \d+(?:(?:, | and | or | to |-)\d+)*",  # setting 1, settings 2-5, settings 1 and 5
            r"\b\d{4}-\d{2}-\d{2}\b",  # a date
            r"\b(?:AAMAS|et al\.,?|Ng|Schaul) (?:19|20)\d\d\b",  # a citation's year
            r"\b[A-Za-z_]+[A-Za-z_]*\d[\w.]*",  # a name with digits: TD3, phi_1, v0, H100, avx2
            r"\[0, ?1\](?:\^N)?",  # the arbitrator's range [0,1]^N
            r"\b[01]-based\b",
            r"^\s*\d+\. ",  # an ordered list's numbering
        )
    ),
    re.MULTILINE,
)


def bare_numbers(text: str) -> list[tuple[int, str]]:
    """(line, context) for every digit left in `text` once the spans above and the NAMES are removed."""

    def blank(m: re.Match) -> str:  # keep the line count, drop the content (not as spaces: see _STRIP)
        return re.sub(r"[^\n]", "~", m.group(0))

    original = text.split("\n")
    for pattern in _STRIP:
        text = pattern.sub(blank, text)
    text = NAMES.sub(blank, text)
    found = []
    for i, line in enumerate(text.split("\n"), start=1):
        m = re.search(r"\d", line)
        if m:
            found.append((i, original[i - 1][max(0, m.start() - 30) : m.start() + 30].strip()))  # same columns
    return found
