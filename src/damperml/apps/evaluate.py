"""``damperml-evaluate``: score a logged or registered model on a dataset version or a campaign.

Examples
--------
::

    damperml-evaluate evaluate.model_uri=models:/damperml-diagnosis@champion \
        features.campaign=diagnosis-test evaluate.subset=all evaluate.output_dir=reports/x
    damperml-evaluate evaluate.model_uri=models:/damperml-mlp1/1 features.version=study-v2
    damperml-evaluate evaluate.model_uri=runs:/<run id>/model evaluate.subset=test
    damperml-evaluate evaluate.model_uri=<run id> experiment=extended

Which data (``evaluate.data``):

* ``dataset``: the dataset version ``features.version``. Its features config must be the one
  the model carries (error naming both otherwise).
* ``campaign``: the features the model was trained on, built from the raw runs of
  ``features.campaign`` (a name or a list) into the dataset version
  ``<campaign>-eval-<12 hex>`` under ``paths.features_dir``, named after the campaign(s) and
  a hash of the model's features config and the runs; it is kept, so evaluating again reuses
  it, and a campaign with other runs gets another version. When the command line asks for a
  features config (``experiment=...``, ``features=...`` or a ``features.<key>`` other than
  ``campaign``, ``version``, ``description``) it must equal the model's (error naming both).
  A model logged without a features config (before models carried one) gets the config's
  ``features`` group.
* ``auto`` (default): ``dataset`` when ``features.version`` exists, holds the model's features
  config and was built from ``features.campaign``; else ``campaign``.

Writes the Tab. 7-9 tables (CSV and Markdown), the passage, section and window assessments,
the confusion matrix and ``metrics.json`` (:data:`damperml.scoring.HEADLINE_METRICS`) to
``evaluate.output_dir`` (default: the Hydra job directory) and, with ``evaluate.log_to_mlflow``,
logs them as an MLflow run tagged ``damperml.kind=evaluation`` with the resolved model name,
version and source run (:meth:`damperml.tracking.ResolvedModel.tags`).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")

import hydra
from omegaconf import DictConfig, OmegaConf

from damperml import scoring, tracking
from damperml.apps import CONF_DIR
from damperml.apps.features import (
    build_campaign_dataset,
    campaign_names,
    campaign_run_paths,
    manifest_features_config,
)
from damperml.apps.interrupts import handle_interrupts
from damperml.apps.usage import APP_GROUPS, register_usage_resolver
from damperml.config_keys import check_groups
from damperml.io import atomic_write_text, canonical_json
from damperml.ml import datasets, models
from damperml.runs import read_run_meta

register_usage_resolver()  # for --help (conf/hydra/default.yaml)

__all__ = [
    "DATA_SOURCES",
    "METRICS_FILE",
    "SUBSETS",
    "check_features_config",
    "evaluate",
    "evaluation_version",
    "features_requested",
    "main",
    "normalise_model_uri",
]

log = logging.getLogger(__name__)

SUBSETS = ("all", "train", "val", "test")
"""Values of ``evaluate.subset``: the whole dataset or one subset of the split config."""
DATA_SOURCES = ("auto", "dataset", "campaign")
"""Values of ``evaluate.data``: what the model is scored on (see the module docstring)."""
METRICS_FILE = "metrics.json"
"""File in ``evaluate.output_dir`` with :data:`damperml.scoring.HEADLINE_METRICS`."""

_DATA_KEYS = ("campaign", "version", "description")
"""Keys of the ``features`` group that name data, not features."""


def normalise_model_uri(model_uri: str) -> str:
    """``runs:/...`` and ``models:/...`` pass through; a bare 32-hex run id -> ``runs:/<id>/model``.

    ``models:/<name>@<alias>`` (e.g. ``models:/damperml-diagnosis@champion``),
    ``models:/<name>/<version>`` and ``models:/<name>/latest`` name registered versions.

    Raises
    ------
    ValueError
        Empty or unrecognised URI.
    """
    uri = str(model_uri or "").strip()
    if not uri or uri == "None":
        raise ValueError(
            "evaluate.model_uri is not set: give models:/<name>@<alias>, models:/<name>/<version>, "
            "runs:/<run id>/model or a run id"
        )
    if re.fullmatch(r"[0-9a-f]{32}", uri):
        return f"runs:/{uri}/model"
    if uri.startswith(("runs:/", "models:/", "file:", "/")):
        return uri
    raise ValueError(f"evaluate.model_uri = {uri!r}: expected runs:/..., models:/... or a run id")


def _task_overrides(cfg: DictConfig) -> list[str]:
    """The command-line overrides of this job (Hydra's, or a config composed with them)."""
    from hydra.core.hydra_config import HydraConfig

    if HydraConfig.initialized():
        return [str(o) for o in HydraConfig.get().overrides.task]
    try:
        return [str(o) for o in cfg.hydra.overrides.task]
    except Exception:  # noqa: BLE001 - composed without the hydra node: no overrides known
        return []


def features_requested(overrides: Sequence[str]) -> bool:
    """Whether command-line overrides ask for a features config.

    True for ``experiment=...``, ``features=...`` and ``features.<key>=...`` with a key
    other than ``campaign``, ``version`` and ``description`` (those name data, not features).

    Examples
    --------
    >>> features_requested(["features.campaign=diag-test", "evaluate.subset=all"])
    False
    >>> features_requested(["experiment=extended_band"]), features_requested(["features.bins.count=10"])
    (True, True)
    """
    for override in overrides:
        key = str(override).split("=", 1)[0].lstrip("+~")
        if key in ("experiment", "features"):
            return True
        if key.startswith("features.") and key.split(".")[1] not in _DATA_KEYS:
            return True
    return False


def check_features_config(model_features: Mapping, requested: Mapping, model_uri: str,
                          requested_by: str) -> None:
    """Raise ValueError naming both configs (and the keys that differ) unless they are equal.

    Parameters
    ----------
    model_features : mapping
        The features config the model carries.
    requested : mapping
        The features config asked for.
    model_uri : str
        For the message.
    requested_by : str
        What asked for ``requested`` (e.g. ``"dataset version 'study-v1'"``).
    """
    if canonical_json(model_features) == canonical_json(requested):
        return
    a, b = json.loads(canonical_json(model_features)), json.loads(canonical_json(requested))
    differ = (sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
              if isinstance(a, dict) and isinstance(b, dict) else [])
    raise ValueError(
        f"features config mismatch (keys {differ}): model {model_uri!r} was trained on "
        f"{canonical_json(a)} but {requested_by} has {canonical_json(b)}; evaluate on the "
        "model's features (drop the features overrides, or pick another dataset version)"
    )


def evaluation_version(campaigns: Sequence[str], features_config: Mapping,
                       run_paths: Mapping[str, Sequence[Path]]) -> str:
    """Dataset version name for the model's features of ``campaigns``' runs.

    ``<campaign>[_<campaign>...]-eval-<12 hex>``: the hash covers the features config and
    each run (campaign, file name and the run's ``input_hash``, or the file's sha256 when it
    has none), so the same features of the same runs get the same name.
    """
    runs = []
    for campaign in campaigns:
        for path in run_paths[campaign]:
            input_hash = read_run_meta(path).get("input_hash")
            if not input_hash:
                input_hash = hashlib.sha256(Path(path).read_bytes()).hexdigest()
            runs.append([campaign, Path(path).name, str(input_hash)])
    digest = hashlib.sha256(canonical_json(
        {"features_config": features_config, "runs": runs}).encode()).hexdigest()
    stem = "_".join(re.sub(r"[^A-Za-z0-9._-]", "-", c) for c in campaigns).lstrip(".")
    return datasets.check_version_name(f"{stem}-eval-{digest[:12]}")


def _dataset_campaigns_match(ds: datasets.FeatureDataset, campaigns: Sequence[str]) -> bool:
    """The dataset was built from exactly ``campaigns`` (unknown without a campaign column)."""
    if "campaign" not in ds.table:
        return True
    return set(ds.table["campaign"].astype(str)) == set(campaigns)


def _try_dataset(cfg: DictConfig) -> datasets.FeatureDataset | None:
    """Dataset version ``features.version``, or None when it is not set or does not exist."""
    version = cfg.features.get("version")
    if not version:
        return None
    try:
        return datasets.load_dataset(cfg.paths.features_dir, str(version))
    except FileNotFoundError:
        return None


def _campaign_dataset(cfg: DictConfig, resolved: tracking.ResolvedModel,
                      campaigns: Sequence[str]) -> datasets.FeatureDataset:
    """The model's features of ``campaigns``' raw runs, built once per features config and runs."""
    composed = OmegaConf.to_container(cfg.features, resolve=True)
    features = resolved.features_config
    if features is None:
        features = manifest_features_config(composed)
        log.warning("model %s carries no features config: using the config's features group",
                    resolved.uri)
    elif features_requested(_task_overrides(cfg)):
        check_features_config(features, manifest_features_config(composed), resolved.uri,
                              "the features group asked for on the command line")
    paths = campaign_run_paths(cfg.paths.raw_dir, campaigns)
    version = evaluation_version(campaigns, features, paths)
    features_dir = Path(cfg.paths.features_dir)
    if not (features_dir / version / "manifest.json").is_file():
        log.info("building the features of model %s from campaign(s) %s as dataset %s",
                 resolved.uri, list(campaigns), version)
        build_campaign_dataset(campaigns, features, version, cfg.paths.raw_dir, features_dir)
    return datasets.load_dataset(features_dir, version)


def _evaluation_data(cfg: DictConfig, resolved: tracking.ResolvedModel,
                     source: str) -> tuple[datasets.FeatureDataset, str]:
    """The dataset to score and the source it came from (``dataset`` or ``campaign``)."""
    campaigns = campaign_names(OmegaConf.to_container(cfg.features, resolve=True)["campaign"])
    if source in ("auto", "dataset"):
        ds = _try_dataset(cfg)
        if source == "dataset":
            if ds is None:  # the loader's message lists the versions there are
                datasets.load_dataset(cfg.paths.features_dir, str(cfg.features.get("version")))
            if resolved.features_config is not None:
                check_features_config(resolved.features_config, ds.features_config, resolved.uri,
                                      f"dataset version {ds.version!r}")
            return ds, "dataset"
        if ds is not None and _dataset_campaigns_match(ds, campaigns) and (
                resolved.features_config is None
                or canonical_json(resolved.features_config) == canonical_json(ds.features_config)):
            return ds, "dataset"
    return _campaign_dataset(cfg, resolved, campaigns), "campaign"


def evaluate(cfg: DictConfig) -> dict[str, Any]:
    """Score the model ``cfg.evaluate.model_uri`` on a dataset version or a campaign.

    Returns
    -------
    dict
        ``report`` (:class:`~damperml.scoring.ScoreReport`), ``files`` (written paths),
        ``run_id`` (the evaluation run, or None), ``dataset`` (the scored
        :class:`~damperml.ml.datasets.FeatureDataset`, before the subset), ``data``
        (``"dataset"`` or ``"campaign"``) and ``model``
        (:class:`~damperml.tracking.ResolvedModel`).

    Raises
    ------
    ValueError, FileNotFoundError, TrackingUnavailableError
        Bad URI, subset or ``evaluate.data``; an alias or version the registry lacks; a
        features config that differs from the model's; missing dataset version or run
        files; shape mismatch; unreachable store.
    """
    check_groups(cfg, APP_GROUPS["evaluate"])  # unknown keys
    ecfg = cfg.evaluate
    subset = str(ecfg.get("subset", "all"))
    if subset not in SUBSETS:
        raise ValueError(f"evaluate.subset = {subset!r}; expected one of {SUBSETS}")
    source = str(ecfg.get("data", "auto"))
    if source not in DATA_SOURCES:
        raise ValueError(f"evaluate.data = {source!r}; expected one of {DATA_SOURCES}")
    model_uri = normalise_model_uri(ecfg.get("model_uri"))
    uri = tracking.tracking_uri(cfg)
    tracking.check_tracking_uri(uri)
    import mlflow

    mlflow.set_tracking_uri(uri)
    resolved = tracking.resolve_model(model_uri, uri)
    ds, data = _evaluation_data(cfg, resolved, source)
    if subset == "all":
        target = ds
    else:
        splits = datasets.split_dataset(ds, cfg.split)
        if subset not in splits:
            raise ValueError(f"evaluate.subset = {subset!r} is not in the split config "
                             f"(subsets {list(splits)})")
        target = splits[subset]
    model = models.LoadedModel(resolved.load_uri)
    model.check_input(target)
    proba = model.predict_proba(target)
    report = scoring.score(target.table, proba.argmax(1), proba, cfg.scoring)

    campaigns = (sorted(set(ds.table["campaign"].astype(str))) if "campaign" in ds.table
                 else [])
    tags = {
        "damperml.kind": "evaluation",
        **resolved.tags(),
        "dataset.version": str(ds.version),
        "evaluate.subset": subset,
        "evaluate.data": data,
        "evaluate.campaigns": ",".join(campaigns) or "unknown",
    }
    who = resolved.uri if resolved.version is None else (
        f"{resolved.uri} (version {resolved.version})")
    with tracking.optional_mlflow_run(
        bool(ecfg.get("log_to_mlflow", True)), cfg, run_name=f"evaluate {model_uri}", tags=tags
    ) as run:
        if run is not None:
            run.log_dataset(ds, {subset: target})
        published = tracking.publish_report(
            report,
            title=f"{who} on {ds.version} ({subset}, {len(target)} samples)",
            stem="evaluation",
            run=run,
            prefix="eval_",
            artifact_dir="evaluation",
            output_dir=ecfg.get("output_dir"),
        )
        files = list(published.files)
        headline = report.headline_metrics()
        # a model with a second output also says which dampers are degraded
        location = model.predict_location(target)
        if location is not None:
            headline.update(tracking.publish_localisation(
                target.table, location, cfg.scoring, run=run, prefix="eval_",
                output_dir=published.output_dir)[1])
        text = json.dumps(headline, indent=2) + "\n"
        if published.output_dir is not None:
            files.append(atomic_write_text(published.output_dir / METRICS_FILE, text))
        if run is not None:  # the same names as metrics.json, for tools that read the run
            run.log_metrics({k: v for k, v in headline.items() if v is not None})
            run.log_text(text, f"evaluation/{METRICS_FILE}")
    return {"report": report, "files": files, "run_id": published.run_id, "dataset": ds,
            "data": data, "model": resolved}


@hydra.main(config_path=CONF_DIR, config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> float:
    """Hydra entry point; returns the sample (window) accuracy (SIGINT/SIGTERM: one line)."""
    with handle_interrupts("damperml-evaluate"):
        return float(evaluate(cfg)["report"].metrics["window_accuracy"])


if __name__ == "__main__":
    main()
