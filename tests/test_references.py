"""The trainer gives bit for bit the numbers it was recorded with (issue 16; recorded once more for
issue 22's one key layout, epsilon and loss division): every metric of every epoch and a checksum of
the final learners, against this CPU's file under tests/data/references/. One run per vector domain
here (the others of that file are compared by `python -m tests.trainer_references`); Qbert's are
pinned in tests/test_qbert_train.py (the fused DDQN run and the smoke run)."""

from __future__ import annotations

import jax
import pytest

from tests import trainer_references as refs


@pytest.mark.parametrize("domain, agent", [("racetrack", "gracias"), ("bunny_world", "arbiq")])
def test_training_is_bit_identical_to_the_reference(domain, agent):
    refs.require()
    expected = refs.load()
    assert expected["devices"] == jax.device_count(), "the references hold for their device count only"
    assert refs.differences(expected["runs"][f"{domain}/{agent}"], refs.vector_run(domain, agent)) == []


def test_a_changed_number_is_a_difference():
    """`differences` sees a change in the last bit of one metric, and in the learners."""
    refs.require()
    run = refs.load()["runs"]["racetrack/gracias"]
    changed = dict(
        metrics={**run["metrics"], "test_return": [x + 1e-6 * abs(x) + 1e-30 for x in run["metrics"]["test_return"]]},
        learners=run["learners"][::-1],
    )
    problems = refs.differences(run, changed)
    assert [p.split(":")[0] for p in problems] == ["test_return", "final learners differ (checksum)"]
    assert refs.differences(run, run) == []
