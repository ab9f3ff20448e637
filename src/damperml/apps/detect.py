"""``damperml-detect``: model-based damper fault detection (Kalman filter bank) on run files.

Reads ``${paths.raw_dir}/${coach_observer.campaign}/*.npz`` (written by ``damperml-simulate``),
assesses every run on ``coach_observer.sections`` (default: section 5, the study's test
section) with the bank of :mod:`damperml.diagnosis.kalman_bank`, scores the assessments with the
Match / Overest. / Underest. tables of :mod:`damperml.scoring` (the same tables as the
classifiers) and, with ``coach_observer.mlflow.log``, logs them as an MLflow run of the same
experiment as the classifiers (tag ``damperml.kind=model_based``), so the UI shows model-based
and data-driven methods side by side: the same metric names as a classifier's test scoring
(``test_<name>`` for each :data:`damperml.scoring.HEADLINE_METRICS`, and ``n_test``, the
number of assessments).

Examples
--------
::

    damperml-detect                                    # data/raw/study, section 5
    damperml-detect coach_observer.campaign=tmp coach_observer.sections=[1,5]
    damperml-detect coach_observer=vertical            # the vertical-plane ablation
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")

import hydra
import numpy as np
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from damperml import scoring, tracking
from damperml.apps import CONF_DIR
from damperml.apps.interrupts import handle_interrupts
from damperml.apps.usage import APP_GROUPS, register_usage_resolver
from damperml.config_keys import check_groups
from damperml.diagnosis import kalman_bank
from damperml.io import to_plain
from damperml.scenarios import DAMPERS, scenarios_from_config
from damperml.sim.vehicle import CoachModel

register_usage_resolver()  # for --help (conf/hydra/default.yaml)

log = logging.getLogger(__name__)




def build_bank(cfg: DictConfig) -> kalman_bank.KalmanFilterBank:
    """The bank of ``cfg.coach_observer.bank`` (``hydra.utils.instantiate``) on the coach of
    ``cfg.vehicle``.

    The hypotheses are the scenarios of the ``scenarios`` group, or those of the mapping
    ``coach_observer.hypotheses`` (the same format) when it is not ``scenarios``.
    """
    spec = cfg.coach_observer.hypotheses
    hypotheses = scenarios_from_config(to_plain(cfg.scenarios if spec == "scenarios" else spec))
    coach = CoachModel.from_config(to_plain(cfg.vehicle))
    # positional: Hydra passes them through as they are (it turns dataclass kwargs into dicts)
    return instantiate(cfg.coach_observer.bank, coach, hypotheses)


def run_files(cfg: DictConfig) -> list[Path]:
    """The campaign's run files, sorted by name.

    Raises
    ------
    FileNotFoundError
        No campaign directory or no run file in it.
    """
    folder = Path(cfg.paths.raw_dir) / str(cfg.coach_observer.campaign)
    files = sorted(folder.glob("*.npz"))
    if not files:
        raise FileNotFoundError(f"no run files in {folder} (run damperml-simulate first, or set "
                                "coach_observer.campaign)")
    return files


def detect(cfg: DictConfig) -> dict[str, Any]:
    """Assess, score and (optionally) log every run of the configured campaign.

    Parameters
    ----------
    cfg : DictConfig
        The composed root config with the ``coach_observer`` group.

    Returns
    -------
    dict
        ``table`` (one row per run and section, see
        :func:`damperml.diagnosis.kalman_bank.assess_records`), ``report``
        (:class:`~damperml.scoring.ScoreReport`), ``files`` (written paths) and ``run_id``
        (the MLflow run, or None).

    Raises
    ------
    ValueError
        No ``coach_observer`` group in the config.
    FileNotFoundError
        No run files.
    """
    if "coach_observer" not in cfg:
        raise ValueError("config has no coach_observer group: add `- coach_observer: default` "
                         "to conf/config.yaml's defaults or pass +coach_observer=default")
    check_groups(cfg, APP_GROUPS["detect"])  # unknown keys
    ocfg = cfg.coach_observer
    files = run_files(cfg)
    if ocfg.get("mlflow", {}).get("log", True):
        tracking.check_tracking_uri(tracking.tracking_uri(cfg))
    bank = build_bank(cfg)
    sections = ocfg.get("sections")
    sections = None if sections is None else [int(s) for s in sections]
    table = kalman_bank.assess_records(bank, files, sections)
    proba = table[[f"proba_{k}" for k in range(scoring.N_CATEGORIES)]].to_numpy()
    report = scoring.score(table, table["predicted"].to_numpy(), proba, cfg.scoring)

    tags = {"damperml.kind": "model_based", "model": "coach_observer",
            "campaign": str(ocfg.campaign),
            "sections": ",".join(str(s) for s in (sections or []))}
    mlflow_cfg = ocfg.get("mlflow", {})
    with tracking.optional_mlflow_run(
        bool(mlflow_cfg.get("log", True)), cfg,
        run_name=str(mlflow_cfg.get("run_name") or "coach_observer"), tags=tags,
    ) as run:
        if run is not None:
            # what the bank estimated per record: model error, payload, sensor noise
            # n_test: assessments scored, as a training run's test subset size (its samples)
            run.log_metrics({"n_runs": float(len(files)), "n_test": float(len(table)),
                             "mean_noise_scale": float(np.mean(table["noise_scale"])),
                             "mean_payload_kg_estimated":
                                 float(np.mean(table["payload_kg_estimated"])),
                             "median_sensor_noise_ms2":
                                 float(np.median(table["sensor_noise_ms2"]))})
        published = tracking.publish_report(
            report,
            title=f"coach observer (Kalman filter bank) on {len(files)} runs, sections {sections}",
            stem="coach_observer",
            run=run,
            prefix="test_",
            artifact_dir="coach_observer",
            output_dir=ocfg.get("output_dir"),
            tables={"assessments": table},
        )
        # where: the posterior mass of the hypotheses in which each damper is
        # degraded, scored like a classifier's second output
        localisation = tracking.publish_localisation(
            table, table[[f"location_{d}" for d in DAMPERS]].to_numpy(), cfg.scoring, run=run,
            prefix="test_")
    return {"table": table, "report": report, "files": published.files,
            "run_id": published.run_id, "localisation": localisation}


@hydra.main(config_path=CONF_DIR, config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> float:
    """Hydra entry point; returns the sample accuracy (SIGINT/SIGTERM end it with one line)."""
    log.debug("config:\n%s", OmegaConf.to_yaml(cfg))
    with handle_interrupts("damperml-detect"):
        return float(detect(cfg)["report"].metrics["window_accuracy"])


if __name__ == "__main__":
    main()
