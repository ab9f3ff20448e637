"""Score reports and run comparisons as tables and plots.

Every family (torch, scikit-learn, the Kalman-filter bank) logs the same metric names for the
same meaning: ``test_<name>`` for each :data:`damperml.scoring.HEADLINE_METRICS`
(:func:`comparison_metrics`), so runs compare in one table (:func:`comparison_table`,
:func:`markdown_table`) and one figure (:func:`model_comparison_figure`). A score report's
files: :func:`write_report_files` (tables, metrics JSON, :func:`plot_confusion`) and
:func:`plot_learning_curves`.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from damperml.io import atomic_savefig, atomic_write_text

__all__ = [
    "COMPARISON_PREFIX",
    "comparison_metrics",
    "comparison_table",
    "markdown_table",
    "model_comparison_figure",
    "plot_confusion",
    "plot_learning_curves",
    "write_report_files",
]

COMPARISON_PREFIX = "test_"
"""Prefix of the metrics that compare runs of every family: a training run's test scoring and
the Kalman-filter bank's scoring (``damperml-detect``) both log ``test_<name>`` for every
name of :data:`damperml.scoring.HEADLINE_METRICS`, computed by the same
:func:`damperml.scoring.score`."""


def comparison_metrics(prefix: str = COMPARISON_PREFIX) -> tuple[str, ...]:
    """The headline metric names (:data:`damperml.scoring.HEADLINE_METRICS`) with ``prefix``.

    >>> comparison_metrics()[:2]
    ('test_passage_accuracy', 'test_n_passages')
    """
    from damperml.scoring import HEADLINE_METRICS

    return tuple(f"{prefix}{name}" for name in HEADLINE_METRICS)


def comparison_table(runs: Sequence, prefixes: Sequence[str] = (COMPARISON_PREFIX, "val_final_"),
                     ) -> pd.DataFrame:
    """One row per MLflow run with its headline metrics: the runs side by side.

    Parameters
    ----------
    runs : sequence of mlflow.entities.Run
        E.g. the children of a multirun, and the Kalman-filter bank's run.
    prefixes : sequence of str
        Metric prefixes to take (default ``test_`` and ``val_final_``).

    Returns
    -------
    pandas.DataFrame
        Columns ``run_id``, ``run_name``, ``kind`` (tag ``damperml.kind``), ``model`` (tag),
        ``job`` (Hydra job number, "" outside a multirun), ``overrides`` (the job's Hydra
        overrides), ``status``; then for each prefix the :data:`HEADLINE_METRICS` in their
        order, then the run's other metrics of these prefixes sorted by name. A metric a run
        did not log is NaN. Rows in the order of ``runs``, stably sorted by job number (runs
        without one after those with one).
    """
    rows = []
    for run in runs:
        tags = run.data.tags
        rows.append({
            "run_id": run.info.run_id,
            "run_name": run.info.run_name,
            "kind": tags.get("damperml.kind", ""),
            "model": tags.get("model", ""),
            "job": tags.get("hydra.job.num", ""),
            "overrides": tags.get("hydra.job.override_dirname", ""),
            "status": run.info.status,
            **{k: v for k, v in run.data.metrics.items() if k.startswith(tuple(prefixes))},
        })
    ident = ["run_id", "run_name", "kind", "model", "job", "overrides", "status"]
    frame = pd.DataFrame(rows, columns=ident) if not rows else pd.DataFrame(rows)
    headline = [m for p in prefixes for m in comparison_metrics(p)]
    extra = sorted(c for c in frame.columns if c not in ident and c not in headline)
    for col in headline:
        if col not in frame:
            frame[col] = np.nan
    frame = frame[ident + headline + extra]
    order = pd.to_numeric(frame["job"], errors="coerce").fillna(np.inf)
    return (frame.assign(_order=order).sort_values("_order", kind="stable")
            .drop(columns="_order").reset_index(drop=True))


def markdown_table(frame: pd.DataFrame) -> str:
    """A DataFrame as a Markdown table (floats with 4 significant digits)."""

    def cell(v: Any) -> str:
        return f"{v:.4g}" if isinstance(v, float) else str(v)

    lines = ["| " + " | ".join(map(str, frame.columns)) + " |", "|" + "---|" * frame.shape[1]]
    lines += [
        "| " + " | ".join(cell(v) for v in row) + " |" for row in frame.itertuples(index=False)
    ]
    return "\n".join(lines) + "\n"


def write_report_files(report, out_dir: Path, stem: str = "scoring") -> list[Path]:
    """Write a score report's tables and confusion matrix plot into ``out_dir``.

    Files: ``<stem>_table.csv`` and ``.md`` (Tab. 7-9 form; the Markdown starts with the
    passage-level headline and ends with the three decision levels), ``<stem>_levels.csv``
    (passage, section, window: counts and accuracy), ``<stem>_passages.csv`` and
    ``<stem>_sections.csv`` (one assessment per run, and per track section of a run),
    ``<stem>_metrics.json`` (``report.metrics``, for ``dvc metrics show``),
    ``<stem>_confusion.png``. Each is written atomically.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    files = []
    for name, text in (
        (f"{stem}_table.csv", report.scenarios.to_csv(index=False)),
        (f"{stem}_table.md", report.markdown()),
        (f"{stem}_levels.csv", report.levels().to_csv(index=False)),
        (f"{stem}_passages.csv", report.passages.to_csv(index=False)),
        (f"{stem}_sections.csv", report.sections.to_csv(index=False)),
        (f"{stem}_metrics.json", json.dumps({k: float(v) for k, v in report.metrics.items()},
                                            indent=2, sort_keys=True) + "\n"),
    ):
        atomic_write_text(out_dir / name, text)
        files.append(out_dir / name)
    files.append(plot_confusion(report.confusion, out_dir / f"{stem}_confusion.png"))
    return files


def plot_confusion(cm: np.ndarray, path: Path) -> Path:
    """Confusion matrix (rows true, columns predicted) as a PNG; returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from damperml.scenarios import CATEGORY_LABELS

    fig, ax = plt.subplots(figsize=(5.2, 4.4))
    ax.imshow(cm, cmap="Blues")
    n = cm.shape[0]
    for i in range(n):
        for j in range(n):
            ax.text(
                j,
                i,
                str(int(cm[i, j])),
                ha="center",
                va="center",
                color="white" if cm[i, j] > cm.max() / 2 else "black",
            )
    labels = [f"{k}" for k in range(n)]
    ax.set_xticks(range(n), labels)
    ax.set_yticks(range(n), [f"{k} {CATEGORY_LABELS.get(k, '')}" for k in range(n)])
    ax.set_xlabel("predicted category (right of diagonal: Overest.)")
    ax.set_ylabel("true category")
    ax.set_title("Confusion matrix")
    path = atomic_savefig(fig, Path(path), dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def plot_learning_curves(history: Sequence[Mapping], path: Path) -> Path:
    """Train/validation loss and accuracy per epoch as a PNG; returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h = pd.DataFrame(list(history))
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.4))
    for col, ax in (("loss", a1), ("accuracy", a2)):
        for part in ("train", "val"):
            if f"{part}_{col}" in h:
                ax.plot(
                    h["epoch"], h[f"{part}_{col}"], label=part, marker="." if len(h) < 30 else None
                )
        ax.set_xlabel("epoch")
        ax.set_ylabel(col)
        ax.legend()
        ax.grid(alpha=0.3)
    path = atomic_savefig(fig, Path(path), dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


_COMPARISON_LEVELS: tuple[tuple[str, str], ...] = (
    ("passage_accuracy", "passage"), ("section_accuracy", "section"),
    ("window_accuracy", "window"), ("cell_accuracy", "Tab. 7-9 cell"),
    ("combined_accuracy", "combined cell"),
)
_COMPARISON_COUNTS: tuple[tuple[str, str], ...] = (
    ("passage_n_underest", "Underest.\npassages"), ("passage_n_overest", "Overest.\npassages"),
    ("underestimated_cells", "Underest.\ncells"), ("overestimated_cells", "Overest.\ncells"),
)


def model_comparison_figure(table: pd.DataFrame, prefix: str = COMPARISON_PREFIX):
    """Runs side by side: accuracy at each decision level and the error counts, one bar per run.

    Left: Match share [%] per passage, section, window, Tab. 7-9 cell (scenario and speed)
    and combined cell (scenario); right: Underest. and Overest. passages and cells [count].
    The legend gives each run's cost score (mean cost per window, lower is better).

    Parameters
    ----------
    table : pandas.DataFrame
        :func:`comparison_table` (any frame with ``run_name`` and the ``<prefix><headline>``
        columns; ``job`` labels repeated names).
    prefix : str
        Metric prefix (``test_``: the test scoring of every family).

    Returns
    -------
    matplotlib.figure.Figure
        Not attached to pyplot (no backend state; a notebook shows it as a cell's value).

    Raises
    ------
    ValueError
        ``table`` has no row, or lacks a metric column.
    """
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    if len(table) == 0:
        raise ValueError("table has no run to compare")
    needed = [f"{prefix}{m}" for m, _ in (*_COMPARISON_LEVELS, *_COMPARISON_COUNTS)]
    missing = [c for c in [*needed, f"{prefix}cost_score"] if c not in table.columns]
    if missing:
        raise ValueError(f"table lacks column(s) {missing} (prefix = {prefix!r})")
    n = len(table)
    fig = Figure(figsize=(max(10.0, 1.2 * n + 8.0), 4.0), layout="constrained")
    a1, a2 = fig.subplots(1, 2, width_ratios=[5, 4])
    width = 0.8 / n
    for i, (_, row) in enumerate(table.iterrows()):
        job = str(row.get("job", "") or "")
        label = str(row["run_name"]) + (f" #{job}" if job else "")
        cost = float(row[f"{prefix}cost_score"])
        label += f" (cost {cost:.2f})" if np.isfinite(cost) else ""
        offset = (i - (n - 1) / 2) * width
        acc = [100.0 * float(row[f"{prefix}{m}"]) for m, _ in _COMPARISON_LEVELS]
        a1.bar(np.arange(len(acc)) + offset, acc, width, label=label, color=f"C{i % 10}")
        counts = [float(row[f"{prefix}{m}"]) for m, _ in _COMPARISON_COUNTS]
        a2.bar(np.arange(len(counts)) + offset, counts, width, color=f"C{i % 10}")
    a1.set_xticks(range(len(_COMPARISON_LEVELS)), [t for _, t in _COMPARISON_LEVELS])
    a1.set_ylabel("Match [%]")
    a1.set_ylim(0, 100)
    a1.set_title(f"accuracy per decision level ({prefix.rstrip('_')})")
    a2.set_xticks(range(len(_COMPARISON_COUNTS)), [t for _, t in _COMPARISON_COUNTS])
    a2.set_ylabel("count")
    a2.yaxis.set_major_locator(MaxNLocator(integer=True))
    a2.set_title("errors: Underest. (missed fault), Overest. (false alarm)")
    for ax in (a1, a2):
        ax.grid(axis="y", alpha=0.3)
    fig.legend(loc="outside lower center", ncols=min(n, 4), fontsize=8)
    return fig
