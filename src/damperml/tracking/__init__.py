"""MLflow tracking of training, evaluation and detection runs, and Hydra multirun parent runs.

One concept per module (see docs/models.md); every public name is re-exported here, so
``from damperml.tracking import MLflowRun`` and ``damperml.tracking.MLflowRun`` work as before:

* :mod:`~damperml.tracking.store`: ``tracking.uri`` (default ``sqlite:///<repo>/mlflow.db``,
  absolute so every Hydra job agrees); the environment variable ``MLFLOW_TRACKING_URI``
  overrides it. Artifacts of new experiments go to ``tracking.artifact_location`` (default
  ``<repo>/mlartifacts``).
* :mod:`~damperml.tracking.provenance`: the resolved config flattened into params, and the git
  commit, that every run records.
* :mod:`~damperml.tracking.runs`: one MLflow run per job of ``damperml-train``, ``-evaluate``
  and ``-detect`` (:class:`MLflowRun`): the resolved config flattened into params, dataset
  version and hash, git commit, per-epoch metrics, final metrics, artifacts, the model (logged
  and registered by the classifier, :mod:`damperml.ml.models`). A run that raises (NaN loss,
  bad config value, Ctrl-C) ends FAILED with tag ``failure_reason``.
* :mod:`~damperml.tracking.publish`: the three apps end alike (:func:`publish_report`): report
  files in the output directory, the scoring logged to the run, the Tab. 7-9 table printed.
* :mod:`~damperml.tracking.sweeps`: a multirun (``damperml-train -m ...``) gets a parent run
  created before the sweep by :class:`MLflowSweepCallback` (registered in
  ``conf/hydra/default.yaml``), so parallel joblib jobs never race to create the experiment
  in SQLite; each job finds the parent's id in the environment (or a file in the sweep dir)
  and nests under it. At the end the parent logs the children side by side
  (:func:`log_children_comparison`).
* :mod:`~damperml.tracking.reports`: every family (torch, scikit-learn, the Kalman-filter
  bank) logs the same metric names for the same meaning: ``test_<name>`` for each
  :data:`damperml.scoring.HEADLINE_METRICS` (:func:`comparison_metrics`), so the UI compares
  them in one table; the tables and plots of score reports and of runs side by side.
* :mod:`~damperml.tracking.registry`: a trained model carries the features config it was
  trained on (the dataset manifest's ``features_config``): artifact
  :data:`FEATURES_CONFIG_ARTIFACT` of its run, and tags of its registered versions
  (:meth:`MLflowRun.log_model_features`); :func:`resolve_model` reads it back with the model's
  name, version and source run for ``damperml-evaluate``. The model registry:
  :func:`register_champion` registers the best training runs by validation as
  ``damperml-diagnosis`` with aliases ``champion`` and ``challenger``; :func:`promote` moves
  ``champion`` to the challenger.
* :mod:`~damperml.tracking.cli` (:func:`main`): the registry from a shell::

      python -m damperml.tracking register-best --experiment damperml-diagnosis
      python -m damperml.tracking register <run id> --alias challenger
      python -m damperml.tracking promote                 # challenger becomes champion

A module imports only modules listed before it (no cycle): ``store``, ``provenance``,
``reports``, ``registry``, ``runs``, ``sweeps``, ``publish``, ``cli``.
"""

import os

os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")

from damperml.tracking.cli import main
from damperml.tracking.provenance import (
    MAX_PARAM_LENGTH,
    flatten_config,
    git_commit,
    resolved_yaml,
)
from damperml.tracking.publish import (
    PublishedReport,
    publish_localisation,
    publish_report,
    report_output_dir,
)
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
from damperml.tracking.runs import (
    ENV_PARENT_RUN,
    FAILURE_TAG,
    METRICS_PER_BATCH,
    PARENT_RUN_FILE,
    MLflowRun,
    optional_mlflow_run,
    parent_run_id,
)
from damperml.tracking.store import (
    TrackingUnavailableError,
    check_tracking_uri,
    get_or_create_experiment,
    sqlite_schema_lock,
    tracking_uri,
    with_retry,
)
from damperml.tracking.sweeps import (
    COMPARISON_ARTIFACTS,
    MLflowSweepCallback,
    log_children_comparison,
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
    "METRICS_PER_BATCH",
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

