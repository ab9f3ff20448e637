"""Hydra multiruns: one MLflow parent run per sweep, its jobs' runs nested under it.

A multirun (``damperml-train -m ...``) gets a parent run created before the sweep by
:class:`MLflowSweepCallback` (registered in ``conf/hydra/default.yaml``), so parallel joblib
jobs never race to create the experiment in SQLite; each job finds the parent's id in the
environment (or a file in the sweep dir) and nests under it
(:func:`damperml.tracking.runs.parent_run_id`). At the end the parent logs the children side
by side (:func:`log_children_comparison`).
"""

from __future__ import annotations

import atexit
import logging
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd
from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from damperml.io import atomic_savefig, atomic_write_text
from damperml.tracking.provenance import git_commit
from damperml.tracking.reports import (
    COMPARISON_PREFIX,
    comparison_table,
    markdown_table,
    model_comparison_figure,
)
from damperml.tracking.runs import ENV_PARENT_RUN, FAILURE_TAG, PARENT_RUN_FILE
from damperml.tracking.store import (
    check_tracking_uri,
    get_or_create_experiment,
    tracking_uri,
    with_retry,
)

__all__ = ["COMPARISON_ARTIFACTS", "MLflowSweepCallback", "log_children_comparison"]

log = logging.getLogger(__name__)


def _job_name_of(config: DictConfig) -> str | None:
    try:
        return str(config.hydra.job.name)
    except Exception:  # noqa: BLE001
        return None


class MLflowSweepCallback(Callback):
    """Hydra callback: one MLflow parent run per multirun, the jobs nest under it.

    ``on_multirun_start`` (main process, before any job) checks the store, creates the
    experiment and the parent run, and hands the parent id to the jobs through
    :data:`ENV_PARENT_RUN` (inherited by joblib workers) and the file
    :data:`PARENT_RUN_FILE` in the sweep directory. ``on_multirun_end`` logs the comparison of
    the children (:func:`log_children_comparison`: table as CSV and Markdown, bar chart PNG)
    and ends the parent FINISHED, or FAILED when a child failed; if
    the sweep aborts (Hydra re-raises a job's exception), an exit handler ends it FAILED.

    Parameters
    ----------
    job_names : sequence of str
        Hydra job names (the app's module name) that get a parent run; other apps that share
        the config tree (simulate, features) are left alone.
    """

    def __init__(self, job_names: Sequence[str] = ("train",)) -> None:
        self.job_names = tuple(job_names)
        self.run_id: str | None = None
        self.uri: str | None = None

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        if _job_name_of(config) not in self.job_names:
            return
        from mlflow.tracking import MlflowClient

        uri = tracking_uri(config)
        check_tracking_uri(uri)
        tcfg = config.tracking
        exp_id = get_or_create_experiment(
            uri, str(tcfg.experiment_name), tcfg.get("artifact_location")
        )
        client = MlflowClient(uri)
        overrides = list(config.hydra.overrides.task)
        tags = {"damperml.kind": "multirun", "hydra.overrides": " ".join(overrides)[:5000]}
        commit = git_commit()
        if commit:
            tags["git_commit"] = commit
        name = "multirun " + " ".join(overrides)
        run = with_retry(lambda: client.create_run(exp_id, run_name=name[:250], tags=tags))
        self.run_id, self.uri = run.info.run_id, uri
        os.environ[ENV_PARENT_RUN] = self.run_id
        sweep_dir = Path(str(config.hydra.sweep.dir))
        sweep_dir.mkdir(parents=True, exist_ok=True)
        atomic_write_text(sweep_dir / PARENT_RUN_FILE, self.run_id)
        atexit.register(self._finish, aborted=True)
        log.info(
            "MLflow parent run %s in experiment %s (%s)", self.run_id, tcfg.experiment_name, uri
        )

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        self._finish(aborted=False)

    def _finish(self, aborted: bool) -> None:
        if self.run_id is None:
            return
        from mlflow.tracking import MlflowClient

        run_id, self.run_id = self.run_id, None
        os.environ.pop(ENV_PARENT_RUN, None)
        client = MlflowClient(self.uri)
        try:
            table = log_children_comparison(run_id, uri=self.uri)
            n_failed = int((table["status"] != "FINISHED").sum()) if len(table) else 0
            if n_failed or aborted:
                reason = f"{n_failed} of {len(table)} job(s) did not finish"
                client.set_tag(
                    run_id, FAILURE_TAG, reason + (" (sweep aborted)" if aborted else "")
                )
                client.set_terminated(run_id, "FAILED")
            else:
                client.set_terminated(run_id, "FINISHED")
        except Exception as exc:  # noqa: BLE001 - never mask the sweep's own outcome
            log.warning("could not finish MLflow parent run %s: %s", run_id, exc)


COMPARISON_ARTIFACTS: tuple[str, ...] = (
    "multirun/children.csv", "multirun/children.md", "multirun/comparison.png")
"""What :func:`log_children_comparison` logs to a parent run."""
_MARKDOWN_COMPARISON = (
    "passage_accuracy", "passage_n_underest", "passage_n_overest", "section_accuracy",
    "window_accuracy", "cell_accuracy", "underestimated_cells", "overestimated_cells",
    "combined_accuracy", "cost_score",
)


def log_children_comparison(parent_run_id: str, uri: str | None = None) -> pd.DataFrame:
    """Log the comparison of a parent run's children to the parent; return the table.

    Artifacts (:data:`COMPARISON_ARTIFACTS`): ``multirun/children.csv``, the full
    :func:`comparison_table` of the children; ``multirun/children.md``, its readable part
    (run, job, status and the ``test_`` accuracies at each level, Underest./Overest. counts,
    cost score, ``val_final_passage_accuracy``); ``multirun/comparison.png``
    (:func:`model_comparison_figure`). Metrics ``n_children`` and ``n_children_failed``.
    Nothing but the two metrics when there is no child.

    Parameters
    ----------
    parent_run_id : str
        The parent (a Hydra multirun's, or any run whose children carry
        ``mlflow.parentRunId``).
    uri : str, optional
        Tracking store; default MLflow's current one.
    """
    from mlflow.tracking import MlflowClient

    client = MlflowClient(uri)
    exp_id = with_retry(lambda: client.get_run(parent_run_id)).info.experiment_id
    children = with_retry(lambda: client.search_runs(
        [exp_id], filter_string=f"tags.mlflow.parentRunId = '{parent_run_id}'",
        max_results=50000))
    table = comparison_table(sorted(children, key=lambda r: (r.info.start_time, r.info.run_name)))
    if len(table):
        with tempfile.TemporaryDirectory() as tmp:
            table.to_csv(Path(tmp) / "children.csv", index=False)
            readable = ["run_name", "job", "status",
                        *(f"{COMPARISON_PREFIX}{m}" for m in _MARKDOWN_COMPARISON),
                        "val_final_passage_accuracy"]
            (Path(tmp) / "children.md").write_text(markdown_table(table[readable]))
            fig = model_comparison_figure(table)
            atomic_savefig(fig, Path(tmp) / "comparison.png", dpi=110, bbox_inches="tight")
            import matplotlib.pyplot as plt

            plt.close(fig)
            with_retry(lambda: client.log_artifacts(parent_run_id, tmp, artifact_path="multirun"))
    n_failed = int((table["status"] != "FINISHED").sum()) if len(table) else 0
    with_retry(lambda: client.log_metric(parent_run_id, "n_children", len(table)))
    with_retry(lambda: client.log_metric(parent_run_id, "n_children_failed", n_failed))
    return table
