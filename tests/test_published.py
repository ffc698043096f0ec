"""Every measured number of the published docs (experiments.published.core.DOCS) is what its generator writes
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


def test_event_counts_per_span_are_per_thousand_training_steps_seed_by_seed():
    """Two seeds, four epochs of 100 env steps: cubes 1, 2, 3, 4 (seed 0) and 10 each (seed 1); spans to 200 and
    200-400 per 1,000 steps; a span past a run's end or ending inside an epoch is refused."""
    import numpy as np

    from experiments import report
    from experiments.published.sections.qbert_long import span_events

    rows = [
        dict(agent="gracias", setting=1, seed=r, epoch=e, env_steps=100 * e, events_cubes=e if r == 0 else 10)
        for r in range(2)
        for e in range(1, 5)
    ]
    t = report.table_from_rows(rows)
    np.testing.assert_allclose(span_events(t, "gracias", "events_cubes", 0, 200), [15.0, 100.0])
    np.testing.assert_allclose(span_events(t, "gracias", "events_cubes", 200, 400), [35.0, 100.0])
    with pytest.raises(ValueError, match="does not reach 500"):
        span_events(t, "gracias", "events_cubes", 400, 500)
    with pytest.raises(ValueError, match="inside an epoch"):
        span_events(t, "gracias", "events_cubes", 0, 250)


def test_the_most_an_objective_reaches_is_the_largest_in_size_of_any_seed_and_keeps_its_sign():
    """On the committed resource-gathering folders: death (objective_0) is reached most by a per-preference Arbi-Q
    seed, at a negative return, gold by a conditioned one; no policy brings gems home."""
    from experiments.published.sections.conditioned import pc_objective_reached

    found = pc_objective_reached(["pc-resource-gathering-4200x3", "front-resource-gathering-g099-200x3"], [0, 1, 2])
    assert found == "`objective_0`: -0.925 (Arbi-Q); `objective_1`: 0.746 (Arbi-Q-PC); `objective_2`: 0 (every policy)"


def test_the_gap_the_arbitrator_closes_says_below_only_where_the_rule_does(monkeypatch):
    """pc_gap on hand-made per-seed EUMs (true front 10, w = omega about 5): a mean of 7 closes 40% of the gap;
    a mean of 1 with a tight spread is below w = omega by the rule; a mean of 2 with a wide one is lower
    within noise, and the text must not say 'below'."""
    from experiments.published.sections import conditioned

    def front(mine: list[float]) -> dict:
        seeds = {"gracias_pc": mine, "gracias_pc:w=omega": [5.0, 5.1, 4.9]}
        discounted = {a: [{"eum": v} for v in vs] for a, vs in seeds.items()}
        return {"numbers": {"discounted": discounted, "true": {"discounted": {"eum": 10.0}}}}

    def gap(mine: list[float]) -> str:
        monkeypatch.setattr(conditioned, "_front", lambda folder: front(mine))
        monkeypatch.setattr(conditioned, "_front_name", lambda folder: "the true front")
        return conditioned.pc_gap("any", "gracias_pc")

    assert gap([7.0, 7.0, 7.0]).startswith("closes 40% of the gap")
    assert "it falls below w = omega" in gap([1.0, 1.1, 0.9])
    wide = gap([-10.0, 14.0, 2.0])
    assert "its mean is lower than w = omega's, within noise" in wide and "below" not in wide


def test_only_a_front_the_domain_calls_optimal_is_called_true():
    """Deep Sea Treasure's front is every treasure at its shortest path (the optimum); MO-Gymnasium's minecart and
    resource-gathering fronts are references a policy may beat (Envelope beats minecart's), so the docs must not
    call them true."""
    from experiments.front import front_name

    assert front_name("deep_sea_treasure") == "the true front"
    assert front_name("mo:deep-sea-treasure-v0") == "the true front"
    assert front_name("mo:minecart-v0") == front_name("mo:resource-gathering-v0") == "the reference front"


def test_a_count_of_verdict_cells_is_the_table_s_cells_counted():
    """arb_qbert_diff_count says what arb_qbert_diff_table's cells say, counted (on committed folders)."""
    from experiments.published.sections import arb_qbert

    rows = [["a", "arb-racetrack-td3sac-500x3", "gracias_sac", "arb-racetrack-500x3", "gracias"]]
    table = arb_qbert.arb_qbert_diff_table(rows, [1, 5], ["final"])
    cells = [c.split(": ")[-1].strip() for c in table.splitlines()[-1].split("|")[2:-1]]
    words = arb_qbert.arb_qbert_diff_count(rows, [1, 5], ["final"])
    assert f"of the {len(cells)} cells" in words and len(cells) == 2
    assert all(f"{w} in {cells.count(w)}" in words for w in set(cells))


def test_a_single_seed_is_printed_without_a_spread():
    """One seed has no sd: 'x (one seed)', never 'x ± 0.0' (a resource-gathering Envelope row had one)."""
    import numpy as np

    from experiments.published.sections.common import stat

    assert stat(np.array([3.0])) == "3.0 (one seed)" and stat(np.array([3.0]), "se") == "no SE (one seed)"
    assert stat(np.array([1.0, 3.0])) == "2.0 ± 1.4"


def test_a_pair_or_an_agent_with_one_seed_is_untested_not_within_noise(monkeypatch):
    """One seed has no SE: the rule tests nothing there, so it is neither 'within noise' nor 'does not learn'."""
    import numpy as np

    from experiments.published.sections import arb_qbert

    runs = {"gracias": [300.0, 320.0, 310.0], "ddqn": [100.0, 110.0, 105.0], "gmq": [200.0]}
    monkeypatch.setattr(arb_qbert, "values", lambda folder, agent, setting=None, measure="final": np.array(runs[agent]))
    rows = [["f", a] for a in runs]
    assert arb_qbert.arb_qbert_pairs(rows).startswith("GRACIAS above DDQN (+205.0, +")
    assert arb_qbert.arb_qbert_pairs(rows).endswith("; 2 pairs untested (one seed)")
    assert arb_qbert.arb_qbert_pairs([["f", "gmq"], ["f", "gmq"]]) == "no pair tested: one seed, no SE (1 pair)"

    monkeypatch.setattr(arb_qbert, "finals", lambda folder, agent: np.array(runs[agent]))
    monkeypatch.setattr(arb_qbert, "_random", lambda folder: {"per_epoch": [150.0, 160.0, 155.0]})
    monkeypatch.setattr(arb_qbert.report, "agents_of", lambda t: list(runs))
    monkeypatch.setattr(arb_qbert, "table", lambda folder: {})
    assert arb_qbert.arb_qbert_learners("f", "r") == "GRACIAS learns; DDQN does not; GM-Q untested (one seed)"
    assert arb_qbert.arb_qbert_learners("f", "r", agent="gmq") == "GM-Q untested (one seed)"
    assert arb_qbert.arb_qbert_learners("f", "r", agent="ddqn") == "DDQN does not learn"


def test_a_long_run_s_table_and_claims_at_its_full_budget_are_its_summary_s():
    """qbert_long_table's and qbert_long_claims's last column (the run's own budget) say what the folder's
    final-return generator and summary claims say; the earlier column is the truncated run's (committed 1M run)."""
    from experiments.published.sections import common, qbert_long

    folder, budgets = "qbert-ram-comparable-1Mx3", [400_000, 1_000_000]
    rows = qbert_long.qbert_long_table(folder, "qbert-ram-random", budgets).splitlines()
    gracias = next(r for r in rows if r.startswith("| GRACIAS |")).split(" | ")
    assert gracias[3] == f"{common.final(folder, 'gracias')}, learns"
    assert gracias[2] != gracias[3] and gracias[1] == "3"
    claims = qbert_long.qbert_long_claims(folder, budgets).splitlines()[2:]
    ddqn_slower = next(r for r in claims if r.startswith("| DDQN is slower"))
    assert ddqn_slower.split(" | ")[-1].startswith(common.claim(folder, "ddqn_slower") + " (")
    assert len(claims) == 6
