"""Every measured number of README.md, docs/results.md and docs/deviations.md is what its generator writes
from the committed run folders, and no digit is typed by hand in their prose (experiments/published)."""

from __future__ import annotations

import pytest

from experiments import published
from experiments.published import core
from experiments.published.lint import bare_numbers


def test_the_published_docs_are_what_their_generators_write():
    problems = published.check()
    assert not problems, "python -m experiments.published rewrites them:\n" + "\n".join(problems[:30])


def test_a_marker_is_regenerated_and_a_typed_number_is_caught():
    text = 'ends at <!-- gen: final("dst-convex-1000x3", "gracias", how="mean") -->0.0<!-- /gen --> after 12 epochs'
    rendered = core.render(text)
    assert "-->5.3<!--" in rendered  # the committed folder's final return
    ((line, snippet),) = bare_numbers(rendered)  # the typed 12 alone, shown in its context
    assert line == 1 and snippet.endswith("<!-- /gen --> after 12 epochs")
    assert not bare_numbers("issue 36, settings 2-5, Table 2, paper 5.4, 2026-12-22, TD3, `lr=3e-4`, [0,1]^N")


def test_a_marker_naming_no_generator_is_refused():
    with pytest.raises(ValueError, match="no generator 'nope'"):
        core.call("nope(1)")
    with pytest.raises(ValueError, match="literals"):
        core.call("final(open('x'))")
