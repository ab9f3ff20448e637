"""The old metric names of scoring.score are deprecated aliases (issue 20, 5).

Reports and logged runs still carry them, with the value of the new name; reading one from a
report warns once per name, naming the key to read instead.
"""

from __future__ import annotations

import warnings

import pandas as pd
import pytest

from damperml import scoring
from damperml.scoring import HEADLINE_METRICS, METRIC_ALIASES, score


@pytest.fixture
def report(monkeypatch):
    monkeypatch.setattr(scoring, "_WARNED_ALIASES", set())  # a fresh process, as it were
    table = pd.DataFrame({"scenario": ["Sc1", "Sc1", "Sc4", "Sc4"], "category": [0, 0, 2, 2],
                          "run_id": ["a", "a", "b", "b"], "section": [1, 2, 1, 2]})
    return score(table, [0, 1, 2, 2])


def test_nine_aliases_each_name_a_headline_metric():
    assert len(METRIC_ALIASES) == 9
    assert set(METRIC_ALIASES.values()) <= set(HEADLINE_METRICS)
    assert not set(METRIC_ALIASES) & set(HEADLINE_METRICS)


@pytest.mark.parametrize("old", sorted(METRIC_ALIASES))
def test_an_alias_still_works_and_warns_once_naming_the_new_key(report, old):
    new = METRIC_ALIASES[old]
    with pytest.warns(FutureWarning, match=f"'{old}' is deprecated: read '{new}'"):
        value = report.metrics[old]
    assert value == report.metrics[new]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # once per alias: the second read is silent
        assert report.metrics[old] == value
        assert report.metrics.get(old) == value


def test_the_new_names_iteration_and_copies_do_not_warn(report):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for key in HEADLINE_METRICS:
            report.metrics[key]
        plain = dict(report.metrics)  # what the apps log: old names included, no warning
        assert {**report.metrics} == plain
        assert set(METRIC_ALIASES) <= set(plain)
        report.markdown()  # reads the new names itself
        report.headline_metrics()
