"""``damperml-train``: train one classifier on a feature dataset, score it, log it to MLflow.

Examples
--------
The study's protocol (sections 7.1 and 8) for its three networks, as one MLflow parent run
with a child per network::

    damperml-train -m experiment=paper model=mlp1,mlp2,mlp3
    damperml-train -m experiment=paper model=mlp1,mlp2,mlp3 hydra/launcher=joblib

The extended protocol with another model::

    damperml-train experiment=extended model=cnn1d

Everything that can be checked is checked before the MLflow run starts (tracking store
reachable, dataset version present and of the bin count ``features.bins.count`` says, split
non-empty, model buildable for the dataset's sample shape), so a bad name leaves nothing
half-logged; anything that fails after the start (NaN loss, a bad optimiser value, Ctrl-C)
ends the run FAILED with the reason as tag ``failure_reason``.

Only the ``train`` and ``val`` subsets make choices: the model fits on train, early stopping
and scikit-learn's hyper-parameter selection look at val, and the returned objective is the
validation accuracy; the test subset is scored once, after training. Every report scores
windows, sections and passages (:mod:`damperml.scoring`), logged as ``val_final_*`` and
``test_*``. The logged model carries the dataset's features config (artifact
``features_config.json`` of the run, tags of the registered version), so ``damperml-evaluate``
can build the same features from any campaign.
"""

from __future__ import annotations

import json
import logging
import os
from typing import Any

os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")

import hydra
import numpy as np
from omegaconf import DictConfig, OmegaConf

from damperml import scoring, tracking
from damperml.apps import CONF_DIR
from damperml.apps.features import manifest_features_config
from damperml.apps.interrupts import handle_interrupts
from damperml.apps.usage import APP_GROUPS, register_usage_resolver
from damperml.config_keys import check_groups
from damperml.io import canonical_json
from damperml.ml import datasets, models

register_usage_resolver()  # for --help (conf/hydra/default.yaml)

__all__ = ["check_features_match_dataset", "main", "prepare", "train"]

log = logging.getLogger(__name__)


def check_features_match_dataset(features_cfg: DictConfig, ds: datasets.FeatureDataset) -> None:
    """Raise ValueError when the composed ``features`` group is not the dataset's.

    The run logs the ``features`` group as params, so a composed config that differs from
    the one the dataset was built with (its manifest's ``features_config``) would log
    features the model never saw (``features.normalisation=matrix_max`` on a
    ``per_channel_max`` dataset). Checked: the bin count against the data, then every key of
    the manifest's config that the group has (datasets without one: bin count only).
    """
    count = (features_cfg.get("bins") or {}).get("count")
    if count is not None and ds.X.shape[1] != int(count):
        raise ValueError(
            f"dataset version {ds.version!r} has X of shape {tuple(ds.X.shape)} "
            f"({ds.X.shape[1]} bins) but features.bins.count = {count}: compose the features "
            "config of that version (e.g. experiment=extended_band for the band features)"
        )
    if ds.features_config is None:
        return
    composed = json.loads(canonical_json(manifest_features_config(
        OmegaConf.to_container(features_cfg, resolve=True))))
    built = json.loads(canonical_json(ds.features_config))
    # keys both name: a real manifest names them all; a test fixture's names none
    differ = sorted(k for k in set(composed) & set(built) if composed[k] != built[k])
    if differ:
        pairs = "; ".join(f"features.{k} = {canonical_json(composed.get(k))} but the dataset "
                          f"was built with {canonical_json(built.get(k))}" for k in differ)
        raise ValueError(
            f"dataset version {ds.version!r}: {pairs}. Drop the features override, or build "
            "a dataset version with these features (damperml-features features.version=<new>)"
        )


def prepare(cfg: DictConfig) -> dict[str, Any]:
    """Everything a training run needs, checked before anything is logged.

    Returns
    -------
    dict
        ``uri``, ``settings`` (:class:`~damperml.ml.models.FitSettings`), ``dataset``, ``splits``
        ({"train", "val", "test"}), ``model`` (built for the dataset's sample shape).

    Raises
    ------
    TrackingUnavailableError, FileNotFoundError, ValueError
        Unreachable store, missing dataset version, bad split, model or bin count.
    """
    check_groups(cfg, APP_GROUPS["train"])  # unknown keys
    settings = models.FitSettings.from_config(cfg.trainer, seed=int(cfg.seed))
    models.resolve_device(settings.device)
    uri = tracking.tracking_uri(cfg)
    tracking.check_tracking_uri(uri)
    tracking.registered_model_name(cfg)
    version = cfg.features.get("version")
    if not version:
        raise ValueError("features.version is not set: which dataset version to train on?")
    ds = datasets.load_dataset(cfg.paths.features_dir, str(version))
    check_features_match_dataset(cfg.features, ds)
    splits = datasets.split_dataset(ds, cfg.split)
    missing = [s for s in ("train", "test") if s not in splits]
    if missing:
        raise ValueError(f"split config lacks subset(s) {missing}; has {list(splits)}")
    models.seed_everything(int(cfg.seed))
    model = models.build_classifier(cfg.get("model"), input_shape=ds.X.shape[1:])
    return {"uri": uri, "settings": settings, "dataset": ds, "splits": splits, "model": model}


def train(cfg: DictConfig) -> dict[str, Any]:
    """Train, score and log one model as configured.

    Parameters
    ----------
    cfg : DictConfig
        The composed root config.

    Returns
    -------
    dict
        ``run_id``, ``test`` and ``val`` (:class:`~damperml.scoring.ScoreReport`),
        ``metrics`` (the final metrics logged) and ``model``.
    """
    p = prepare(cfg)
    model, splits, settings = p["model"], p["splits"], p["settings"]
    train_ds, val_ds, test_ds = splits["train"], splits.get("val"), splits["test"]
    tags = {
        "damperml.kind": "training",
        "model": model.name,
        "dataset.version": str(p["dataset"].version),
    }
    with tracking.MLflowRun(
        cfg, run_name=str(cfg.tracking.get("run_name") or model.name), tags=tags
    ) as run:
        run.log_dataset(p["dataset"], splits)
        log.info(
            "training %s on %s (%d train / %d val / %d test samples, device %s)",
            model.name,
            p["dataset"].version,
            len(train_ds),
            0 if val_ds is None else len(val_ds),
            len(test_ds),
            models.resolve_device(settings.device),
        )
        model.fit(train_ds, val_ds, settings=settings, on_epoch=run.log_epoch)
        run.flush()
        metrics: dict[str, float] = {"epochs_run": float(len(model.history))}
        best = getattr(model, "best_epoch_", None)
        if best is not None:
            metrics["best_epoch"] = float(best)
        run.log_metrics(metrics)
        val_report = None
        if val_ds is not None and len(val_ds):
            pv = model.predict_proba(val_ds)
            val_report = scoring.score(val_ds.table, pv.argmax(1), pv, cfg.scoring)
            run.log_report(val_report, prefix="val_final_")
        proba = model.predict_proba(test_ds)
        report = scoring.score(test_ds.table, proba.argmax(1), proba, cfg.scoring)
        # report files for DVC (dvc.yaml: hydra.run.dir=reports/train/<model>), test_* metrics
        tracking.publish_report(
            report,
            title=f"{model.name} on {p['dataset'].version} (test, {len(test_ds)} samples)",
            stem="test",
            run=run,
            prefix="test_",
            history=model.history,
        )
        # a model with a second output also says which dampers are degraded
        predict_location = getattr(model, "predict_location", lambda ds: None)
        localisation = {}
        for name, ds in (("val", val_ds), ("test", test_ds)):
            location = predict_location(ds) if ds is not None and len(ds) else None
            if location is not None:
                localisation[name] = tracking.publish_localisation(
                    ds.table, location, cfg.scoring, run=run, prefix=f"{name}_")
        if cfg.tracking.get("log_model", True):
            info = model.log_model(
                "model",
                tracking.registered_model_name(cfg),
                input_example=np.asarray(test_ds.X[:2]),
            )
            # the model carries the features it was trained on, for damperml-evaluate
            run.log_model_features(p["dataset"].features_config, info, p["dataset"])
        run_id = run.run_id
    return {
        "run_id": run_id,
        "test": report,
        "val": val_report,
        "localisation": localisation,
        "model": model,
        "metrics": {f"test_{k}": v for k, v in report.metrics.items()},
    }


@hydra.main(config_path=CONF_DIR, config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> float:
    """Hydra entry point; returns the final validation accuracy (objective for sweepers).

    SIGINT and SIGTERM end the MLflow run FAILED (buffered metrics written first) and the
    command with one line (:func:`damperml.apps.interrupts.handle_interrupts`).
    """
    log.debug("config:\n%s", OmegaConf.to_yaml(cfg))
    with handle_interrupts("damperml-train"):
        result = train(cfg)
    val = result["val"]
    return float(val.metrics["window_accuracy"]) if val is not None else float("nan")


if __name__ == "__main__":
    main()
