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
import fcntl
import hashlib
import json
import logging
import os
import re
import subprocess
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Self
from urllib.parse import urlparse

from damperml.io import PROJECT_ROOT, atomic_savefig, atomic_write_text, canonical_json

os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")

import numpy as np
import pandas as pd
from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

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
MAX_PARAM_LENGTH = 6000
"""MLflow's limit on the length of a param value [characters]."""
FEATURES_CONFIG_ARTIFACT = "features_config.json"
"""Artifact of a training run: the features config its model was trained on."""
FEATURES_CONFIG_TAG = "damperml.features_config"
"""Tag of a registered model version: that features config as canonical JSON."""
FEATURES_CONFIG_HASH_TAG = "damperml.features_config_hash"
"""Run and model-version tag: sha256 of the features config (:func:`features_config_hash`)."""
MODEL_URI_TAG = "damperml.model_uri"
"""Run tag: the URI of the model the training run logged (what gets registered)."""
DIAGNOSIS_MODEL_NAME = "damperml-diagnosis"
"""Registered model of the diagnosis protocol, with aliases :data:`CHAMPION` and :data:`CHALLENGER`."""
CHAMPION = "champion"
"""Alias of the model version in service."""
CHALLENGER = "challenger"
"""Alias of the next-best model version, promoted with :func:`promote`."""
PREVIOUS_CHAMPION = "previous_champion"
"""Alias of the version that held ``champion`` before it moved (by registering or promoting),
so a retraining or a demo run on the same store never loses the model a depot was using."""
VALIDATION_ORDER: tuple[str, ...] = (
    "val_final_passage_accuracy DESC",
    "val_final_combined_accuracy DESC",
    "val_final_window_accuracy DESC",
    "val_final_cost_score ASC",
)
"""How :func:`rank_training_runs` orders training runs: validation metrics only (the test
subset is never used for a choice), the passage level first, ties broken by the next."""


class TrackingUnavailableError(RuntimeError):
    """The MLflow tracking store cannot be reached or written."""


# --------------------------------------------------------------------------- store


def tracking_uri(cfg: Mapping | None = None) -> str:
    """The tracking URI: ``MLFLOW_TRACKING_URI`` if set, else ``cfg.tracking.uri``.

    Parameters
    ----------
    cfg : mapping, optional
        The root config (with a ``tracking`` group).

    Raises
    ------
    ValueError
        Neither the variable nor ``tracking.uri`` is set, or a relative sqlite path.
    """
    uri = os.environ.get("MLFLOW_TRACKING_URI")
    if not uri and cfg is not None:
        uri = (cfg.get("tracking") or {}).get("uri")
    if not uri:
        raise ValueError("tracking.uri is not set and MLFLOW_TRACKING_URI is empty")
    uri = str(uri)
    if uri.startswith("sqlite:///") and not uri.startswith("sqlite:////"):
        # paths.root_dir is "." by default (machine-independent params.yaml for DVC): make the
        # store absolute against the working directory, which Hydra 1.3 jobs all share
        uri = "sqlite:///" + os.path.abspath(uri[len("sqlite:///"):])
    if uri.startswith("sqlite:") and not uri.startswith("sqlite:////"):
        raise ValueError(
            f"tracking uri = {uri!r}: use an absolute sqlite path (sqlite:////abs/path.db), "
            "so all Hydra jobs write the same store"
        )
    return uri


def check_tracking_uri(uri: str, timeout_s: float = 5.0) -> None:
    """Fail early and clearly if the tracking store cannot be used.

    ``sqlite``: the directory must exist (or be creatable) and be writable, and the database
    opens. Opening creates or migrates its tables: that is done under an exclusive lock on
    ``<db>.lock`` (:func:`sqlite_schema_lock`), so jobs started together on a fresh store do
    not race on the schema (``duplicate column name``) and each finds it complete.
    ``http(s)``: the server answers within ``timeout_s`` without retries. Other stores: one
    query.

    Raises
    ------
    TrackingUnavailableError
        Naming the URI and the reason.
    """
    from mlflow.tracking import MlflowClient

    scheme = urlparse(uri).scheme
    if scheme == "sqlite":
        path = Path(uri[len("sqlite:///") :])
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise TrackingUnavailableError(
                f"MLflow tracking uri {uri!r}: cannot create directory {path.parent}: {exc}"
            ) from None
        if not os.access(path.parent, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
            raise TrackingUnavailableError(f"MLflow tracking uri {uri!r}: {path} is not writable")
    saved = {
        k: os.environ.get(k)
        for k in ("MLFLOW_HTTP_REQUEST_MAX_RETRIES", "MLFLOW_HTTP_REQUEST_TIMEOUT")
    }
    os.environ["MLFLOW_HTTP_REQUEST_MAX_RETRIES"] = "0"
    os.environ["MLFLOW_HTTP_REQUEST_TIMEOUT"] = str(int(max(1, timeout_s)))
    try:
        with sqlite_schema_lock(uri):
            with_retry(lambda: MlflowClient(uri).search_experiments(max_results=1))
    except Exception as exc:  # noqa: BLE001 - any failure here means "unusable store"
        first_line = str(exc).splitlines()[0] if str(exc) else ""
        if scheme == "sqlite":  # a local file: nothing to start, the file itself is the problem
            raise TrackingUnavailableError(
                f"MLflow tracking uri {uri!r}: the SQLite store cannot be opened "
                f"({type(exc).__name__}: {first_line}); check the file or use a new path"
            ) from None
        raise TrackingUnavailableError(
            f"MLflow tracking uri {uri!r} is unreachable ({type(exc).__name__}: "
            f"{first_line}); start the server, fix tracking.uri or set MLFLOW_TRACKING_URI"
        ) from None
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@contextlib.contextmanager
def sqlite_schema_lock(uri: str) -> Any:
    """Hold an exclusive lock on ``<db>.lock`` beside a SQLite store (no-op for other stores).

    MLflow creates and migrates a SQLite store's tables when a process first opens it; two
    processes doing so at once fail (``duplicate column name: step``). Whoever opens the store
    first does it under this lock; the others wait, then find the tables in place.
    """
    if urlparse(uri).scheme != "sqlite":
        yield
        return
    lock_path = Path(uri[len("sqlite:///"):]).with_suffix(".db.lock")
    with open(lock_path, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def with_retry(fn: Callable[[], Any], attempts: int = 8, first_wait_s: float = 0.1) -> Any:
    """Call ``fn``, retrying while SQLite reports ``database is locked`` (parallel jobs)."""
    for k in range(attempts):
        try:
            return fn()
        except Exception as exc:
            if "locked" not in str(exc).lower() or k == attempts - 1:
                raise
            time.sleep(first_wait_s * 2**k)
    return None


def get_or_create_experiment(uri: str, name: str, artifact_location: str | None = None) -> str:
    """Experiment id of ``name`` in store ``uri``, creating it if needed (race-safe).

    ``artifact_location`` (a local directory) is used only for a store on this machine: for a
    tracking server (``http(s)://``) the server decides where artifacts go (its
    ``--serve-artifacts`` destination), so jobs on other machines never write to their own
    disks.
    """
    from mlflow.exceptions import MlflowException
    from mlflow.tracking import MlflowClient

    client = MlflowClient(uri)
    exp = with_retry(lambda: client.get_experiment_by_name(name))
    if exp is not None:
        return exp.experiment_id
    location = None
    if artifact_location and not str(uri).startswith(("http://", "https://")):
        location = Path(str(artifact_location)).resolve().as_uri()
    try:
        return with_retry(lambda: client.create_experiment(name, artifact_location=location))
    except MlflowException:
        exp = client.get_experiment_by_name(name)  # another process created it meanwhile
        if exp is None:
            raise
        return exp.experiment_id


# --------------------------------------------------------------------------- config / git


def _resolved_container(cfg: DictConfig) -> Any:
    """Resolve a config to plain containers; a value that cannot be resolved outside a Hydra
    job (``${hydra:...}`` under ``hydra.compose``) keeps its interpolation text."""
    try:
        return OmegaConf.to_container(cfg, resolve=True)
    except Exception as exc:  # noqa: BLE001 - resolve key by key below
        log.debug("config does not resolve as a whole (%s): resolving key by key", exc)
    out: dict[str, Any] = {}
    for key in cfg:
        try:
            node = cfg._get_node(key)
            value = cfg[key]
            out[key] = (
                _resolved_container(value)
                if isinstance(value, DictConfig)
                else (
                    OmegaConf.to_container(value, resolve=True)
                    if OmegaConf.is_config(value)
                    else value
                )
            )
        except Exception:  # noqa: BLE001
            out[key] = str(node._value()) if node is not None else None
    return out


def resolved_yaml(cfg: DictConfig) -> str:
    """The config as YAML with interpolations resolved where possible."""
    return OmegaConf.to_yaml(OmegaConf.create(_resolved_container(cfg)))


def flatten_config(cfg: Any, prefix: str = "") -> dict[str, str]:
    """Flatten a (resolved) config into ``{"a.b.c": "value"}`` for MLflow params.

    Lists become their string form; values longer than MLflow's 6000 characters are cut.
    The ``hydra`` node is left out.
    """
    if isinstance(cfg, DictConfig):
        cfg = _resolved_container(cfg)
    out: dict[str, str] = {}
    if isinstance(cfg, Mapping):
        for k, v in cfg.items():
            if not prefix and k == "hydra":
                continue
            key = f"{prefix}.{k}" if prefix else str(k)
            if isinstance(v, Mapping) and v:
                out.update(flatten_config(v, key))
            else:
                text = str(v)
                if len(text) > MAX_PARAM_LENGTH:
                    text = text[: MAX_PARAM_LENGTH - 3] + "..."
                out[key] = text
    return out


def git_commit(root: str | os.PathLike = PROJECT_ROOT) -> str | None:
    """HEAD commit of the git repository at ``root`` (suffix ``-dirty`` if modified), or None.

    Defaults to the repository of the damperml code, which may differ from ``paths.root_dir``
    (where data and the store live).
    """
    try:
        sha = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "-uno"],
            check=False,
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return f"{sha}-dirty" if dirty else sha or None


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


COMPARISON_PREFIX = "test_"
"""Prefix of the metrics that compare runs of every family: a training run's test scoring and
the Kalman-filter bank's scoring (``damperml-detect``) both log ``test_<name>`` for every
name of :data:`damperml.scoring.HEADLINE_METRICS`, computed by the same
:func:`damperml.scoring.score`."""
COMPARISON_ARTIFACTS: tuple[str, ...] = (
    "multirun/children.csv", "multirun/children.md", "multirun/comparison.png")
"""What :func:`log_children_comparison` logs to a parent run."""
_MARKDOWN_COMPARISON = (
    "passage_accuracy", "passage_n_underest", "passage_n_overest", "section_accuracy",
    "window_accuracy", "cell_accuracy", "underestimated_cells", "overestimated_cells",
    "combined_accuracy", "cost_score",
)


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


def markdown_table(frame: pd.DataFrame) -> str:
    """A DataFrame as a Markdown table (floats with 4 significant digits)."""

    def cell(v: Any) -> str:
        return f"{v:.4g}" if isinstance(v, float) else str(v)

    lines = ["| " + " | ".join(map(str, frame.columns)) + " |", "|" + "---|" * frame.shape[1]]
    lines += [
        "| " + " | ".join(cell(v) for v in row) + " |" for row in frame.itertuples(index=False)
    ]
    return "\n".join(lines) + "\n"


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
        tags = _version_tags(features_config, dataset)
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


# --------------------------------------------------------------------------- artifacts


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


def registered_model_name(cfg: Mapping) -> str | None:
    """The model-registry name from ``tracking.registered_model_name`` (None: do not register)."""
    name = (cfg.get("tracking") or {}).get("registered_model_name")
    if not name:
        return None
    if not re.fullmatch(r"[A-Za-z0-9._\- ]+", str(name)):
        raise ValueError(f"tracking.registered_model_name = {name!r}: use letters, digits, . _ -")
    return str(name)


# --------------------------------------------------------------------------- model registry


def features_config_hash(features_config: Mapping) -> str:
    """sha256 (hex) of a features config's canonical JSON: equal configs, equal hashes."""
    return hashlib.sha256(canonical_json(features_config).encode()).hexdigest()


def _version_tags(features_config: Mapping | None, dataset=None) -> dict[str, str]:
    """Tags that make a registered model version carry its features config."""
    tags: dict[str, str] = {}
    if features_config is not None:
        tags[FEATURES_CONFIG_TAG] = canonical_json(features_config)
        tags[FEATURES_CONFIG_HASH_TAG] = features_config_hash(features_config)
    if dataset is not None:
        tags["dataset.version"] = str(dataset.version)
        tags["dataset.content_hash"] = str(dataset.content_hash)
    return tags


@dataclass(frozen=True)
class ResolvedModel:
    """A model URI resolved against the tracking store.

    Attributes
    ----------
    uri : str
        The URI as given (``models:/<name>@<alias>``, ``models:/<name>/<version>``,
        ``models:/<name>/latest``, ``models:/m-<id>``, ``runs:/<run id>/<path>``, a path).
    load_uri : str
        What to load: ``models:/<name>/<version>`` for a registered model (an alias or
        ``latest`` resolved once, so the model loaded is the one logged), else ``uri``.
    name, version, alias : str or None
        Registered model name, version number and the alias it was reached by.
    run_id : str or None
        The training run that logged the model.
    features_config : dict or None
        The features config the model was trained on (its run's
        :data:`FEATURES_CONFIG_ARTIFACT`, else the version's :data:`FEATURES_CONFIG_TAG`);
        None for models logged without one.
    """

    uri: str
    load_uri: str
    name: str | None = None
    version: str | None = None
    alias: str | None = None
    run_id: str | None = None
    features_config: dict | None = None

    def tags(self) -> dict[str, str]:
        """Run tags naming the model (``"none"`` where unknown).

        ``model_uri`` (as given), ``model.load_uri``, ``model.registered_name``,
        ``model.registered_version``, ``model.alias``, ``model.source_run_id``,
        ``model.features_config_hash``.
        """
        fc = "none" if self.features_config is None else features_config_hash(self.features_config)
        return {
            "model_uri": self.uri,
            "model.load_uri": self.load_uri,
            "model.registered_name": self.name or "none",
            "model.registered_version": self.version or "none",
            "model.alias": self.alias or "none",
            "model.source_run_id": self.run_id or "none",
            "model.features_config_hash": fc,
        }


def _run_features_config(client, run_id: str, model_uri: str) -> dict | None:
    """The :data:`FEATURES_CONFIG_ARTIFACT` of run ``run_id``, or None if it has none."""
    from mlflow.exceptions import MlflowException

    try:
        with_retry(lambda: client.get_run(run_id))
    except MlflowException as exc:
        raise ValueError(f"model_uri = {model_uri!r}: no run {run_id!r} in the tracking store "
                         f"({str(exc).splitlines()[0]})") from None
    names = {f.path for f in with_retry(lambda: client.list_artifacts(run_id))}
    if FEATURES_CONFIG_ARTIFACT not in names:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        path = with_retry(lambda: client.download_artifacts(run_id, FEATURES_CONFIG_ARTIFACT, tmp))
        return json.loads(Path(path).read_text())


def _model_version(client, uri: str, name: str, ref: str, by_alias: bool):
    """The model version ``name@ref`` (alias), ``name/ref`` (number) or ``name/latest``."""
    from mlflow.exceptions import MlflowException

    try:
        if by_alias:
            return with_retry(lambda: client.get_model_version_by_alias(name, ref))
        if ref == "latest":
            versions = with_retry(lambda: client.search_model_versions(f"name='{name}'"))
            if not versions:
                raise MlflowException(f"registered model {name!r} has no version")
            return max(versions, key=lambda v: int(v.version))
        return with_retry(lambda: client.get_model_version(name, ref))
    except MlflowException as exc:
        what = f"alias {ref!r}" if by_alias else f"version {ref!r}"
        raise ValueError(f"model_uri = {uri!r}: registered model {name!r} has no {what} "
                         f"({str(exc).splitlines()[0]})") from None


def resolve_model(model_uri: str, uri: str | None = None) -> ResolvedModel:
    """Resolve ``model_uri`` to the version, source run and features config behind it.

    Parameters
    ----------
    model_uri : str
        ``models:/<name>@<alias>``, ``models:/<name>/<version>``, ``models:/<name>/latest``,
        ``models:/m-<logged model id>``, ``runs:/<run id>/<path>`` or a local path.
    uri : str, optional
        Tracking store; default MLflow's current one.

    Returns
    -------
    ResolvedModel

    Raises
    ------
    ValueError
        A registered name without that alias or version, or a malformed ``models:/`` URI.
    """
    from mlflow.exceptions import MlflowException
    from mlflow.tracking import MlflowClient

    client = MlflowClient(uri)
    model_uri = str(model_uri)
    if model_uri.startswith("runs:/"):
        run_id = model_uri[len("runs:/"):].split("/", 1)[0]
        return ResolvedModel(model_uri, model_uri, run_id=run_id,
                             features_config=_run_features_config(client, run_id, model_uri))
    if not model_uri.startswith("models:/"):
        return ResolvedModel(model_uri, model_uri)
    rest = model_uri[len("models:/"):]
    if re.fullmatch(r"m-[0-9a-f]+", rest):  # an MLflow 3 logged model, not registered
        try:
            run_id = with_retry(lambda: client.get_logged_model(rest)).source_run_id
        except MlflowException as exc:
            raise ValueError(f"model_uri = {model_uri!r} names no logged model "
                             f"({str(exc).splitlines()[0]})") from None
        return ResolvedModel(model_uri, model_uri, run_id=run_id,
                             features_config=_run_features_config(client, run_id, model_uri))
    match = re.fullmatch(r"([^/@]+)(?:@([^/@]+)|/([^/@]+))", rest)
    if match is None:
        raise ValueError(f"model_uri = {model_uri!r}: expected models:/<name>@<alias> or "
                         "models:/<name>/<version>")
    name, alias, ref = match.groups()
    mv = _model_version(client, model_uri, name, alias or ref, by_alias=alias is not None)
    features = _run_features_config(client, mv.run_id, model_uri) if mv.run_id else None
    if features is None and FEATURES_CONFIG_TAG in (mv.tags or {}):
        features = json.loads(mv.tags[FEATURES_CONFIG_TAG])
    return ResolvedModel(model_uri, f"models:/{name}/{mv.version}", name=name,
                         version=str(mv.version), alias=alias, run_id=mv.run_id,
                         features_config=features)


def register_model_version(model_uri: str, name: str = DIAGNOSIS_MODEL_NAME, *,
                           aliases: Sequence[str] = (), uri: str | None = None):
    """Register a logged model as a version of ``name`` carrying its features config.

    A run already registered under ``name`` keeps its version (nothing is duplicated); the
    ``aliases`` then point at it.

    Parameters
    ----------
    model_uri : str
        A training run id, ``runs:/<run id>/model``, or any URI :func:`resolve_model` takes.
    name : str
        Registered model name (default :data:`DIAGNOSIS_MODEL_NAME`).
    aliases : sequence of str
        Aliases to set on the version (e.g. ``["champion"]``); an alias moves from the
        version that held it.
    uri : str, optional
        Tracking store; default MLflow's current one.

    Returns
    -------
    mlflow.entities.model_registry.ModelVersion

    Raises
    ------
    ValueError
        The URI names no training run.
    """
    import mlflow
    from mlflow.exceptions import MlflowException
    from mlflow.tracking import MlflowClient

    if re.fullmatch(r"[0-9a-f]{32}", str(model_uri)):
        model_uri = f"runs:/{model_uri}/model"
    resolved = resolve_model(model_uri, uri)
    if resolved.run_id is None:
        raise ValueError(f"model_uri = {model_uri!r} names no training run: register a run's "
                         "model (run id or runs:/<run id>/model)")
    client = MlflowClient(uri)
    try:
        existing = with_retry(lambda: client.search_model_versions(
            f"name='{name}' and run_id='{resolved.run_id}'"))
    except MlflowException:  # no registered model of that name yet
        existing = []
    if existing:
        mv = min(existing, key=lambda v: int(v.version))
    else:
        run = with_retry(lambda: client.get_run(resolved.run_id))
        source = run.data.tags.get(MODEL_URI_TAG) or resolved.load_uri
        if source.startswith("models:/") and not re.fullmatch(r"models:/m-[0-9a-f]+", source):
            source = with_retry(lambda: client.get_model_version(
                resolved.name, resolved.version)).source
        if uri is not None:
            mlflow.set_tracking_uri(uri)
        tags = {**_version_tags(resolved.features_config),
                "damperml.source_run_id": resolved.run_id}
        mv = with_retry(lambda: mlflow.register_model(source, name, tags=tags))
    for alias in aliases:
        _move_alias(client, name, alias, str(mv.version),
                    PREVIOUS_CHAMPION if alias == CHAMPION else None)
    log.info("registered model %s version %s (run %s)%s", name, mv.version, resolved.run_id,
             f", aliases {list(aliases)}" if aliases else "")
    return mv


def _move_alias(client, name: str, alias: str, version: str, previous_alias: str | None):
    """Point ``alias`` of ``name`` at ``version``; the version that held it before (if another)
    gets ``previous_alias`` (None: no alias). Returns that version, or None."""
    from mlflow.exceptions import MlflowException

    try:
        old = with_retry(lambda: client.get_model_version_by_alias(name, alias))
    except MlflowException:  # nobody held it
        old = None
    with_retry(lambda: client.set_registered_model_alias(name, alias, version))
    if old is not None and previous_alias and str(old.version) != version:
        with_retry(lambda: client.set_registered_model_alias(name, previous_alias,
                                                             str(old.version)))
    return old


def _order_key(order_by: Sequence[str]):
    """Sort key for runs: each ``"<metric> DESC|ASC"``, a missing metric ranks last."""
    parsed = []
    for item in order_by:
        parts = str(item).split()
        if len(parts) != 2 or parts[1].upper() not in ("ASC", "DESC"):
            raise ValueError(f"order_by item {item!r}: expected '<metric> ASC' or '<metric> DESC'")
        parsed.append((parts[0], parts[1].upper() == "DESC"))

    def key(run) -> tuple:
        out = []
        for metric, desc in parsed:
            value = run.data.metrics.get(metric)
            missing = value is None or not np.isfinite(value)
            out.append((missing, 0.0 if missing else (-value if desc else value)))
        return (*out, run.info.start_time)

    return key


def _validation_set(run) -> tuple[str, str]:
    """What a training run's validation figures were measured on: its dataset (version and
    content hash) and its split's validation subset, as logged by ``damperml-train``."""
    params = run.data.params
    version = params.get("features.version") or run.data.tags.get("dataset.version") or "?"
    content = params.get("dataset.content_hash")
    data = version if content is None else f"{version} ({content[:12]})"
    val = ", ".join(f"{k[len('split.val.'):]} {v}" for k, v in sorted(params.items())
                    if k.startswith("split.val."))
    return data, val


def rank_training_runs(experiment_names: Sequence[str], *, uri: str | None = None,
                       order_by: Sequence[str] = VALIDATION_ORDER,
                       parent_run_id: str | None = None, dataset: str | None = None) -> list:
    """Finished training runs that logged a model, best first by validation metrics.

    Validation figures compare only on one validation set: the candidates must share the
    dataset (content hash) and the split's validation subset; runs on several are an error
    that lists them (choose one with ``dataset`` or ``parent_run_id``).

    Parameters
    ----------
    experiment_names : sequence of str
        MLflow experiments to search (e.g. ``["damperml-diagnosis"]``).
    uri : str, optional
        Tracking store; default MLflow's current one.
    order_by : sequence of str
        ``"<metric> DESC|ASC"``, applied in turn (default :data:`VALIDATION_ORDER`, which
        uses validation metrics only); a run without a metric ranks after those with it,
        then the earlier run first.
    parent_run_id : str, optional
        Only the jobs of this multirun parent.
    dataset : str, optional
        Only the runs trained on this dataset version (param ``features.version``).

    Returns
    -------
    list of mlflow.entities.Run

    Raises
    ------
    ValueError
        An unknown experiment name, or candidates validated on different data.
    """
    from mlflow.tracking import MlflowClient

    client = MlflowClient(uri)
    ids = []
    for exp_name in experiment_names:
        exp = with_retry(lambda n=exp_name: client.get_experiment_by_name(n))
        if exp is None:
            raise ValueError(f"experiment {exp_name!r} does not exist in {client.tracking_uri}")
        ids.append(exp.experiment_id)
    query = "tags.`damperml.kind` = 'training' and attributes.status = 'FINISHED'"
    if parent_run_id:
        query += f" and tags.`mlflow.parentRunId` = '{parent_run_id}'"
    runs = with_retry(lambda: client.search_runs(ids, filter_string=query, max_results=50000))
    runs = [r for r in runs if MODEL_URI_TAG in r.data.tags]
    if dataset is not None:
        runs = [r for r in runs if r.data.params.get("features.version") == str(dataset)]
    groups = Counter(_validation_set(r) for r in runs)
    if len(groups) > 1:
        listed = "; ".join(f"{data}, validation {val or '(not logged)'}: {n} run(s)"
                           for (data, val), n in sorted(groups.items()))
        raise ValueError(
            f"the training runs of {list(experiment_names)} were validated on {len(groups)} "
            f"different sets ({listed}); their validation figures do not compare: choose "
            "one dataset (register-best --dataset <features.version>) or one multirun "
            "(--parent <run id>)")
    return sorted(runs, key=_order_key(order_by))


def register_champion(experiment_names: Sequence[str], *, name: str = DIAGNOSIS_MODEL_NAME,
                      uri: str | None = None, order_by: Sequence[str] = VALIDATION_ORDER,
                      parent_run_id: str | None = None, dataset: str | None = None,
                      aliases: Sequence[str] = (CHAMPION, CHALLENGER)) -> dict:
    """Register the best training runs by validation under ``name``: champion, challenger.

    The runs are ranked by :func:`rank_training_runs` (validation metrics only); the best
    gets ``aliases[0]``, the second ``aliases[1]`` and so on (fewer runs, fewer aliases).

    Parameters
    ----------
    experiment_names : sequence of str
        Experiments whose training runs compete.
    name : str
        Registered model name (default :data:`DIAGNOSIS_MODEL_NAME`).
    uri : str, optional
        Tracking store; default MLflow's current one.
    order_by : sequence of str
        See :func:`rank_training_runs`.
    parent_run_id : str, optional
        Only the jobs of this multirun.
    dataset : str, optional
        Only the runs trained on this dataset version.
    aliases : sequence of str
        Aliases in rank order (default ``("champion", "challenger")``).

    Returns
    -------
    dict of str to ModelVersion
        ``{alias: model version}``.

    Raises
    ------
    ValueError
        No finished training run with a logged model.
    """
    runs = rank_training_runs(experiment_names, uri=uri, order_by=order_by,
                              parent_run_id=parent_run_id, dataset=dataset)
    if not runs:
        raise ValueError(f"no finished training run with a logged model in experiments "
                         f"{list(experiment_names)}" + (f" under parent {parent_run_id}"
                                                        if parent_run_id else ""))
    return {alias: register_model_version(run.info.run_id, name, aliases=[alias], uri=uri)
            for alias, run in zip(aliases, runs)}


def promote(name: str = DIAGNOSIS_MODEL_NAME, *, uri: str | None = None,
            from_alias: str = CHALLENGER, to_alias: str = CHAMPION,
            previous_alias: str | None = PREVIOUS_CHAMPION):
    """Move alias ``to_alias`` to the version that holds ``from_alias``.

    ``from_alias`` is removed; the version that held ``to_alias`` keeps ``previous_alias``
    (None: no alias), so a promotion can be undone.

    Returns
    -------
    ModelVersion
        The promoted version.

    Raises
    ------
    ValueError
        ``name`` has no version with ``from_alias``.
    """
    from mlflow.tracking import MlflowClient

    client = MlflowClient(uri)
    new = _model_version(client, f"models:/{name}@{from_alias}", name, from_alias, True)
    # from_alias goes first: undoing a promotion (--from previous_champion) sets it again
    with_retry(lambda: client.delete_registered_model_alias(name, from_alias))
    old = _move_alias(client, name, to_alias, str(new.version), previous_alias)
    log.info("%s: version %s is now %r (was %s)", name, new.version, to_alias,
             "none" if old is None else old.version)
    return new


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
