"""Match / Overest. / Underest. scoring of condition assessments (section 8, Tab. 7-9).

Each assessment compares the predicted condition category with the true one (Tab. 6, 0 = good
... 4 = serious fault; a higher category is more severe):

* ``Match``: predicted == true;
* ``Overest.``: predicted *more* severe than true (a false alarm);
* ``Underest.``: predicted *less* severe than true (a missed fault, the unsafe direction).

The study's prose (section 8) words the two tags the other way round ("overestimated ... when
the dampers faults are not as severe as they actually are"), but every cell of its Tab. 7-9
follows the definition above (Tab. 7: Sc2 true 0, predicted 1 -> Overest.; Sc4 true 2,
predicted 1 -> Underest.), and so does its discussion (the 3-layer network "would provide the
results that are not underestimated" and "generated three false alarms"). The tables are taken
as the reference.

Besides the tags this module gives the per-scenario table of Tab. 7-9 (one result per
scenario, and per speed where several speeds are present), the confusion matrix, the balanced
accuracy, a cost-weighted score in which an underestimate costs more than an overestimate (the
weighting section 8 asks for), and the decisions at three levels (:data:`LEVELS`):

* **window**: every sample (a track section, or a window of one) assessed on its own;
* **section**: the windows of one track section of one passage combined;
* **passage**: all windows of one run combined, the multi-section assessment section 8
  proposes to cut false alarms (one vehicle's passage over the track). What a depot would act
  on, so it is the headline of every report.

Sections and passages combine their windows by averaged class probabilities (or by vote,
``scoring.multi_section.method``). The metric names other tools read are
:data:`HEADLINE_METRICS`.
"""

from __future__ import annotations

import re
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from damperml.scenarios import CATEGORY_LABELS, DAMPERS, N_CATEGORIES

__all__ = [
    "COMBINE_METHODS",
    "HEADLINE_METRICS",
    "LEVELS",
    "METRIC_ALIASES",
    "MATCH",
    "OVEREST",
    "TAGS",
    "UNDEREST",
    "CostWeights",
    "Metrics",
    "ScoreReport",
    "balanced_accuracy",
    "combine_assessments",
    "confusion_matrix",
    "group_assessments",
    "scenario_table",
    "score",
    "location_truth",
    "score_localisation",
    "table_markdown",
    "tag",
    "tag_array",
    "tag_counts",
]

MATCH = "Match"
"""Tag of an assessment whose predicted category is the true one."""
OVEREST = "Overest."
"""Tag of a prediction more severe than the truth: a false alarm."""
UNDEREST = "Underest."
"""Tag of a prediction less severe than the truth: a missed fault (the unsafe direction)."""
TAGS: tuple[str, ...] = (MATCH, OVEREST, UNDEREST)
"""The three tags of Tab. 7-9."""
COMBINE_METHODS: tuple[str, ...] = ("vote", "mean_proba")
"""How several assessments become one: majority vote or averaged probabilities."""
LEVELS: tuple[str, ...] = ("passage", "section", "window")
"""Decision levels of a report, headline first: a run, a track section of it, one window."""
HEADLINE_METRICS: tuple[str, ...] = (
    "passage_accuracy", "n_passages", "passage_n_overest", "passage_n_underest",
    "section_accuracy", "n_sections",
    "window_accuracy", "n_windows",
    "cell_accuracy", "n_cells", "underestimated_cells", "overestimated_cells",
    "combined_accuracy", "n_combined_cells", "underestimated_combined_cells",
    "overestimated_combined_cells",
    "cost_score",
)
"""The metrics of ``metrics.json`` (``damperml-evaluate``), in this order; exact names that
other tools read. ``cell_*`` and ``*_cells`` count the scenario-speed cells of the Tab. 7-9
table, ``combined_*`` its cells with all speeds combined (one per scenario), ``cost_score``
is the mean cost per window (:class:`CostWeights`)."""


METRIC_ALIASES: dict[str, str] = {
    "n_samples": "n_windows",
    "accuracy": "window_accuracy",
    "n_scenario_rows": "n_cells",
    "scenario_accuracy": "cell_accuracy",
    "scenario_n_overest": "overestimated_cells",
    "scenario_n_underest": "underestimated_cells",
    "combined_scenario_accuracy": "combined_accuracy",
    "combined_scenario_n_overest": "overestimated_combined_cells",
    "combined_scenario_n_underest": "underestimated_combined_cells",
}
"""Deprecated metric name -> the :data:`HEADLINE_METRICS` name of the same value. Reports and
runs still carry both (runs logged before keep being comparable); reading an old name from
:attr:`ScoreReport.metrics` warns once per name."""

_WARNED_ALIASES: set[str] = set()
"""The aliases already warned about in this process (one FutureWarning each)."""


class Metrics(dict):
    """The metrics of a :class:`ScoreReport`: a dict that warns when a deprecated name is read.

    Reading ``metrics["accuracy"]`` (or ``.get``) gives the value of ``window_accuracy`` and,
    the first time in the process, a ``FutureWarning`` naming the new key
    (:data:`METRIC_ALIASES`); iterating, copying and logging the dict do not warn.
    """

    def __getitem__(self, key: str) -> float:
        _warn_alias(key)
        return super().__getitem__(key)

    def get(self, key: str, default: float | None = None) -> float | None:
        _warn_alias(key)
        return super().get(key, default)


def _warn_alias(key: str) -> None:
    if key in METRIC_ALIASES and key not in _WARNED_ALIASES:
        _WARNED_ALIASES.add(key)
        warnings.warn(f"scoring metric {key!r} is deprecated: read {METRIC_ALIASES[key]!r} "
                      "(the same value)", FutureWarning, stacklevel=3)


def _as_labels(y, name: str) -> np.ndarray:
    arr = np.asarray(y)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional, got shape {arr.shape}")
    if arr.size and not np.issubdtype(arr.dtype, np.integer):
        if not np.all(np.equal(np.mod(arr, 1), 0)):
            raise ValueError(f"{name} must hold integer categories, got {arr[:5]!r}...")
        arr = arr.astype(np.int64)
    arr = arr.astype(np.int64)
    bad = (arr < 0) | (arr >= N_CATEGORIES)
    if np.any(bad):
        raise ValueError(
            f"{name} holds categories outside 0..{N_CATEGORIES - 1}: {sorted(set(arr[bad].tolist()))}"
        )
    return arr


def tag(true_category: int, predicted_category: int) -> str:
    """Tag one assessment as in Tab. 7-9.

    Parameters
    ----------
    true_category, predicted_category : int
        Condition categories of Tab. 6 (0 good ... 4 serious).

    Returns
    -------
    str
        ``"Match"``, ``"Overest."`` (predicted more severe: false alarm) or ``"Underest."``
        (predicted less severe: missed fault).

    Examples
    --------
    >>> tag(0, 1), tag(2, 1), tag(3, 3)
    ('Overest.', 'Underest.', 'Match')
    """
    t = int(_as_labels([true_category], "true_category")[0])
    p = int(_as_labels([predicted_category], "predicted_category")[0])
    return MATCH if p == t else (OVEREST if p > t else UNDEREST)


def tag_array(y_true, y_pred) -> np.ndarray:
    """Tag many assessments; vectorised :func:`tag`.

    Parameters
    ----------
    y_true, y_pred : array_like of int, shape (N,)

    Returns
    -------
    numpy.ndarray of str, shape (N,)
    """
    t = _as_labels(y_true, "y_true")
    p = _as_labels(y_pred, "y_pred")
    if t.shape != p.shape:
        raise ValueError(f"y_true has shape {t.shape} but y_pred has shape {p.shape}")
    out = np.full(t.shape, MATCH, dtype=object)
    out[p > t] = OVEREST
    out[p < t] = UNDEREST
    return out


@dataclass(frozen=True)
class CostWeights:
    """Cost of a wrong assessment (section 8: weights should favour overestimation).

    Parameters
    ----------
    underest : float
        Cost of an underestimate (missed fault) [-], per category of error when
        ``scale_with_distance``.
    overest : float
        Cost of an overestimate (false alarm) [-].
    scale_with_distance : bool
        Multiply by ``|predicted - true|`` so a miss by two categories costs twice as much.
    """

    underest: float = 5.0
    overest: float = 1.0
    scale_with_distance: bool = True

    def __post_init__(self) -> None:
        for name in ("underest", "overest"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"cost weight {name} = {value!r} must be finite and >= 0")

    def cost(self, y_true, y_pred) -> np.ndarray:
        """Per-assessment cost, shape (N,); 0 for a Match."""
        t = _as_labels(y_true, "y_true")
        p = _as_labels(y_pred, "y_pred")
        diff = p - t
        size = np.abs(diff) if self.scale_with_distance else (diff != 0).astype(np.int64)
        weight = np.where(diff > 0, self.overest, np.where(diff < 0, self.underest, 0.0))
        return weight * size


def confusion_matrix(y_true, y_pred, n_classes: int = N_CATEGORIES) -> np.ndarray:
    """Counts ``C[i, j]`` of true category ``i`` predicted as ``j``, shape (n_classes, n_classes).

    Entries above the diagonal are overestimates, below it underestimates.
    """
    t = _as_labels(y_true, "y_true")
    p = _as_labels(y_pred, "y_pred")
    cm = np.zeros((n_classes, n_classes), dtype=np.int64)
    np.add.at(cm, (t, p), 1)
    return cm


def balanced_accuracy(y_true, y_pred) -> float:
    """Mean per-category recall over the categories present in ``y_true`` [-].

    Returns NaN for empty input.
    """
    cm = confusion_matrix(y_true, y_pred)
    support = cm.sum(axis=1)
    present = support > 0
    if not present.any():
        return float("nan")
    return float(np.mean(np.diag(cm)[present] / support[present]))


def combine_assessments(y_pred, proba=None, method: str = "vote") -> int:
    """Combine several assessments of one thing (a scenario, a vehicle) into one category.

    Parameters
    ----------
    y_pred : array_like of int, shape (M,)
        Predicted categories.
    proba : array_like, shape (M, 5), optional
        Class probabilities; required for ``method="mean_proba"``.
    method : {"vote", "mean_proba"}
        ``vote``: the most frequent category; a tie goes to the tied category of highest mean
        probability when ``proba`` is given, else to the most severe one (the conservative
        choice: no underestimate by tie-breaking). ``mean_proba``: argmax of the mean
        probability.

    Returns
    -------
    int
    """
    if method not in COMBINE_METHODS:
        raise ValueError(f"method = {method!r}; expected one of {COMBINE_METHODS}")
    p = _as_labels(y_pred, "y_pred")
    if p.size == 0:
        raise ValueError("y_pred is empty: nothing to combine")
    mean_p = None
    if proba is not None:
        pr = np.asarray(proba, dtype=np.float64)
        if pr.shape != (p.size, N_CATEGORIES):
            raise ValueError(f"proba has shape {pr.shape}; expected ({p.size}, {N_CATEGORIES})")
        mean_p = pr.mean(axis=0)
    if method == "mean_proba":
        if mean_p is None:
            raise ValueError("method='mean_proba' needs proba")
        return int(np.argmax(mean_p))
    counts = np.bincount(p, minlength=N_CATEGORIES)
    tied = np.flatnonzero(counts == counts.max())
    if tied.size == 1:
        return int(tied[0])
    if mean_p is not None:
        return int(tied[np.argmax(mean_p[tied])])
    return int(tied.max())


def _natural_key(value) -> tuple:
    return tuple(int(s) if s.isdigit() else s for s in re.split(r"(\d+)", str(value)))


def group_assessments(
    table: pd.DataFrame,
    y_pred,
    proba=None,
    *,
    keys: Sequence[str],
    method: str = "vote",
) -> pd.DataFrame:
    """One combined assessment per group of samples.

    Parameters
    ----------
    table : pandas.DataFrame
        One row per sample; needs the ``keys`` columns and ``category`` (true category).
    y_pred : array_like of int, shape (N,)
    proba : array_like, shape (N, 5), optional
    keys : sequence of str
        Columns that identify a group (e.g. ``["scenario"]`` or ``["run_id"]``).
    method : {"vote", "mean_proba"}
        See :func:`combine_assessments`.

    Returns
    -------
    pandas.DataFrame
        Columns ``keys``, ``category`` (true), ``condition`` (its Tab. 6 label), ``result``
        (combined prediction), ``tag``, ``n_samples`` and ``sample_accuracy`` (share of the
        group's samples that match) [-]; rows in natural order of the keys.

    Raises
    ------
    ValueError
        A missing column, mismatched lengths, or a group whose samples disagree on the true
        category.
    """
    keys = list(keys)
    missing = [c for c in [*keys, "category"] if c not in table.columns]
    if missing:
        raise ValueError(f"table lacks column(s) {missing}; has {list(table.columns)}")
    p = _as_labels(y_pred, "y_pred")
    if len(table) != p.size:
        raise ValueError(f"table has {len(table)} rows but y_pred has {p.size} entries")
    pr = None if proba is None else np.asarray(proba, dtype=np.float64)
    if pr is not None and pr.shape != (p.size, N_CATEGORIES):
        raise ValueError(f"proba has shape {pr.shape}; expected ({p.size}, {N_CATEGORIES})")
    t = _as_labels(table["category"].to_numpy(), "table['category']")
    frame = table[keys].reset_index(drop=True)
    rows = []
    for key, idx in frame.groupby(keys, sort=False, dropna=False).indices.items():
        key = key if isinstance(key, tuple) else (key,)
        true_cats = np.unique(t[idx])
        if true_cats.size != 1:
            raise ValueError(
                f"group {dict(zip(keys, key))} mixes true categories {true_cats.tolist()}"
            )
        truth = int(true_cats[0])
        result = combine_assessments(p[idx], None if pr is None else pr[idx], method)
        rows.append(
            {
                **dict(zip(keys, key)),
                "category": truth,
                "condition": CATEGORY_LABELS[truth],
                "result": result,
                "tag": tag(truth, result),
                "n_samples": int(idx.size),
                "sample_accuracy": float(np.mean(p[idx] == truth)),
            }
        )
    out = pd.DataFrame(
        rows,
        columns=[*keys, "category", "condition", "result", "tag", "n_samples", "sample_accuracy"],
    )
    if len(out):
        order = sorted(
            range(len(out)), key=lambda i: tuple(_natural_key(out.loc[i, k]) for k in keys)
        )
        out = out.iloc[order].reset_index(drop=True)
    return out


def _use_speed(table: pd.DataFrame, by_speed) -> bool:
    if "speed_kmh" not in table.columns:
        return False
    n_speeds = table["speed_kmh"].nunique()
    if by_speed == "auto":
        return 1 < n_speeds <= 4
    return bool(by_speed) and n_speeds > 1


def scenario_table(
    table: pd.DataFrame, y_pred, proba=None, *, by_speed="auto", method: str = "vote"
) -> pd.DataFrame:
    """The per-scenario table of Tab. 7-9: one result per scenario (and speed).

    Parameters
    ----------
    table : pandas.DataFrame
        One row per sample with ``scenario``, ``category`` and, for per-speed rows,
        ``speed_kmh`` [km/h].
    y_pred, proba :
        Per-sample predictions and optional probabilities, see :func:`group_assessments`.
    by_speed : bool or "auto"
        One row per scenario and speed; ``"auto"`` does so when 2-4 distinct speeds are
        present (the study's 100 and 160 km/h) and combines speeds otherwise (speeds drawn
        from a range).
    method : {"vote", "mean_proba"}
        How a scenario's samples are combined into its result.

    Returns
    -------
    pandas.DataFrame
        See :func:`group_assessments`; keys ``scenario`` (and ``speed_kmh``).
    """
    keys = ["scenario", "speed_kmh"] if _use_speed(table, by_speed) else ["scenario"]
    return group_assessments(table, y_pred, proba, keys=keys, method=method)


def tag_counts(tags) -> dict[str, int]:
    """Number of Match / Overest. / Underest. in ``tags``."""
    tags = list(tags)
    return {t: int(sum(1 for x in tags if x == t)) for t in TAGS}


def table_markdown(scen: pd.DataFrame) -> str:
    """Render a :func:`scenario_table` in the layout of Tab. 7-9.

    Columns are the scenarios ("Sc1 (0)" = scenario and attributed condition); rows are the
    result, the tag and the number of samples behind it, per speed where the table has
    speeds, and the accuracy (share of Match) closes the table.
    """
    if scen.empty:
        return "(no samples)\n"
    scenarios = sorted(scen["scenario"].unique(), key=_natural_key)
    cats = scen.groupby("scenario")["category"].first()
    header = ["Scenario (Attributed condition)"] + [f"{s} ({int(cats[s])})" for s in scenarios]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    blocks = [(None, scen)]
    if "speed_kmh" in scen.columns:
        blocks = [(v, scen[scen["speed_kmh"] == v]) for v in sorted(scen["speed_kmh"].unique())]
    for speed, block in blocks:
        suffix = "" if speed is None else f" @ {float(speed):g} km/h"
        by_s = block.set_index("scenario")
        for label, col in (("Result", "result"), ("Tag", "tag"), ("Samples", "n_samples")):
            cells = [str(by_s.loc[s, col]) if s in by_s.index else "-" for s in scenarios]
            lines.append("| " + " | ".join([label + suffix, *cells]) + " |")
    acc = 100.0 * float(np.mean(scen["tag"] == MATCH))
    lines.append("| " + " | ".join([f"Accuracy: {acc:.1f}%"] + [""] * len(scenarios)) + " |")
    return "\n".join(lines) + "\n"


def _level_counts(tags) -> dict[str, float]:
    """Number of assessments, Match share and the two error tags of one decision level."""
    counts = tag_counts(tags)
    n = sum(counts.values())
    return {
        "n": float(n),
        "accuracy": float(counts[MATCH] / n) if n else float("nan"),
        "n_overest": float(counts[OVEREST]),
        "n_underest": float(counts[UNDEREST]),
    }


@dataclass
class ScoreReport:
    """Everything the scorer found for one set of assessments.

    Attributes
    ----------
    sample_tags : numpy.ndarray of str, shape (N,)
        The window level: one tag per sample.
    scenarios : pandas.DataFrame
        Tab. 7-9 table (:func:`scenario_table`): one cell per scenario (and speed).
    passages : pandas.DataFrame
        The passage level: one row per run, all its windows combined
        (:func:`group_assessments` over ``multi_section.group_by``).
    confusion : numpy.ndarray, shape (5, 5)
        Per-sample confusion matrix.
    combined : pandas.DataFrame
        Tab. 7-9 table with all speeds combined (one row per scenario).
    sections : pandas.DataFrame
        The section level: one row per track section of each passage, its windows combined;
        empty when the table has no ``section`` column.
    metrics : Metrics (dict of str to float)
        :data:`HEADLINE_METRICS` and ``n_match``, ``n_overest``, ``n_underest``,
        ``balanced_accuracy``, ``cost_score`` (mean per-window cost, lower is better),
        ``passage_cost_score`` (mean per-passage cost), ``section_n_overest``,
        ``section_n_underest``; and the deprecated names of :data:`METRIC_ALIASES`
        (``accuracy`` = ``window_accuracy``, ``scenario_accuracy`` = ``cell_accuracy``...),
        which warn when read.
    """

    sample_tags: np.ndarray
    scenarios: pd.DataFrame
    passages: pd.DataFrame
    confusion: np.ndarray
    combined: pd.DataFrame = field(default_factory=pd.DataFrame)
    sections: pd.DataFrame = field(default_factory=pd.DataFrame)
    metrics: dict[str, float] = field(default_factory=dict)

    def headline_metrics(self) -> dict[str, float | int]:
        """:data:`HEADLINE_METRICS` from :attr:`metrics`, counts as int, NaN as None."""
        out: dict[str, float | int] = {}
        for key in HEADLINE_METRICS:
            value = float(self.metrics[key])
            is_count = key.startswith("n_") or key.endswith(("_cells", "_overest", "_underest"))
            out[key] = (None if not np.isfinite(value)
                        else int(value) if is_count else value)
        return out

    def levels(self) -> pd.DataFrame:
        """One row per decision level (passage, section, window), headline first.

        Columns ``level``, ``assessments``, ``Match``, ``Overest.``, ``Underest.`` and
        ``accuracy`` (share of Match) [-].
        """
        tags = {"passage": self.passages["tag"], "section": self.sections.get("tag", []),
                "window": self.sample_tags}
        rows = []
        for level in LEVELS:
            counts = tag_counts(tags[level])
            n = sum(counts.values())
            rows.append({"level": level, "assessments": n, **counts,
                         "accuracy": counts[MATCH] / n if n else float("nan")})
        return pd.DataFrame(rows, columns=["level", "assessments", *TAGS, "accuracy"])

    def markdown(self) -> str:
        """The passage-level headline, the Tab. 7-9 tables and the three levels as Markdown."""
        m = self.metrics

        def pct(value: float) -> str:
            return "-" if not np.isfinite(value) else f"{100 * value:.1f}%"

        headline = (
            f"**Passages: {pct(m['passage_accuracy'])} Match** ({int(m['n_passages'])} "
            f"passage(s), {int(m['passage_n_underest'])} underestimated, "
            f"{int(m['passage_n_overest'])} overestimated); sections "
            f"{pct(m['section_accuracy'])} of {int(m['n_sections'])}, windows "
            f"{pct(m['window_accuracy'])} of {int(m['n_windows'])}.\n\n"
        )
        combined = ""
        if "speed_kmh" in self.scenarios.columns and len(self.combined):
            combined = "\nAll speeds combined:\n\n" + table_markdown(self.combined)
        levels = self.levels()
        rows = ["| Level | Assessments | Match | Overest. | Underest. | Accuracy |",
                "|---|---|---|---|---|---|"]
        rows += [f"| {r.level} | {r.assessments} | {r[MATCH]} | {r[OVEREST]} | {r[UNDEREST]} | "
                 f"{pct(r.accuracy)} |" for _, r in levels.iterrows()]
        return (
            headline
            + table_markdown(self.scenarios)
            + combined
            + "\nDecision levels (a passage = all windows of one run, probabilities averaged):"
            "\n\n" + "\n".join(rows) + "\n"
            + f"\nSamples: {int(m['n_windows'])}, sample accuracy {100 * m['window_accuracy']:.1f}%, "
            f"balanced accuracy {100 * m['balanced_accuracy']:.1f}%, "
            f"{int(m['n_underest'])} underestimated, {int(m['n_overest'])} overestimated, "
            f"cost score {m['cost_score']:.3f} per window.\n"
        )


def score(
    table: pd.DataFrame,
    y_pred,
    proba=None,
    cfg: Mapping | None = None,
) -> ScoreReport:
    """Score assessments per window, section and passage, and per scenario (Tab. 7-9).

    Parameters
    ----------
    table : pandas.DataFrame
        One row per sample (window): ``scenario``, ``category`` (true), optionally
        ``speed_kmh``, ``section`` and the passage columns (``multi_section.group_by``,
        default ``run_id``).
    y_pred : array_like of int, shape (N,)
    proba : array_like, shape (N, 5), optional
    cfg : mapping, optional
        The ``scoring`` config group: ``cost`` (:class:`CostWeights` fields),
        ``scenario_method``, ``by_speed``, ``multi_section.method`` (how a passage's and a
        section's windows are combined; ``mean_proba`` needs ``proba``, else ``vote`` is used)
        and ``multi_section.group_by`` (the columns that identify a passage).

    Returns
    -------
    ScoreReport
    """
    cfg = dict(cfg or {})
    weights = CostWeights(**dict(cfg.get("cost") or {}))
    scen_method = str(cfg.get("scenario_method", "vote"))
    by_speed = cfg.get("by_speed", "auto")
    multi = dict(cfg.get("multi_section") or {})
    group_by = list(multi.get("group_by") or ["run_id"])
    multi_method = str(multi.get("method", "mean_proba" if proba is not None else "vote"))
    if multi_method == "mean_proba" and proba is None:
        multi_method = "vote"

    y_true = _as_labels(table["category"].to_numpy(), "table['category']")
    p = _as_labels(y_pred, "y_pred")
    if p.size != y_true.size:
        raise ValueError(f"table has {y_true.size} rows but y_pred has {p.size} entries")
    tags = tag_array(y_true, p)
    counts = tag_counts(tags)
    scen = scenario_table(table, p, proba, by_speed=by_speed, method=scen_method)
    cells = _level_counts(scen["tag"])
    # one result per scenario over all speeds: the study's 8 cells, comparable to Tab. 7-9
    combined = scenario_table(table, p, proba, by_speed=False, method=scen_method)
    comb = _level_counts(combined["tag"])
    columns = ["category", "condition", "result", "tag", "n_samples", "sample_accuracy"]
    if all(c in table.columns for c in group_by):
        passages = group_assessments(table, p, proba, keys=group_by, method=multi_method)
    else:
        passages = pd.DataFrame(columns=[*group_by, *columns])
    section_keys = [*group_by, *([] if "section" in group_by else ["section"])]
    if all(c in table.columns for c in section_keys):
        sections = group_assessments(table, p, proba, keys=section_keys, method=multi_method)
    else:
        sections = pd.DataFrame(columns=[*section_keys, *columns])
    pas = _level_counts(passages["tag"])
    sec = _level_counts(sections["tag"])
    n = int(p.size)
    window_accuracy = float(counts[MATCH] / n) if n else float("nan")
    passage_cost = (weights.cost(passages["category"].to_numpy(np.int64),
                                 passages["result"].to_numpy(np.int64))
                    if len(passages) else np.zeros(0))
    metrics = {
        # the headline levels (HEADLINE_METRICS)
        "passage_accuracy": pas["accuracy"],
        "n_passages": pas["n"],
        "passage_n_overest": pas["n_overest"],
        "passage_n_underest": pas["n_underest"],
        "passage_cost_score": float(passage_cost.mean()) if len(passage_cost) else float("nan"),
        "section_accuracy": sec["accuracy"],
        "n_sections": sec["n"],
        "section_n_overest": sec["n_overest"],
        "section_n_underest": sec["n_underest"],
        "window_accuracy": window_accuracy,
        "n_windows": float(n),
        "cell_accuracy": cells["accuracy"],
        "n_cells": cells["n"],
        "underestimated_cells": cells["n_underest"],
        "overestimated_cells": cells["n_overest"],
        "combined_accuracy": comb["accuracy"],
        "n_combined_cells": comb["n"],
        "underestimated_combined_cells": comb["n_underest"],
        "overestimated_combined_cells": comb["n_overest"],
        "cost_score": float(np.mean(weights.cost(y_true, p))) if n else float("nan"),
        # the study's names (section 8)
        "n_match": float(counts[MATCH]),
        "n_overest": float(counts[OVEREST]),
        "n_underest": float(counts[UNDEREST]),
        "balanced_accuracy": balanced_accuracy(y_true, p),
    }
    # the old names, still logged with the runs (read them and a FutureWarning names the new)
    metrics = Metrics({**metrics, **{old: metrics[new] for old, new in METRIC_ALIASES.items()}})
    return ScoreReport(
        sample_tags=tags,
        scenarios=scen,
        passages=passages,
        confusion=confusion_matrix(y_true, p),
        combined=combined,
        sections=sections,
        metrics=metrics,
    )


# --------------------------------------------------------------------------- localisation


def location_truth(table: pd.DataFrame) -> np.ndarray:
    """Which dampers are degraded in each sample: (N, 8) bool in :data:`DAMPERS` order.

    A damper is degraded when its ``fault_<d>`` column (its share of c_nom, written by
    :func:`damperml.ml.features.run_features`) is below 1; the 75 % dampers of Sc2 and Sc5,
    category 0 in Tab. 6, count as degraded: the location says where, the category how bad.

    Raises
    ------
    ValueError
        A ``fault_<d>`` column is missing.
    """
    missing = [f"fault_{d}" for d in DAMPERS if f"fault_{d}" not in table]
    if missing:
        raise ValueError(f"table has no column(s) {missing}: localisation needs the fault "
                         "fractions of each sample (datasets built by damperml-features)")
    return table[[f"fault_{d}" for d in DAMPERS]].to_numpy(dtype=float) < 1.0 - 1e-9


def score_localisation(table: pd.DataFrame, location_proba,
                       group_by: Sequence[str] = ("run_id",)) -> tuple[pd.DataFrame, dict]:
    """Score a model's second output: which dampers it says are degraded.

    A window says damper d is degraded when its probability is above 0.5; a passage (all
    windows of ``group_by``) averages its windows' probabilities first, as the category does.

    Parameters
    ----------
    table : pandas.DataFrame
        One row per window with ``fault_1L .. fault_4R`` and the ``group_by`` columns.
    location_proba : array_like, shape (N, 8)
        Probability that each damper is degraded, :data:`DAMPERS` order.
    group_by : sequence of str
        Columns that identify a passage.

    Returns
    -------
    per_damper : pandas.DataFrame
        One row per damper: ``damper``, ``degraded_passages``, ``passage_accuracy``,
        ``passage_recall`` (degraded passages found), ``passage_precision``,
        ``window_accuracy``.
    metrics : dict
        ``location_window_accuracy`` and ``location_passage_accuracy`` (mean over the eight
        dampers), ``location_passage_exact`` (passages with all eight right),
        ``location_<d>_passage_accuracy``, ``n_location_passages``.
    """
    proba = np.asarray(location_proba, dtype=float)
    truth = location_truth(table)
    if proba.shape != truth.shape:
        raise ValueError(f"location_proba has shape {proba.shape}; expected {truth.shape} "
                         f"(one column per damper {DAMPERS})")
    keys = table[list(group_by)].astype(str).agg("/".join, axis=1).to_numpy()
    passages, inverse = np.unique(keys, return_inverse=True)
    counts = np.bincount(inverse, minlength=len(passages)).astype(float)
    mean_p = np.stack([np.bincount(inverse, proba[:, k], len(passages)) for k in
                       range(len(DAMPERS))], axis=1) / np.maximum(counts, 1)[:, None]
    p_true = np.zeros_like(mean_p, dtype=bool)
    p_true[inverse] = truth  # one truth per passage (every window of a run shares it)
    p_pred = mean_p > 0.5
    w_pred = proba > 0.5
    rows = []
    for k, d in enumerate(DAMPERS):
        tp = int(np.sum(p_pred[:, k] & p_true[:, k]))
        rows.append({
            "damper": d,
            "degraded_passages": int(p_true[:, k].sum()),
            "passage_accuracy": float(np.mean(p_pred[:, k] == p_true[:, k])),
            "passage_recall": tp / p_true[:, k].sum() if p_true[:, k].any() else float("nan"),
            "passage_precision": tp / p_pred[:, k].sum() if p_pred[:, k].any() else float("nan"),
            "window_accuracy": float(np.mean(w_pred[:, k] == truth[:, k])),
        })
    per_damper = pd.DataFrame(rows)
    metrics = {
        "location_window_accuracy": float(np.mean(w_pred == truth)),
        "location_passage_accuracy": float(np.mean(p_pred == p_true)),
        "location_passage_exact": float(np.mean((p_pred == p_true).all(axis=1))),
        "n_location_passages": float(len(passages)),
        **{f"location_{r['damper']}_passage_accuracy": r["passage_accuracy"] for r in rows},
    }
    return per_damper, metrics
