"""The MLflow tracking store: its URI, a check that it can be used, and experiments in it.

The store is ``tracking.uri`` (default ``sqlite:///<repo>/mlflow.db``, absolute so every Hydra
job agrees); the environment variable ``MLFLOW_TRACKING_URI`` overrides it
(:func:`tracking_uri`). Artifacts of new experiments go to ``tracking.artifact_location``
(default ``<repo>/mlartifacts``; :func:`get_or_create_experiment`). Parallel jobs share a
SQLite store: its tables are created under a lock (:func:`sqlite_schema_lock`) and a locked
database is retried (:func:`with_retry`).
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

__all__ = [
    "TrackingUnavailableError",
    "check_tracking_uri",
    "get_or_create_experiment",
    "sqlite_schema_lock",
    "tracking_uri",
    "with_retry",
]


class TrackingUnavailableError(RuntimeError):
    """The MLflow tracking store cannot be reached or written."""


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
