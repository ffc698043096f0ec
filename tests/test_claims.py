"""The one rule behind every verdict (experiments.report.claims), on synthetic numbers, and the published
verdicts: README.md's claims table and each docs/results/*/summary.md claims section are the rule's output."""

from __future__ import annotations

import os

import numpy as np
import pytest

from experiments import report
from experiments.diagnostics import claims as published


def _table(finals: dict[tuple[str, int], list[float]], epochs: int = 2) -> report.Table:
    """Rows whose every epoch's test return is the seed's final value (final = mean over the run)."""
    return report.table_from_rows(
        [
            dict(agent=a, setting=k, seed=r, epoch=e, test_return=v, diverged=0)
            for (a, k), values in finals.items()
            for r, v in enumerate(values)
            for e in range(1, epochs + 1)
        ]
    )


def _claim(table: report.Table, key: str, agent: str = "gracias") -> report.Claim:
    return next(c for c in report.claims(table, "racetrack", comparable=1) if c.key == key and c.agent == agent)


def test_the_rule_counts_a_difference_beyond_two_standard_errors_with_ddof_1():
    a, b = np.array([10.0, 12.0, 14.0]), np.array([0.0, 1.0, 2.0])
    d, se = report.difference(a, b)
    assert d == 11.0 and se == pytest.approx(np.sqrt(4.0 / 3 + 1.0 / 3))  # sample variances 4 and 1
    assert report.above(a, b) == "confirmed" and report.above(b, a) == "not confirmed"
    close = b + np.array([3.0, -1.0, 1.5])  # mean 2.17 above b's 1.0, within 2 SE
    assert report.above(close, b) == "unclear"
    # 'as good as' is equivalence within a margin: close's lead 1.17 plus 2 SE (2.29) is 3.45
    assert report.as_good_as(b, close, margin=5.0) == "confirmed"
    assert report.as_good_as(b, close, margin=1.0) == "unclear"  # not shown small, not shown large
    assert report.as_good_as(b, a, margin=5.0) == "not confirmed"
    assert report.above(np.array([1.0]), np.array([0.0])) == "unclear"  # one seed: no standard error
    assert report.in_ses(a, b) == f"{11.0 / se:+.1f} SE"


def test_a_uniformly_poor_agent_with_the_smallest_spread_is_not_good_in_every_setting():
    """The former criterion (smallest spread of the final return over settings) crowned such an agent."""
    finals = {}
    for k, (good, degrading) in enumerate([(100.0, 100.0), (95.0, 40.0), (105.0, 10.0)], start=1):
        finals[("gracias", k)] = [good - 5, good, good + 5]  # best or tied everywhere, spread 10
        finals[("gmq", k)] = [degrading - 5, degrading, degrading + 5]  # best in 1, far below in 2-3
        finals[("arbiq", k)] = [-201.0, -200.0, -199.0]  # uniformly poor: spread 0, the smallest
    table = _table(finals)
    spreads = {a: np.ptp([np.mean(finals[(a, k)]) for k in (1, 2, 3)]) for a in ("gracias", "gmq", "arbiq")}
    assert min(spreads, key=spreads.get) == "arbiq"  # what the old rule would have called robust
    good = _claim(table, "good")
    assert good.verdict == "confirmed"
    # the highest mean is judged against the runner-up (GM-Q in 1, a tie; Arbi-Q's -200 never), not crowned
    assert good.margins[0].startswith("+0.0 SE (bound 8.2") and "the highest mean, vs GM-Q" in good.measured
    # the same numbers with the poor agent's under GRACIAS's name: the claim is not confirmed in any setting
    swap = {"gracias": "arbiq", "arbiq": "gracias", "gmq": "gmq"}
    poor = _claim(_table({(swap[a], k): v for (a, k), v in finals.items()}), "good")
    assert poor.verdict == "not confirmed" and poor.verdicts == ("not confirmed",) * 3
    degrades = _claim(table, "gmq_degrades", "gmq")
    assert degrades.verdict == "confirmed" and degrades.settings == (2, 3)
    assert _claim(table, "arbiq_suboptimal").verdict == "confirmed"


def test_the_highest_mean_within_noise_of_the_runner_up_is_a_tie_not_a_confirmation():
    """GRACIAS's mean is the highest, but its lead over GM-Q is within noise and the seeds too spread to show the
    gap small: 'good' is unclear (as it would be for GM-Q against GRACIAS), where it used to read 'the best'."""
    finals = {("gracias", 1): [0.0, 50.0, 100.0], ("gmq", 1): [-20.0, 40.0, 100.0], ("arbiq", 1): [0.0] * 3}
    good = _claim(_table(finals), "good")
    assert good.verdict == "unclear" and "50.0, the highest mean, vs GM-Q 40.0" in good.measured
    # every agent at one constant (margin zero): the same number is as good, not unclear
    flat = {(a, 1): [3.0] * 3 for a in ("gracias", "gmq", "arbiq")}
    assert _claim(_table(flat), "good").verdict == "confirmed"
    assert report.as_good_as(np.array([3.0, 3.0]), np.array([3.0, 3.0]), margin=0.0) == "confirmed"


def test_a_claim_over_settings_says_which_settings_say_what():
    finals = {
        ("gracias", 1): [0.0, 1.0, 2.0],
        ("arbiq", 1): [0.5, 1.0, 1.5],  # within noise
        ("gracias", 2): [10.0, 11.0, 12.0],
        ("arbiq", 2): [0.0, 1.0, 2.0],
    }  # far above
    assert _claim(_table(finals), "arbiq_suboptimal").verdict == "unclear in 1; confirmed in 2"
    assert report.tally((1, 2), ("confirmed", "confirmed")) == "confirmed"


def test_ddqn_is_judged_against_gracias_from_scratch_when_a_run_has_it():
    finals = {("gracias", 5): [90.0, 91.0, 92.0], ("gracias_lfs", 5): [0.0, 1.0, 2.0], ("ddqn", 5): [40.0, 41.0, 42.0]}
    slower = _claim(_table(finals), "ddqn_slower")
    assert "DDQN vs GRACIAS-LFS" in slower.measured and slower.verdict == "not confirmed"


def test_as_good_as_with_few_noisy_seeds_is_unclear_not_confirmed():
    """The former rule confirmed 'as good as' whenever the gap was within noise, so low power confirmed it."""
    finals = {("gracias", 1): [0.0, 60.0, 120.0], ("gmq", 1): [100.0, 130.0, 160.0]}  # 1.4 SE below
    good = _claim(_table(finals), "good")
    assert good.verdicts == ("unclear",) and "bound" in good.margins[0]
    tight = {("gracias", 1): [99.0, 100.0, 101.0], ("gmq", 1): [100.0, 101.0, 102.0], ("arbiq", 1): [0.0, 0.0, 0.0]}
    assert _claim(_table(tight), "good").verdicts == ("confirmed",)  # within 2.6 of a margin of 10.2


def test_the_readme_holds_the_rules_table():
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with open(os.path.join(root, "README.md")) as f:
        assert published.readme_table() in f.read(), "README.md: python -m experiments.published"


def test_every_published_summary_states_the_rules_verdicts(tmp_path):
    import shutil

    for name in published.all_folders():
        copy = tmp_path / name
        copy.mkdir()
        for f in ("summary.md", "metrics.csv", "config.json"):
            if os.path.isfile(os.path.join(published.RESULTS, name, f)):
                shutil.copy(os.path.join(published.RESULTS, name, f), copy / f)
        assert not published.rewrite_claims(str(copy)), (
            f"{name}: python -m experiments.diagnostics.claims --write-summaries"
        )


def test_a_domain_names_its_own_claims_in_its_protocol():
    """GM-Q on Qbert (paper 5.3) is judged on both Qbert domains, which say so in PROTOCOL.paper_claims,
    and on no other."""
    finals = {("gracias", 1): [300.0, 310.0, 320.0], ("gmq", 1): [150.0, 160.0, 170.0]}
    table = _table(finals)
    for env in ("qbert", "qbert_ram"):
        claim = next(c for c in report.claims(table, env, comparable=1) if c.key == "gmq_qbert")
        assert claim.verdict == "confirmed" and "GM-Q does not learn a good policy on Qbert" in claim.claim
    assert not [c for c in report.claims(table, "racetrack", comparable=1) if c.key == "gmq_qbert"]


def test_claims_at_a_budget_read_each_runs_epochs_up_to_it_alone():
    """GRACIAS leads for two epochs, then falls: at 200 env steps it is the best modular agent, over the whole
    run (400) it is not; a budget inside an epoch or past a run's end is refused."""

    def value(agent: str, seed: int, epoch: int) -> float:
        if agent == "gracias":
            return (100.0 if epoch <= 2 else -100.0) + seed
        return 50.0 + seed

    rows = [
        dict(agent=a, setting=1, seed=r, epoch=e, env_steps=100 * e, test_return=value(a, r, e), diverged=0)
        for a in ("gracias", "gmq", "arbiq")
        for r in range(3)
        for e in range(1, 5)
    ]
    table = report.table_from_rows(rows)
    early = report.truncated(table, 200)
    assert sorted(set(early["epoch"])) == [1, 2] and len(early["agent"]) == 18
    assert _claim(early, "good").verdict == "confirmed"
    assert _claim(report.truncated(table, 400), "good").verdict != "confirmed"
    with pytest.raises(ValueError, match="inside an epoch"):
        report.truncated(table, 250)
    with pytest.raises(ValueError, match="short of 500"):
        report.truncated(table, 500)
