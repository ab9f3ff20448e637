"""``damperml-demo``: the whole study end to end on the embedded defaults (``make demo``).

1. Track (section 5): layout figures, irregularity statistics next to Tab. 3 and Tab. 4.
2. Quarter wagon (section 3): the gains of Fig. 2.
3. Coach (section 6): modes and critical speed, eigenvalues (Fig. 8), the S-curve safety
   analysis (Figs. 5-7), PSDs nominal vs faulty (Figs. 9-14).
4. The study's dataset: simulate Sc1-Sc8 at 100 and 160 km/h, PSD features per section.
5. The study's networks (1, 2, 3 hidden layers, section 7) trained with its protocol and
   scored per scenario like Tab. 7-9, all logged to MLflow under one parent run, then each
   registered model evaluated on the dataset.
6. The model-based alternative: the Kalman-filter bank on the same runs (section 5).
7. A small diagnosis campaign (``experiment=diagnosis_demo``): 1 m excitation, noise
   and payload, transmissibility features, the three depths trained so that they learn, the
   best by validation registered as ``damperml-diagnosis@champion`` and evaluated on a
   held-out campaign (``metrics.json``).

Figures and tables go to ``${paths.figures_dir}``; runs, features and the MLflow store as in
the stage apps. Arguments are Hydra overrides of the root config, e.g.
``damperml-demo trainer.epochs=50``. Simulation and features skip runs and datasets that
exist with the same inputs; the networks are retrained. ``--help`` (or ``-h``) prints the
usage and exits; Ctrl-C or SIGTERM stops the demo like the stage apps
(:mod:`damperml.apps.interrupts`).

Examples
--------
::

    damperml-demo                        # everything with the study's protocol (1000 epochs)
    damperml-demo trainer.epochs=50      # the same, each network trained for 50 epochs
"""

from __future__ import annotations

import logging
import os
import sys
import time
from contextlib import contextmanager
from pathlib import Path

os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import mlflow
from omegaconf import DictConfig, OmegaConf

from damperml import analysis, io, tracking
from damperml.apps.detect import detect
from damperml.apps.evaluate import evaluate
from damperml.apps.features import build_features
from damperml.apps.interrupts import handle_interrupts
from damperml.apps.simulate import simulate_campaign
from damperml.apps.train import train
from damperml.apps.usage import print_usage_if_asked
from damperml.io import atomic_savefig
from damperml.sim import irregularity, quarter_wagon, track, vehicle
from damperml.sim.simulation import critical_speed_kmh

__all__ = ["STUDY_MODELS", "compose_config", "diagnosis_pipeline", "main", "physics_analyses",
           "study_pipeline"]

log = logging.getLogger("damperml.demo")

STUDY_MODELS = ("mlp1", "mlp2", "mlp3")
"""The study's networks (section 7.1, formula 16), trained and evaluated in step 5."""


@contextmanager
def _step(title: str):
    print(f"\n=== {title} ===", flush=True)
    t0 = time.perf_counter()
    yield
    print(f"--- {title}: {time.perf_counter() - t0:.1f} s", flush=True)


def _save(fig, path: Path) -> None:
    atomic_savefig(fig, path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    print(f"wrote {path}")


def compose_config(overrides: list[str] | None = None, experiment: str = "paper") -> DictConfig:
    """The root config with ``experiment`` (the study's by default) and the given overrides."""
    return io.compose_config(f"experiment={experiment}", *(overrides or []))


DIAGNOSIS_TEST = ["simulate=diagnosis_test", "simulate.campaign=demo-diagnosis-test",
                  "simulate.seeds=[100,101]", "simulate.speeds_kmh=[120.0]",
                  "simulate.speed_sampling=null"]
"""The demo's held-out test campaign: other seeds, a fixed speed (conf/experiment/diagnosis_demo)."""


@contextmanager
def _parent_run(cfg: DictConfig, title: str):
    """One parent MLflow run for the training jobs inside the block (like a Hydra multirun)."""
    uri = tracking.tracking_uri(cfg)
    tracking.check_tracking_uri(uri)
    mlflow.set_tracking_uri(uri)
    exp_id = tracking.get_or_create_experiment(uri, str(cfg.tracking.experiment_name),
                                               cfg.tracking.get("artifact_location"))
    parent = mlflow.MlflowClient().create_run(exp_id, run_name=title,
                                              tags={"damperml.kind": "demo"})
    os.environ[tracking.ENV_PARENT_RUN] = parent.info.run_id
    status = "FAILED"
    try:
        yield parent.info.run_id
        status = "FINISHED"
    finally:
        os.environ.pop(tracking.ENV_PARENT_RUN, None)
        tracking.log_children_comparison(parent.info.run_id, uri)  # as a multirun's parent
        mlflow.MlflowClient().set_terminated(parent.info.run_id, status)


def physics_analyses(cfg: DictConfig, figures: Path) -> None:
    """Steps 1-3: track, quarter wagon, coach modes and the section-6 analyses."""
    with _step("1. Track and irregularities (Tab. 2-4)"):
        for name in ("zmigrod", "s_curve"):
            _save(track.plot_layout(track.load_track(name)), figures / f"track_{name}.png")
        irr = irregularity.load_irregularities(cfg.irregularity, seed=int(cfg.seed))
        table = irregularity.compare_with_paper(irr).round(2)
        table.to_csv(figures / "irregularity_statistics.csv")
        print(table.to_string())
    with _step("2. Quarter wagon (eqs. 4 and 6, Fig. 2)"):
        _save(quarter_wagon.plot_gains(), figures / "fig02_quarter_wagon_gains.png")
    with _step("3. Coach: modes, critical speed, S-curve, eigenvalues, PSDs (Figs. 5-14)"):
        model = vehicle.CoachModel.from_config(OmegaConf.to_container(cfg.vehicle, resolve=True))
        modes = vehicle.modes_table(model, 160.0)
        print(modes[["name", "frequency_hz", "damping_ratio"]].round(3).head(20).to_string())
        print(f"critical (hunting) speed of the nominal coach: {critical_speed_kmh(model):.1f} km/h")
        study = compose_config(["+analysis=study", *sys.argv[1:]])  # only this step reads it
        out = analysis.save_study_figures(figures, study, model=model)
        print(out["s_curve"].round(3).to_string())


def study_pipeline(cfg: DictConfig, figures: Path) -> dict:
    """Steps 4-6: simulate, features, the three networks, evaluation, the observer bank."""
    results = {}
    with _step("4. Simulate the study's dataset (Sc1-Sc8 x 100/160 km/h)"):
        simulate_campaign(cfg)
    with _step("4. PSD features (91 x 36 per run and section)"):
        build_features(cfg)
    with _parent_run(cfg, "demo: paper protocol"):
        for name in STUDY_MODELS:
            with _step(f"5. Train {name} with the study's protocol (Tab. 7-9)"):
                mcfg = compose_config([f"model={name}", *sys.argv[1:]])
                results[name] = train(mcfg)
    for name in STUDY_MODELS:
        with _step(f"5. Evaluate the {name} just trained (its run's logged model) on section 5"):
            ecfg = compose_config([f"model={name}", f"evaluate.model_uri=runs:/{results[name]['run_id']}/model",
                                   "evaluate.subset=test", f"evaluate.output_dir={figures / 'evaluate' / name}",
                                   *sys.argv[1:]])
            evaluate(ecfg)
    with _step("6. Model-based: Kalman-filter bank on the same runs (section 5)"):
        ocfg = compose_config([f"coach_observer.output_dir={figures / 'coach_observer'}", *sys.argv[1:]])
        results["observer"] = detect(ocfg)
    return results


def diagnosis_pipeline(figures: Path) -> dict:
    """Step 7: a small diagnosis campaign, three networks that learn, the champion evaluated."""
    args = sys.argv[1:]
    cfg = compose_config(args, experiment="diagnosis_demo")
    with _step("7. Simulate a small diagnosis campaign (1 m excitation, noise, payload)"):
        simulate_campaign(cfg)
        simulate_campaign(compose_config([*DIAGNOSIS_TEST, *args], experiment="diagnosis_demo"))
    with _step("7. Transmissibility features (20 x 1 Hz bands x 42 columns per 500 m window)"):
        build_features(cfg)
    with _parent_run(cfg, "demo: diagnosis protocol") as parent_id:
        for name in STUDY_MODELS:
            with _step(f"7. Train {name} with recipe=learning"):
                train(compose_config([f"model={name}", *args], experiment="diagnosis_demo"))
    with _step("7. Register the best by validation as damperml-diagnosis@champion, evaluate it"):
        versions = tracking.register_champion([str(cfg.tracking.experiment_name)],
                                              uri=tracking.tracking_uri(cfg),
                                              parent_run_id=parent_id)
        for alias, version in versions.items():
            print(f"models:/{tracking.DIAGNOSIS_MODEL_NAME}@{alias} -> version {version.version} "
                  f"(run {version.run_id})")
        out = figures / "evaluate" / "diagnosis-champion"
        ecfg = compose_config([f"evaluate.model_uri=models:/{tracking.DIAGNOSIS_MODEL_NAME}@champion",
                               "features.campaign=demo-diagnosis-test", "evaluate.subset=all",
                               f"evaluate.output_dir={out}", *args], experiment="diagnosis_demo")
        return evaluate(ecfg)


def main() -> None:
    """Console entry point of ``damperml-demo``.

    The arguments are Hydra overrides of the root config; ``--help`` or ``-h`` prints the
    usage and returns. SIGINT and SIGTERM end it with one line and status 130 or 143.
    """
    if print_usage_if_asked("demo", sys.argv[1:]):
        return
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    with handle_interrupts("damperml-demo"):
        _run_demo()


def _run_demo() -> None:
    """The seven steps of the module docstring, on ``sys.argv[1:]`` as overrides."""
    cfg = compose_config(sys.argv[1:])
    figures = Path(cfg.paths.figures_dir).resolve()
    figures.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    physics_analyses(cfg, figures)
    study_pipeline(cfg, figures)
    diagnosis_pipeline(figures)
    store = Path(Path(cfg.paths.root_dir).resolve(), "mlflow.db")
    print(f"\nDone in {time.perf_counter() - t0:.0f} s. Figures and tables: {figures}")
    print(f"Compare the runs in the MLflow UI:\n  .venv/bin/mlflow ui --backend-store-uri sqlite:///{store}")
