"""Scoring against the study's own Tab. 7-9 (section 8 of the damper study)."""

import warnings

import numpy as np
import pandas as pd
import pytest

from damperml import scoring
from damperml.scenarios import CATEGORY_LABELS

TRUE = {"Sc1": 0, "Sc2": 0, "Sc3": 1, "Sc4": 2, "Sc5": 0, "Sc6": 1, "Sc7": 3, "Sc8": 4}
# ANN results and tags exactly as printed in Tab. 7, 8 and 9.
STUDY = {
    "mlp1": (
        [0, 1, 1, 1, 1, 1, 3, 4],
        ["Match", "Overest.", "Match", "Underest.", "Overest.", "Match", "Match", "Match"],
        62.5,
    ),
    "mlp2": (
        [0, 0, 0, 1, 0, 0, 3, 4],
        ["Match", "Match", "Underest.", "Underest.", "Match", "Underest.", "Match", "Match"],
        62.5,
    ),
    "mlp3": (
        [1, 1, 1, 3, 1, 1, 3, 4],
        ["Overest.", "Overest.", "Match", "Overest.", "Overest.", "Match", "Match", "Match"],
        37.5,
    ),
}


def _table(n_per_scenario=1, speeds=(100.0,)):
    rows = []
    for sc, cat in TRUE.items():
        for speed in speeds:
            for k in range(n_per_scenario):
                rows.append(
                    {
                        "scenario": sc,
                        "category": cat,
                        "speed_kmh": speed,
                        "run_id": f"{sc}-{speed:g}",
                        "section": 5,
                        "window": k,
                    }
                )
    return pd.DataFrame(rows)


@pytest.mark.parametrize("net", sorted(STUDY))
def test_study_tables_reproduced(net):
    preds, tags, printed_acc = STUDY[net]
    table = _table()
    report = scoring.score(table, preds)
    assert report.scenarios["scenario"].tolist() == list(TRUE)
    assert report.scenarios["tag"].tolist() == tags
    assert report.scenarios["result"].tolist() == preds
    # accuracy = share of Match tags over the scenarios (section 8)
    acc = 100.0 * tags.count("Match") / len(tags)
    assert report.metrics["cell_accuracy"] * 100 == pytest.approx(acc)
    assert report.metrics["window_accuracy"] * 100 == pytest.approx(acc)
    md = report.markdown()
    assert f"Accuracy: {acc:.1f}%" in md and "Sc4 (2)" in md
    if net == "mlp3":
        # Tab. 9 prints 37.5 % but its own cells hold 4 Match of 8 (Sc3, Sc6, Sc7, Sc8) = 50 %:
        # the printed figure is inconsistent with the table (see docs/models.md).
        assert report.metrics["cell_accuracy"] == pytest.approx(0.5)
        assert report.metrics["cell_accuracy"] * 100 != pytest.approx(printed_acc)
        # ...while its prose holds: three false alarms on the healthy Sc1, Sc2, Sc5, none missed
        healthy = report.scenarios[report.scenarios["category"] == 0]
        assert healthy["tag"].tolist() == ["Overest."] * 3
        assert report.metrics["underestimated_cells"] == 0
    else:  # the accuracy printed under Tab. 7 and Tab. 8
        assert report.metrics["cell_accuracy"] * 100 == pytest.approx(printed_acc)


def test_study_tables_with_majority_vote_and_two_speeds():
    """Several noisy samples per scenario and speed: the vote recovers the study's result."""
    preds, tags, _ = STUDY["mlp1"]
    table = _table(n_per_scenario=3, speeds=(100.0, 160.0))
    rng = np.random.default_rng(0)
    y = []
    for sc, _speed in zip(table["scenario"], table["speed_kmh"]):
        y.append(preds[list(TRUE).index(sc)])
    y = np.array(y)
    # corrupt one of every three samples of each group: the 2-of-3 majority still wins
    corrupt = np.arange(len(y)) % 3 == 0
    y[corrupt] = (y[corrupt] + rng.integers(1, 5, corrupt.sum())) % 5
    report = scoring.score(table, y)
    scen = report.scenarios
    assert len(scen) == 16 and set(scen["speed_kmh"]) == {100.0, 160.0}
    for speed in (100.0, 160.0):
        assert scen[scen["speed_kmh"] == speed]["tag"].tolist() == tags
    assert report.metrics["cell_accuracy"] == pytest.approx(0.625)
    # speeds combined: 6 samples per scenario, still 4 of 6 agree -> the study's 8 cells
    assert report.combined["tag"].tolist() == tags
    assert report.metrics["combined_accuracy"] == pytest.approx(0.625)
    assert "All speeds combined" in report.markdown()
    assert report.metrics["n_windows"] == 48
    assert "@ 160 km/h" in scoring.table_markdown(scen)


def test_overest_is_predicted_more_severe():
    assert scoring.tag(0, 1) == "Overest."  # Tab. 7, Sc2: a false alarm
    assert scoring.tag(2, 1) == "Underest."  # Tab. 7, Sc4: a missed fault
    t = scoring.tag_array([0, 1, 2, 3, 4], [4, 1, 0, 3, 3])
    assert t.tolist() == ["Overest.", "Match", "Underest.", "Match", "Underest."]


def test_confusion_balanced_accuracy_and_cost_by_hand():
    y_true = np.array([0, 0, 0, 0, 2, 2])
    y_pred = np.array([0, 0, 0, 1, 0, 2])
    cm = scoring.confusion_matrix(y_true, y_pred)
    assert cm.sum() == 6 and cm[0, 0] == 3 and cm[0, 1] == 1 and cm[2, 0] == 1 and cm[2, 2] == 1
    # above the diagonal = overestimates, below = underestimates
    assert np.triu(cm, 1).sum() == 1 and np.tril(cm, -1).sum() == 1
    # recall class 0 = 3/4, class 2 = 1/2; classes absent from y_true do not count
    assert scoring.balanced_accuracy(y_true, y_pred) == pytest.approx((0.75 + 0.5) / 2)
    w = scoring.CostWeights(underest=5.0, overest=1.0, scale_with_distance=True)
    # one overestimate by 1 (cost 1), one underestimate by 2 (cost 10)
    assert w.cost(y_true, y_pred).tolist() == [0, 0, 0, 1, 10, 0]
    flat = scoring.CostWeights(underest=5.0, overest=1.0, scale_with_distance=False)
    assert flat.cost(y_true, y_pred).sum() == 6
    report = scoring.score(
        pd.DataFrame(
            {"scenario": ["a"] * 4 + ["b"] * 2, "category": y_true, "run_id": list("pppqrr")}
        ),
        y_pred,
    )
    assert report.metrics["cost_score"] == pytest.approx(11 / 6)


def test_study_networks_ranked_by_cost():
    """Section 8: weighted towards overestimation, the 3-layer net beats the 2-layer one."""
    cost = {}
    for net, (preds, _, _) in STUDY.items():
        cost[net] = scoring.score(_table(), preds).metrics["cost_score"]
    assert cost["mlp3"] < cost["mlp2"]
    # with equal weights the 2-layer net (3 misses of 1 category) is no worse than the 3-layer one
    equal = {"cost": {"underest": 1.0, "overest": 1.0}}
    assert (
        scoring.score(_table(), STUDY["mlp2"][0], cfg=equal).metrics["cost_score"]
        <= scoring.score(_table(), STUDY["mlp3"][0], cfg=equal).metrics["cost_score"]
    )


def test_multi_section_assessment_cuts_false_alarm():
    """One vehicle (run) over 6 sections: a single false alarm section is outvoted."""
    table = pd.DataFrame(
        {
            "scenario": ["Sc1"] * 6,
            "category": [0] * 6,
            "speed_kmh": 100.0,
            "run_id": ["r0"] * 6,
            "section": [1, 2, 3, 4, 5, 6],
        }
    )
    y_pred = np.array([0, 0, 1, 0, 0, 0])
    proba = np.eye(5)[y_pred] * 0.6 + 0.08
    for method in ("vote", "mean_proba"):
        veh = scoring.group_assessments(table, y_pred, proba, keys=["run_id"], method=method)
        assert veh["tag"].tolist() == ["Match"] and veh["n_samples"].tolist() == [6]
        assert veh["sample_accuracy"].iloc[0] == pytest.approx(5 / 6)
    assert scoring.score(table, y_pred, proba).metrics["passage_accuracy"] == 1.0


def test_vote_ties():
    # tie without probabilities -> the more severe category (never underestimate by a tie)
    assert scoring.combine_assessments([1, 2]) == 2
    # tie with probabilities -> the tied category of highest mean probability
    proba = np.array([[0, 0.9, 0.1, 0, 0], [0, 0.4, 0.6, 0, 0]])
    assert scoring.combine_assessments([1, 2], proba) == 1
    assert scoring.combine_assessments([1, 2], proba, "mean_proba") == 1


def test_bad_input_named():
    with pytest.raises(ValueError, match="y_pred"):
        scoring.tag_array([0, 1], [0, 7])
    with pytest.raises(ValueError, match="method"):
        scoring.combine_assessments([0], method="median")
    with pytest.raises(ValueError, match="rows"):
        scoring.score(_table(), [0, 1])
    with pytest.raises(ValueError, match="underest"):
        scoring.CostWeights(underest=-1.0)
    assert len(CATEGORY_LABELS) == scoring.N_CATEGORIES


def _levels_table():
    """Two passages (runs) of Sc4 (true 2) over sections 1 and 5, three windows per section."""
    rows = [{"scenario": "Sc4", "category": 2, "speed_kmh": 100.0, "run_id": run,
             "section": section, "window": w}
            for run in ("r0", "r1") for section in (1, 5) for w in range(3)]
    return pd.DataFrame(rows)


def test_window_section_and_passage_levels_by_hand():
    """Windows combine into sections and passages by averaged probabilities (or by vote)."""
    table = _levels_table()
    # r0 section 1: two weak "1" against one confident "2": the vote says 1, the mean says 2
    # r0 section 5: all "2"; r1 section 1: all "1"; r1 section 5: "1", "1", "2" (all confident)
    weak1, sure1, sure2 = [0, 0.45, 0.40, 0.15, 0], [0, 0.9, 0.1, 0, 0], [0, 0, 1.0, 0, 0]
    proba = np.array([weak1, weak1, sure2, sure2, sure2, sure2,
                      sure1, sure1, sure1, sure1, sure1, sure2])
    y = proba.argmax(1)
    report = scoring.score(table, y, proba)
    m = report.metrics
    assert m["window_accuracy"] == pytest.approx(5 / 12) and m["n_windows"] == 12
    # sections: r0/1 mean (0.30, 0.60, 0.10) -> 2 Match; r0/5 Match; r1/1 -> 1; r1/5 mean
    # (0.6, 0.4) on 1/2 -> 1: two of four sections Match, the two others missed by one category
    assert report.sections[["run_id", "section", "result"]].values.tolist() == [
        ["r0", 1, 2], ["r0", 5, 2], ["r1", 1, 1], ["r1", 5, 1]]
    assert m["section_accuracy"] == 0.5 and m["n_sections"] == 4
    assert m["section_n_underest"] == 2 and m["section_n_overest"] == 0
    # passages: r0 averages to category 2 (Match), r1 to category 1 (Underest.)
    assert report.passages["result"].tolist() == [2, 1]
    assert m["passage_accuracy"] == 0.5 and m["n_passages"] == 2 and m["passage_n_underest"] == 1
    # by vote the weak majority wins section r0/1
    voted = scoring.score(table, y, proba, cfg={"multi_section": {"method": "vote"}})
    assert voted.sections["result"].tolist() == [1, 2, 1, 1]
    levels = report.levels()
    assert levels["level"].tolist() == ["passage", "section", "window"]
    assert levels["assessments"].tolist() == [2, 4, 12]
    assert (levels["Match"] + levels["Overest."] + levels["Underest."]).tolist() == [2, 4, 12]
    md = report.markdown()
    assert md.startswith("**Passages: 50.0% Match** (2 passage(s), 1 underestimated")
    assert "| section | 4 | 2 | 0 | 2 | 50.0% |" in md and "| window | 12 | 5 |" in md


def test_headline_metrics_are_the_named_keys_and_match_the_tables():
    preds, tags, _ = STUDY["mlp1"]
    table = _table(n_per_scenario=2, speeds=(100.0, 160.0))
    y = np.array([preds[list(TRUE).index(sc)] for sc in table["scenario"]])
    y[(table["scenario"] == "Sc2") & (table["speed_kmh"] == 160.0)] = 0  # Sc2 @ 160: Match
    report = scoring.score(table, y)
    head = report.headline_metrics()
    assert tuple(head) == scoring.HEADLINE_METRICS
    assert {"window_accuracy", "section_accuracy", "passage_accuracy", "cell_accuracy",
            "combined_accuracy", "underestimated_cells", "overestimated_cells", "cost_score",
            "n_windows", "n_sections", "n_passages", "n_cells", "n_combined_cells"} <= set(head)
    scen = report.scenarios
    assert head["n_cells"] == len(scen) == 16 and isinstance(head["n_cells"], int)
    assert head["cell_accuracy"] == pytest.approx(np.mean(scen["tag"] == "Match")) == 11 / 16
    assert head["underestimated_cells"] == int((scen["tag"] == "Underest.").sum()) == 2
    assert head["overestimated_cells"] == int((scen["tag"] == "Overest.").sum()) == 3
    # speeds combined, Sc2 has one Match and one Overest. cell: the vote ties -> more severe
    assert head["n_combined_cells"] == 8 and report.combined["tag"].tolist() == tags
    assert head["combined_accuracy"] == pytest.approx(0.625)
    assert head["underestimated_combined_cells"] == tags.count("Underest.")
    # one run per scenario and speed here: 16 passages, each of two windows of section 5
    assert head["n_passages"] == 16 and head["n_sections"] == 16 and head["n_windows"] == 32
    with warnings.catch_warnings():  # the study's name, a deprecated alias (test_metric_aliases)
        warnings.simplefilter("ignore", FutureWarning)
        assert report.metrics["scenario_accuracy"] == head["cell_accuracy"]


def test_levels_without_section_or_run_columns_are_empty_not_wrong():
    table = pd.DataFrame({"scenario": ["Sc1", "Sc4"], "category": [0, 2]})
    report = scoring.score(table, [0, 1])
    head = report.headline_metrics()
    assert head["n_sections"] == 0 and head["section_accuracy"] is None
    assert head["n_passages"] == 0 and head["passage_accuracy"] is None
    assert head["window_accuracy"] == 0.5
    assert "Passages: - Match" in report.markdown()
