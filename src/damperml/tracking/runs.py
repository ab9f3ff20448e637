"""One MLflow run per job of ``damperml-train``, ``-evaluate`` and ``-detect``, and its failure.

:class:`MLflowRun`: the resolved config flattened into params, dataset version and hash, git
commit, per-epoch metrics, final metrics, artifacts, the features config of the model (logged
and registered by the classifier, :mod:`damperml.ml.models`). Inside a multirun the run nests
under the sweep's parent run (:func:`parent_run_id`, set up by
:class:`damperml.tracking.sweeps.MLflowSweepCallback`). A run that raises (NaN loss, bad
config value, Ctrl-C) ends FAILED with tag :data:`FAILURE_TAG`.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import tempfile
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Self

import numpy as np
from omegaconf import DictConfig

from damperml.tracking.provenance import flatten_config, git_commit, resolved_yaml
from damperml.tracking.registry import (
    FEATURES_CONFIG_ARTIFACT,
    FEATURES_CONFIG_HASH_TAG,
    MODEL_URI_TAG,
    features_config_hash,
    registered_model_name,
    version_tags,
)
from damperml.tracking.reports import plot_learning_curves, write_report_files
from damperml.tracking.store import get_or_create_experiment, tracking_uri, with_retry

__all__ = [
    "ENV_PARENT_RUN",
    "FAILURE_TAG",
    "METRICS_PER_BATCH",
    "PARENT_RUN_FILE",
    "MLflowRun",
    "optional_mlflow_run",
    "parent_run_id",
]

log = logging.getLogger(__name__)

ENV_PARENT_RUN = "DAMPERML_MLFLOW_PARENT_RUN_ID"
"""Environment variable through which a multirun passes its parent run id to the jobs."""
PARENT_RUN_FILE = "mlflow_parent_run_id.txt"
"""File in the Hydra sweep directory holding the parent run id (fallback to the variable)."""
FAILURE_TAG = "failure_reason"
"""Tag holding ``"<ExceptionType>: <message>"`` of a run that ended FAILED."""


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
        or an interrupt (SIGTERM landing inside the write) leaves it buffered for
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
