"""MLflow tracking of training, evaluation and detection runs, and Hydra multirun parent runs.

Layout (see docs/models.md):

* store: ``tracking.uri`` (default ``sqlite:///<repo>/mlflow.db``, absolute so every Hydra job
  agrees); the environment variable ``MLFLOW_TRACKING_URI`` overrides it. Artifacts of new
  experiments go to ``tracking.artifact_location`` (default ``<repo>/mlartifacts``).
* one MLflow run per job of ``damperml-train``, ``-evaluate`` and ``-detect``
  (:class:`MLflowRun`): the resolved config flattened into params, dataset version and hash,
  git commit, per-epoch metrics, final metrics, artifacts, the model (logged and registered by
  the classifier, :mod:`damperml.ml.models`).
* the three apps end alike (:func:`publish_report`): report files in the output directory,
  the scoring logged to the run, the Tab. 7-9 table printed.
* a multirun (``damperml-train -m ...``) gets a parent run created before the sweep by
  :class:`MLflowSweepCallback` (registered in ``conf/hydra/default.yaml``), so parallel
  joblib jobs never race to create the experiment in SQLite; each job finds the parent's id
  in the environment (or a file in the sweep dir) and nests under it. At the end the parent
  logs the children side by side (:func:`log_children_comparison`).
* every family (torch, scikit-learn, the Kalman-filter bank) logs the same metric names for
  the same meaning: ``test_<name>`` for each :data:`damperml.scoring.HEADLINE_METRICS`
  (:func:`comparison_metrics`), so the UI compares them in one table.
* a run that raises (NaN loss, bad config value, Ctrl-C) ends FAILED with tag
  ``failure_reason``.
* a trained model carries the features config it was trained on (the dataset manifest's
  ``features_config``): artifact :data:`FEATURES_CONFIG_ARTIFACT` of its run, and tags of its
  registered versions (:meth:`MLflowRun.log_model_features`); :func:`resolve_model` reads it
  back with the model's name, version and source run for ``damperml-evaluate``.
* the model registry: :func:`register_champion` registers the best training runs by
  validation as ``damperml-diagnosis`` with aliases ``champion`` and ``challenger``;
  :func:`promote` moves ``champion`` to the challenger. From a shell::

      python -m damperml.tracking register-best --experiment damperml-diagnosis
      python -m damperml.tracking register <run id> --alias challenger
      python -m damperml.tracking promote                 # challenger becomes champion
"""

from __future__ import annotations

import argparse
import atexit
import contextlib
import json
import logging
import os
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Self

from damperml.io import atomic_savefig, atomic_write_text

os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")

import numpy as np
import pandas as pd
from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from damperml.tracking.provenance import MAX_PARAM_LENGTH, flatten_config, git_commit, resolved_yaml
from damperml.tracking.registry import (
    CHALLENGER,
    CHAMPION,
    DIAGNOSIS_MODEL_NAME,
    FEATURES_CONFIG_ARTIFACT,
    FEATURES_CONFIG_HASH_TAG,
    FEATURES_CONFIG_TAG,
    MODEL_URI_TAG,
    PREVIOUS_CHAMPION,
    VALIDATION_ORDER,
    ResolvedModel,
    features_config_hash,
    promote,
    rank_training_runs,
    register_champion,
    register_model_version,
    registered_model_name,
    resolve_model,
    version_tags,
)
from damperml.tracking.reports import (
    COMPARISON_PREFIX,
    comparison_metrics,
    comparison_table,
    markdown_table,
    model_comparison_figure,
    plot_confusion,
    plot_learning_curves,
    write_report_files,
)
from damperml.tracking.store import (
    TrackingUnavailableError,
    check_tracking_uri,
    get_or_create_experiment,
    sqlite_schema_lock,
    tracking_uri,
    with_retry,
)

__all__ = [
    "CHALLENGER",
    "CHAMPION",
    "COMPARISON_ARTIFACTS",
    "COMPARISON_PREFIX",
    "DIAGNOSIS_MODEL_NAME",
    "ENV_PARENT_RUN",
    "FAILURE_TAG",
    "FEATURES_CONFIG_ARTIFACT",
    "FEATURES_CONFIG_HASH_TAG",
    "FEATURES_CONFIG_TAG",
    "MAX_PARAM_LENGTH",
    "MODEL_URI_TAG",
    "PARENT_RUN_FILE",
    "PREVIOUS_CHAMPION",
    "VALIDATION_ORDER",
    "MLflowRun",
    "MLflowSweepCallback",
    "PublishedReport",
    "ResolvedModel",
    "TrackingUnavailableError",
    "check_tracking_uri",
    "comparison_metrics",
    "comparison_table",
    "features_config_hash",
    "flatten_config",
    "get_or_create_experiment",
    "git_commit",
    "log_children_comparison",
    "main",
    "markdown_table",
    "model_comparison_figure",
    "optional_mlflow_run",
    "parent_run_id",
    "plot_confusion",
    "plot_learning_curves",
    "publish_localisation",
    "promote",
    "publish_report",
    "rank_training_runs",
    "register_champion",
    "register_model_version",
    "registered_model_name",
    "report_output_dir",
    "resolve_model",
    "resolved_yaml",
    "sqlite_schema_lock",
    "tracking_uri",
    "with_retry",
    "write_report_files",
]

log = logging.getLogger(__name__)

ENV_PARENT_RUN = "DAMPERML_MLFLOW_PARENT_RUN_ID"
"""Environment variable through which a multirun passes its parent run id to the jobs."""
PARENT_RUN_FILE = "mlflow_parent_run_id.txt"
"""File in the Hydra sweep directory holding the parent run id (fallback to the variable)."""
FAILURE_TAG = "failure_reason"
"""Tag holding ``"<ExceptionType>: <message>"`` of a run that ended FAILED."""


# --------------------------------------------------------------------------- parent runs


def parent_run_id() -> str | None:
    """The multirun parent run id for this job: env variable, else the sweep-dir file."""
    rid = os.environ.get(ENV_PARENT_RUN)
    if rid:
        return rid
    try:
        from hydra.core.hydra_config import HydraConfig

        hc = HydraConfig.get()
        if str(hc.mode) == "RunMode.MULTIRUN":
            f = Path(hc.sweep.dir) / PARENT_RUN_FILE
            if f.is_file():
                return f.read_text().strip() or None
    except (ValueError, AttributeError, OSError):
        pass
    return None


def _hydra_job_tags() -> dict[str, str]:
    """Job number and overrides of the running Hydra job (tell sibling runs apart)."""
    try:
        from hydra.core.hydra_config import HydraConfig

        job = HydraConfig.get().job
        return {
            "hydra.job.num": str(job.num),
            "hydra.job.override_dirname": str(job.override_dirname)[:5000],
        }
    except Exception:  # noqa: BLE001 - not inside a Hydra job
        return {}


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


# --------------------------------------------------------------------------- runs


METRICS_PER_BATCH = 1000
"""Most metrics one ``log_batch`` call may carry (MLflow's limit per request)."""


class MLflowRun:
    """Context manager: one MLflow run for one job (training, evaluation or detection).

    On entry: sets the store, gets or creates the experiment (or uses the multirun parent's),
    starts the run nested under the parent if there is one, logs the flattened resolved
    config as params and the git commit as a tag. On exit: flushes buffered metrics and ends
    the run FINISHED, or FAILED with tag ``failure_reason`` if the block raised (including
    KeyboardInterrupt), re-raising the exception.

    Parameters
    ----------
    cfg : DictConfig
        The root config (``tracking``, ``paths`` groups).
    run_name : str
    tags : mapping, optional
        Extra run tags.
    flush_every : int
        Buffer per-epoch metrics and write them in batches of this many epochs (fewer SQLite
        writes while parallel jobs share the store).
    """

    def __init__(
        self,
        cfg: DictConfig,
        run_name: str,
        tags: Mapping[str, str] | None = None,
        flush_every: int | None = None,
    ) -> None:
        self.cfg = cfg
        self.uri = tracking_uri(cfg)
        self.run_name = run_name
        self.tags = dict(tags or {})
        tcfg = cfg.get("tracking") or {}
        self.flush_every = int(flush_every or tcfg.get("metrics_flush_every", 25))
        self._buffer: list = []
        self.run_id: str | None = None
        self.experiment_id: str | None = None

    # -- lifecycle
    def __enter__(self) -> Self:
        import mlflow
        from mlflow.tracking import MlflowClient

        mlflow.set_tracking_uri(self.uri)
        tcfg = self.cfg.tracking
        parent = parent_run_id()
        client = MlflowClient(self.uri)
        if parent:
            self.experiment_id = with_retry(lambda: client.get_run(parent)).info.experiment_id
            self.tags["mlflow.parentRunId"] = parent
            self.tags.update(_hydra_job_tags())
        else:
            self.experiment_id = get_or_create_experiment(
                self.uri, str(tcfg.experiment_name), tcfg.get("artifact_location")
            )
        commit = git_commit()
        if commit:
            self.tags["git_commit"] = commit
            self.tags["mlflow.source.git.commit"] = commit
        run = with_retry(
            lambda: mlflow.start_run(
                experiment_id=self.experiment_id, run_name=self.run_name, tags=self.tags
            )
        )
        self.run_id = run.info.run_id
        try:
            params = flatten_config(self.cfg)
            with_retry(lambda: mlflow.log_params(params))
            self.log_text(resolved_yaml(self.cfg), "config/resolved_config.yaml")
        except BaseException as exc:
            self._end_failed(exc)
            raise
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        import mlflow

        if exc is None:
            try:
                self.flush()
                with_retry(lambda: mlflow.end_run("FINISHED"))
            except BaseException as err:
                self._end_failed(err)
                raise
        else:
            self._end_failed(exc)
        return False

    def _end_failed(self, exc: BaseException) -> None:
        import mlflow

        reason = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
        if isinstance(exc, KeyboardInterrupt):
            # a signal's Interrupted says which signal (SIGTERM from timeout, SLURM, docker)
            reason = f"KeyboardInterrupt: {exc}" if str(exc) else "KeyboardInterrupt: interrupted by the user"
        try:
            self.flush()
        except Exception as err:  # noqa: BLE001 - the original failure is what gets reported
            log.warning("could not write buffered metrics of MLflow run %s: %s", self.run_id, err)
        try:
            with_retry(lambda: mlflow.set_tag(FAILURE_TAG, reason[:5000]))
            with_retry(lambda: mlflow.end_run("FAILED"))
        except Exception as err:  # noqa: BLE001
            log.warning("could not mark MLflow run %s FAILED: %s", self.run_id, err)
        log.error("MLflow run %s FAILED: %s", self.run_id, reason)

    # -- logging
    def log_epoch(self, epoch: int, metrics: Mapping[str, float]) -> None:
        """Buffer one epoch's metrics (step = epoch); written every ``flush_every`` epochs."""
        from mlflow.entities import Metric

        ts = int(time.time() * 1000)
        self._buffer += [Metric(k, float(v), ts, int(epoch)) for k, v in metrics.items()]
        if epoch % self.flush_every == 0:
            self.flush()

    def flush(self) -> None:
        """Write buffered metrics, in batches of at most :data:`METRICS_PER_BATCH`.

        A metric leaves the buffer only after the write that holds it returned, so an error
        or an interrupt (SIGTERM landing inside the write, issue 10) leaves it buffered for
        the next flush, the one at the run's end included. Writing a metric twice (the write
        committed, then the interrupt came) is harmless: the store keeps one row per key,
        step, timestamp and value.
        """
        if self.run_id is None:
            return
        from mlflow.tracking import MlflowClient

        while self._buffer:
            batch = self._buffer[:METRICS_PER_BATCH]
            with_retry(lambda: MlflowClient(self.uri).log_batch(self.run_id, metrics=batch))
            del self._buffer[:len(batch)]

    def log_metrics(self, metrics: Mapping[str, float], prefix: str = "") -> None:
        """Log final metrics (NaN values are skipped)."""
        import mlflow

        clean = {
            f"{prefix}{k}": float(v)
            for k, v in metrics.items()
            if v is not None and np.isfinite(float(v))
        }
        with_retry(lambda: mlflow.log_metrics(clean))

    def log_dataset(self, ds, splits: Mapping[str, Any]) -> None:
        """Tag the dataset version, hash and campaigns, and log the size of each subset."""
        import mlflow

        tags = {"dataset.version": str(ds.version), "dataset.content_hash": str(ds.content_hash)}
        if "campaign" in ds.table:
            tags["dataset.campaigns"] = ",".join(sorted(set(ds.table["campaign"].astype(str))))
        with_retry(lambda: mlflow.set_tags(tags))
        with_retry(
            lambda: mlflow.log_params(
                {"dataset.version": str(ds.version), "dataset.content_hash": str(ds.content_hash)}
            )
        )
        self.log_metrics({f"n_{name}": len(sub) for name, sub in splits.items()})

    def log_report(
        self,
        report,
        prefix: str,
        history: Sequence[Mapping] | None = None,
        artifact_dir: str = "scoring",
    ) -> None:
        """Log a :class:`damperml.scoring.ScoreReport`: metrics and table/plot artifacts."""
        import mlflow

        self.log_metrics(report.metrics, prefix=prefix)
        with tempfile.TemporaryDirectory() as tmp:
            write_report_files(report, Path(tmp), stem=prefix.rstrip("_") or "scoring")
            if history:
                plot_learning_curves(history, Path(tmp) / "learning_curves.png")
            with_retry(lambda: mlflow.log_artifacts(tmp, artifact_path=artifact_dir))

    def log_text(self, text: str, artifact_file: str) -> None:
        """Log ``text`` as the artifact ``artifact_file`` (a path inside the run)."""
        import mlflow

        with_retry(lambda: mlflow.log_text(text, artifact_file))

    def log_model_features(self, features_config: Mapping | None, model_info=None,
                           dataset=None) -> None:
        """Record with the model the features config it was trained on.

        Logs artifact :data:`FEATURES_CONFIG_ARTIFACT` (the config as JSON), run tags
        :data:`FEATURES_CONFIG_HASH_TAG` and :data:`MODEL_URI_TAG`, and, when the model was
        registered, the same config on the model version (tags :data:`FEATURES_CONFIG_TAG`,
        :data:`FEATURES_CONFIG_HASH_TAG`, ``dataset.version``, ``dataset.content_hash``).

        Parameters
        ----------
        features_config : mapping or None
            The dataset manifest's ``features_config``; None (a dataset without one) logs
            nothing.
        model_info : mlflow.models.model.ModelInfo, optional
            What ``log_model`` returned.
        dataset : FeatureDataset, optional
            The training dataset (its version and content hash go to the model version).
        """
        import mlflow
        from mlflow.tracking import MlflowClient

        if features_config is None:
            return
        text = json.dumps(features_config, indent=2, sort_keys=True) + "\n"
        self.log_text(text, FEATURES_CONFIG_ARTIFACT)
        digest = features_config_hash(features_config)
        run_tags = {FEATURES_CONFIG_HASH_TAG: digest}
        if model_info is not None:
            run_tags[MODEL_URI_TAG] = str(model_info.model_uri)
        with_retry(lambda: mlflow.set_tags(run_tags))
        version = getattr(model_info, "registered_model_version", None)
        if version is None:
            return
        name = registered_model_name(self.cfg)
        tags = version_tags(features_config, dataset)
        client = MlflowClient(self.uri)
        for key, value in tags.items():
            with_retry(lambda k=key, v=value: client.set_model_version_tag(name, str(version), k, v))
        # tracking.registered_model_alias: later steps name this version by alias (the DVC
        # evaluate stage: models:/damperml-<model>@dvc), never by `latest`
        alias = (self.cfg.get("tracking") or {}).get("registered_model_alias")
        if alias:
            with_retry(lambda: client.set_registered_model_alias(name, str(alias), str(version)))


def optional_mlflow_run(
    enabled: bool, cfg: DictConfig, run_name: str, tags: Mapping[str, str] | None = None
) -> MLflowRun | contextlib.nullcontext:
    """An :class:`MLflowRun` when ``enabled``, else a context that yields None.

    For apps whose MLflow logging is a config switch (``evaluate.log_to_mlflow``,
    ``coach_observer.mlflow.log``): ``with optional_mlflow_run(...) as run:`` and pass ``run``
    (possibly None) to :func:`publish_report`.
    """
    if enabled:
        return MLflowRun(cfg, run_name=run_name, tags=tags)
    return contextlib.nullcontext(None)


# --------------------------------------------------------------------------- the apps' ending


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
    """Score which dampers are degraded (issue 9, section 7) and log it like a report.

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


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m damperml.tracking``: register models and move their aliases.

    Subcommands (tracking store ``--tracking-uri``, default ``MLFLOW_TRACKING_URI`` or
    ``sqlite:///<cwd>/mlflow.db``, the project's store when run from its root):

    * ``register-best --experiment E [--experiment F] [--name N] [--parent RUN_ID]
      [--dataset VERSION] [--alias A ...]``: the best training runs by validation become
      ``champion`` and ``challenger``, or the given aliases in rank order (``--alias
      challenger``: the best run of a retraining becomes the challenger, the champion stays)
      (:func:`register_champion`);
    * ``register RUN_ID_OR_URI [--name N] [--alias A ...]`` (:func:`register_model_version`);
    * ``promote [--name N] [--from challenger] [--to champion]`` (:func:`promote`).
    """
    parser = argparse.ArgumentParser(prog="python -m damperml.tracking",
                                     description="damperml model registry helpers")
    parser.add_argument("--tracking-uri", default=None)
    sub = parser.add_subparsers(dest="command", required=True)
    best = sub.add_parser("register-best", help="register the best runs by validation")
    best.add_argument("--experiment", action="append", required=True)
    best.add_argument("--name", default=DIAGNOSIS_MODEL_NAME)
    best.add_argument("--parent", default=None, help="only the jobs of this multirun parent")
    best.add_argument("--dataset", default=None,
                      help="only the runs trained on this dataset version (features.version)")
    best.add_argument("--alias", action="append", default=None,
                      help="aliases in rank order (default: champion, challenger); "
                           "--alias challenger registers only the best run, as challenger")
    reg = sub.add_parser("register", help="register one run's model")
    reg.add_argument("model", help="run id, runs:/<run id>/model or models:/...")
    reg.add_argument("--name", default=DIAGNOSIS_MODEL_NAME)
    reg.add_argument("--alias", action="append", default=[])
    pro = sub.add_parser("promote", help="move an alias (challenger -> champion)")
    pro.add_argument("--name", default=DIAGNOSIS_MODEL_NAME)
    pro.add_argument("--from", dest="from_alias", default=CHALLENGER)
    pro.add_argument("--to", dest="to_alias", default=CHAMPION)
    args = parser.parse_args(argv)
    # an explicit option wins over MLFLOW_TRACKING_URI, which wins over the default store
    uri = args.tracking_uri or tracking_uri(OmegaConf.create(
        {"tracking": {"uri": f"sqlite:///{os.path.abspath('mlflow.db')}"}}))
    check_tracking_uri(uri)
    try:
        return _command(args, uri)
    except ValueError as exc:  # a bad name or a refused choice: the reason, not a traceback
        print(f"python -m damperml.tracking {args.command}: {exc}", file=sys.stderr)
        return 2


def _command(args: argparse.Namespace, uri: str) -> int:
    """Run one parsed subcommand of :func:`main`."""
    if args.command == "register-best":
        out = register_champion(args.experiment, name=args.name, uri=uri,
                                parent_run_id=args.parent, dataset=args.dataset,
                                aliases=args.alias or (CHAMPION, CHALLENGER))
        for alias, mv in out.items():
            print(f"models:/{args.name}@{alias} -> version {mv.version} (run {mv.run_id})")
    elif args.command == "register":
        mv = register_model_version(args.model, args.name, aliases=args.alias, uri=uri)
        print(f"models:/{args.name}/{mv.version} (run {mv.run_id})"
              + "".join(f", @{a}" for a in args.alias))
    else:
        mv = promote(args.name, uri=uri, from_alias=args.from_alias, to_alias=args.to_alias)
        print(f"models:/{args.name}@{args.to_alias} -> version {mv.version} (run {mv.run_id})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
