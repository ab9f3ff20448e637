"""The apps' shared ending: a score report into files, into the MLflow run, onto the console.

``damperml-train``, ``-evaluate`` and ``-detect`` end alike (:func:`publish_report`): report
files in the output directory, the scoring logged to the run, the Tab. 7-9 table printed;
the damper localisation likewise (:func:`publish_localisation`).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from damperml.io import atomic_write_text
from damperml.tracking.reports import markdown_table, write_report_files
from damperml.tracking.runs import MLflowRun

__all__ = ["PublishedReport", "publish_localisation", "publish_report", "report_output_dir"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PublishedReport:
    """Where :func:`publish_report` put a score report.

    Attributes
    ----------
    output_dir : Path or None
        Directory of the report files; None when none was written (no directory given and no
        Hydra job running).
    files : list of Path
        The files written there.
    run_id : str or None
        The MLflow run the report was logged to; None when not logged.
    """

    output_dir: Path | None
    files: list[Path]
    run_id: str | None


def report_output_dir(output_dir: str | os.PathLike | None = None) -> Path | None:
    """``output_dir`` when set, else the running Hydra job's output directory, else None."""
    if output_dir:
        return Path(str(output_dir))
    from hydra.core.hydra_config import HydraConfig

    if HydraConfig.initialized():
        return Path(HydraConfig.get().runtime.output_dir)
    return None


def publish_report(
    report,
    *,
    title: str,
    stem: str,
    run: MLflowRun | None = None,
    prefix: str = "test_",
    artifact_dir: str = "scoring",
    output_dir: str | os.PathLike | None = None,
    history: Sequence[Mapping] | None = None,
    tables: Mapping[str, pd.DataFrame] | None = None,
) -> PublishedReport:
    """The shared ending of ``damperml-train``, ``-evaluate`` and ``-detect``.

    1. Report files into :func:`report_output_dir` ``(output_dir)``: those of
       :func:`write_report_files` (``<stem>_table.csv`` ... ``<stem>_metrics.json``, the
       files ``dvc.yaml`` tracks) and one ``<stem>_<name>.csv`` per extra table.
    2. With ``run``: the report's metrics (``prefix``) and artifacts under ``artifact_dir``
       (:meth:`MLflowRun.log_report`, learning curves from ``history``) and each extra table
       as ``<artifact_dir>/<name>.csv``.
    3. The Tab. 7-9 table printed under ``title``, with where it went.

    Parameters
    ----------
    report : damperml.scoring.ScoreReport
    title : str
        What was scored on what, e.g. ``"mlp1 on study-v1 (test, 16 samples)"``.
    stem : str
        File name stem in the output directory (``test``, ``evaluation``, ``coach_observer``).
    run : MLflowRun, optional
        An active run to log to; None logs nothing.
    prefix : str
        Metric name prefix in the run (``test_``, ``eval_``).
    artifact_dir : str
        Artifact directory of the report in the run.
    output_dir : path-like, optional
        Where the files go; default the Hydra job's output directory (none outside a job).
    history : sequence of mapping, optional
        Per-epoch metrics for the learning-curve plot (training).
    tables : mapping of str to DataFrame, optional
        Extra tables to write and log, e.g. ``{"assessments": per-run table}``.

    Returns
    -------
    PublishedReport
    """
    tables = dict(tables or {})
    out_dir = report_output_dir(output_dir)
    files: list[Path] = []
    if out_dir is not None:
        files = write_report_files(report, out_dir, stem=stem)
        for name, frame in tables.items():
            path = out_dir / f"{stem}_{name}.csv"
            atomic_write_text(path, frame.to_csv(index=False))
            files.append(path)
    run_id = None
    if run is not None:
        run.log_report(report, prefix=prefix, history=history, artifact_dir=artifact_dir)
        for name, frame in tables.items():
            run.log_text(frame.to_csv(index=False), f"{artifact_dir}/{name}.csv")
        run_id = run.run_id
    where = [f"written to {out_dir}" if out_dir is not None else "no report files written "
             "(no output directory outside a Hydra job)"]
    if run_id:
        where.append(f"MLflow run {run_id}")
    print(f"\n{title}:\n{report.markdown()}\n{'; '.join(where)}")
    return PublishedReport(output_dir=out_dir, files=files, run_id=run_id)


def publish_localisation(table: pd.DataFrame, location_proba, scoring_cfg: Mapping | None = None,
                         *, run: MLflowRun | None = None, prefix: str = "",
                         output_dir: str | os.PathLike | None = None) -> tuple[pd.DataFrame, dict]:
    """Score which dampers are degraded and log it like a report.

    One place for every family: a classifier's second output (``damperml-train``,
    ``damperml-evaluate``) and the Kalman-filter bank's posterior (``damperml-detect``).

    Parameters
    ----------
    table : pandas.DataFrame
        One row per assessment with ``fault_1L .. fault_4R`` and the passage columns.
    location_proba : array_like, shape (N, 8)
        Probability that each damper is degraded.
    scoring_cfg : mapping, optional
        The ``scoring`` group: passages are grouped by ``multi_section.group_by``
        (default ``run_id``), as for the category.
    run : MLflowRun, optional
        Logs the metrics with ``prefix`` (``test_location_passage_accuracy`` ...) and the
        per-damper table as ``localisation/<prefix>per_damper.csv`` and ``.md``.
    prefix : str
    output_dir : path-like, optional
        Also writes ``<prefix>localisation.csv`` there.

    Returns
    -------
    (per_damper, metrics)
        Of :func:`damperml.scoring.score_localisation`.
    """
    from damperml import scoring

    multi = dict((scoring_cfg or {}).get("multi_section") or {})
    group_by = list(multi.get("group_by") or ["run_id"])
    per_damper, metrics = scoring.score_localisation(table, location_proba, group_by)
    if run is not None:
        run.log_metrics(metrics, prefix=prefix)
        run.log_text(per_damper.to_csv(index=False), f"localisation/{prefix}per_damper.csv")
        run.log_text(markdown_table(per_damper), f"localisation/{prefix}per_damper.md")
    if output_dir is not None:
        atomic_write_text(Path(output_dir) / f"{prefix}localisation.csv",
                          per_damper.to_csv(index=False))
    log.info("localisation (%s): %.1f %% of damper flags right per passage, %.1f %% of "
             "passages with all eight right", prefix.rstrip("_") or "all",
             100 * metrics["location_passage_accuracy"], 100 * metrics["location_passage_exact"])
    return per_damper, metrics
