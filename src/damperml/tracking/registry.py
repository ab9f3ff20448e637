"""The model registry: a model's features config, resolving model URIs, versions and aliases.

A trained model carries the features config it was trained on (the dataset manifest's
``features_config``): artifact :data:`FEATURES_CONFIG_ARTIFACT` of its run, and tags of its
registered versions (:func:`version_tags`, logged by
:meth:`damperml.tracking.runs.MLflowRun.log_model_features`); :func:`resolve_model` reads it
back with the model's name, version and source run for ``damperml-evaluate``.

:func:`register_champion` registers the best training runs by validation
(:func:`rank_training_runs`) as :data:`DIAGNOSIS_MODEL_NAME` with aliases :data:`CHAMPION` and
:data:`CHALLENGER`; :func:`promote` moves ``champion`` to the challenger, the version that
held it keeping :data:`PREVIOUS_CHAMPION`. The command line is :mod:`damperml.tracking.cli`.
"""

from __future__ import annotations

import hashlib
import json
import logging
import re
import tempfile
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from damperml.io import canonical_json
from damperml.tracking.store import with_retry

__all__ = [
    "CHALLENGER",
    "CHAMPION",
    "DIAGNOSIS_MODEL_NAME",
    "FEATURES_CONFIG_ARTIFACT",
    "FEATURES_CONFIG_HASH_TAG",
    "FEATURES_CONFIG_TAG",
    "MODEL_URI_TAG",
    "PREVIOUS_CHAMPION",
    "VALIDATION_ORDER",
    "ResolvedModel",
    "features_config_hash",
    "promote",
    "rank_training_runs",
    "register_champion",
    "register_model_version",
    "registered_model_name",
    "resolve_model",
    "version_tags",
]

log = logging.getLogger(__name__)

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


def registered_model_name(cfg: Mapping) -> str | None:
    """The model-registry name from ``tracking.registered_model_name`` (None: do not register)."""
    name = (cfg.get("tracking") or {}).get("registered_model_name")
    if not name:
        return None
    if not re.fullmatch(r"[A-Za-z0-9._\- ]+", str(name)):
        raise ValueError(f"tracking.registered_model_name = {name!r}: use letters, digits, . _ -")
    return str(name)


def features_config_hash(features_config: Mapping) -> str:
    """sha256 (hex) of a features config's canonical JSON: equal configs, equal hashes."""
    return hashlib.sha256(canonical_json(features_config).encode()).hexdigest()


def version_tags(features_config: Mapping | None, dataset=None) -> dict[str, str]:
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
        tags = {**version_tags(resolved.features_config),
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
