"""damperml-train / damperml-evaluate end to end on tiny synthetic datasets and a tmp store."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import compose_config
from hydra.errors import HydraException, MissingConfigException

os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")

from damperml import scoring, testing, tracking
from damperml.apps import evaluate as evaluate_app
from damperml.apps import train as train_app
from damperml.apps.features import build_features
from damperml.ml import datasets, models
from damperml.runs import write_run

SMALL = ["trainer=smoke", "model.net.hidden=[16]"]


def fewer_bins(ds, n_bins, version):
    """``ds`` cut to its first ``n_bins`` bins (a dataset of other features)."""
    return datasets.FeatureDataset(X=ds.X[:, :n_bins].copy(), table=ds.table,
                                   freqs_hz=ds.freqs_hz[:n_bins], channels=ds.channels,
                                   version=version, content_hash="x")


@pytest.fixture(scope="module")
def project(tmp_path_factory, sqlite_store):
    """A project root with tiny datasets and a fresh store; env points the apps at it."""
    root = tmp_path_factory.mktemp("project")
    feats = root / "data" / "features"
    ds = testing.make_synthetic_dataset(n_per_class=2, seed=0)  # 120 samples, seeds 0 and 1
    testing.write_fixture_dataset(ds, feats, "tiny")
    ext = testing.make_synthetic_dataset(n_per_class=2, seed=1)
    ext.table["seed"] = ext.table["seed"].replace({1: 100})  # held-out seed of split=extended
    testing.write_fixture_dataset(ext, feats, "tiny-ext")
    testing.write_fixture_dataset(fewer_bins(ext, 10, "tiny-band"), feats, "tiny-band")
    nan = testing.make_synthetic_dataset(n_per_class=1, seed=2)
    nan.X[0, 0, 0] = np.nan
    testing.write_fixture_dataset(nan, feats, "tiny-nan")
    testing.write_fixture_dataset(fewer_bins(ds, 45, "tiny-45"), feats, "tiny-45")
    uri = sqlite_store(root)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MLFLOW_TRACKING_URI", uri)
        mp.setenv("DAMPERML_ROOT", str(root))
        mp.delenv(tracking.ENV_PARENT_RUN, raising=False)
        yield {"root": root, "uri": uri}


def cfg_for(root, *overrides, hydra_cfg=False):
    return compose_config(*overrides, root=root, hydra_cfg=hydra_cfg)


def all_runs(uri):
    from mlflow.tracking import MlflowClient

    client = MlflowClient(uri)
    exps = [e.experiment_id for e in client.search_experiments()]
    return client.search_runs(exps)


@pytest.fixture(scope="module")
def paper_run(project):
    cfg = cfg_for(project["root"], "experiment=paper", "features.version=tiny", *SMALL)
    return train_app.train(cfg)


def test_experiment_configs_compose(project):
    root = project["root"]
    paper = cfg_for(root, "experiment=paper", hydra_cfg=True)
    assert paper.trainer.epochs == 1000 and paper.trainer.early_stopping_patience is None
    assert paper.model.name == "mlp1" and paper.model.optimiser._target_ == "torch.optim.SGD"
    assert dict(paper.split.train) == {"sections": [1, 2, 3, 4]}
    assert list(paper.split.val.sections) == [6] and list(paper.split.test.sections) == [5]
    assert paper.tracking.uri == f"sqlite:///{root}/mlflow.db"
    # a model given on the command line wins over the experiment's default
    assert list(cfg_for(root, "experiment=paper", "model=mlp3").model.net.hidden) == [1638, 410, 68]
    ext = cfg_for(root, "experiment=extended", hydra_cfg=True)
    choices = ext.hydra.runtime.choices
    assert (choices["features"], choices["split"], choices["simulate"]) == ("extended",) * 3
    assert ext.trainer.early_stopping_patience >= 1 and ext.trainer.restore_best
    assert ext.tracking.experiment_name == "damperml-extended"
    # the hydra group: run directories under the project root, the multirun callback
    assert paper.hydra.run.dir.startswith(f"{root}/outputs/")
    assert paper.hydra.sweep.dir.startswith(f"{root}/multirun/")
    callback = paper.hydra.callbacks.mlflow_sweep
    assert callback._target_ == "damperml.tracking.MLflowSweepCallback"
    assert list(callback.job_names) == ["train"]
    # the evaluate group, separate from the logger settings
    assert dict(paper.evaluate) == {"model_uri": None, "data": "auto", "subset": "all",
                                    "output_dir": None, "log_to_mlflow": True}
    assert "evaluate" not in paper.tracking


def test_paper_run_logs_everything(project, paper_run):
    from mlflow.tracking import MlflowClient

    client = MlflowClient(project["uri"])
    run = client.get_run(paper_run["run_id"])
    assert run.info.status == "FINISHED"
    assert client.get_experiment(run.info.experiment_id).name == "damperml-paper"
    p = run.data.params
    assert p["model.name"] == "mlp1" and p["trainer.epochs"] == "3" and p["seed"] == "0"
    assert p["split.test.sections"] == "[5]" and p["dataset.version"] == "tiny"
    ds = datasets.load_dataset(project["root"] / "data" / "features", "tiny")
    assert run.data.tags["dataset.content_hash"] == ds.content_hash
    assert "git_commit" in run.data.tags
    m = run.data.metrics
    for key in (
        "test_accuracy",
        "test_n_underest",
        "test_n_overest",
        "test_cost_score",
        "test_balanced_accuracy",
        "test_scenario_accuracy",
        "val_final_accuracy",
        "test_passage_accuracy",
        "test_section_accuracy",
        "test_window_accuracy",
        "test_cell_accuracy",
        "test_combined_accuracy",
        "test_underestimated_cells",
        "test_overestimated_cells",
        "test_n_passages",
        "val_final_passage_accuracy",
    ):
        assert key in m
    assert m["n_train"] == 80 and m["n_val"] == 20 and m["n_test"] == 20
    assert m["test_n_match"] + m["test_n_overest"] + m["test_n_underest"] == 20
    assert m["test_accuracy"] == pytest.approx(paper_run["test"].metrics["window_accuracy"])
    for key in ("train_loss", "train_accuracy", "val_loss", "val_accuracy"):
        assert [h.step for h in client.get_metric_history(run.info.run_id, key)] == [1, 2, 3]
    files = {f.path for f in client.list_artifacts(run.info.run_id, "scoring")}
    assert {
        "scoring/test_table.csv",
        "scoring/test_table.md",
        "scoring/test_confusion.png",
        "scoring/learning_curves.png",
        "scoring/val_final_table.csv",
    } <= files
    assert {f.path for f in client.list_artifacts(run.info.run_id, "config")} == {
        "config/resolved_config.yaml"
    }
    versions = client.search_model_versions("name='damperml-mlp1'")
    assert [v.run_id for v in versions] == [run.info.run_id]
    # the model carries the features config of the dataset it was trained on
    assert tracking.FEATURES_CONFIG_ARTIFACT in {f.path for f in client.list_artifacts(
        run.info.run_id)}
    assert json.loads(versions[0].tags[tracking.FEATURES_CONFIG_TAG]) == ds.features_config
    assert tracking.resolve_model("models:/damperml-mlp1/1").features_config == \
        ds.features_config == {"test_fixture": "tiny"}
    from mlflow.models import get_model_info

    info = get_model_info("models:/damperml-mlp1/1")
    assert info.signature.inputs.inputs[0].shape == (-1, 91, 36)
    assert info.saved_input_example_info is not None


def test_evaluate_registered_and_run_model_reproduces_test(project, paper_run, tmp_path):
    test_metrics = paper_run["test"].metrics
    for uri in ("models:/damperml-mlp1/1", paper_run["run_id"]):
        cfg = cfg_for(
            project["root"],
            "experiment=paper",
            "features.version=tiny",
            f"evaluate.model_uri={uri}",
            "evaluate.subset=test",
            f"evaluate.output_dir={tmp_path / 'eval'}",
        )
        out = evaluate_app.evaluate(cfg)
        assert out["report"].metrics == pytest.approx(test_metrics, nan_ok=True)
        assert (tmp_path / "eval" / "evaluation_table.md").read_text() == paper_run[
            "test"
        ].markdown()
    runs = [r for r in all_runs(project["uri"]) if r.data.tags.get("damperml.kind") == "evaluation"]
    assert len(runs) == 2 and all(r.info.status == "FINISHED" for r in runs)
    assert runs[0].data.metrics["eval_accuracy"] == pytest.approx(test_metrics["window_accuracy"])
    with pytest.raises(ValueError, match="model_uri"):
        evaluate_app.evaluate(cfg_for(project["root"], "features.version=tiny"))


def test_evaluate_writes_metrics_json_and_logs_the_resolved_model(project, paper_run, tmp_path):
    out = evaluate_app.evaluate(cfg_for(
        project["root"], "experiment=paper", "features.version=tiny",
        "evaluate.model_uri=models:/damperml-mlp1/latest", "evaluate.subset=test",
        f"evaluate.output_dir={tmp_path}"))
    assert out["data"] == "dataset" and out["model"].version == "1"
    metrics = json.loads((tmp_path / evaluate_app.METRICS_FILE).read_text())
    assert list(metrics) == list(scoring.HEADLINE_METRICS)
    assert metrics["passage_accuracy"] == pytest.approx(
        paper_run["test"].metrics["passage_accuracy"])
    assert metrics["n_windows"] == 20 and metrics["n_cells"] == 10  # 5 scenarios x 2 speeds
    from mlflow.tracking import MlflowClient

    run = MlflowClient(project["uri"]).get_run(out["run_id"])
    tags = run.data.tags
    assert (tags["model.registered_name"], tags["model.registered_version"]) == (
        "damperml-mlp1", "1")
    assert tags["model.source_run_id"] == paper_run["run_id"]
    assert tags["model_uri"] == "models:/damperml-mlp1/latest"
    assert run.data.metrics["passage_accuracy"] == pytest.approx(metrics["passage_accuracy"])
    assert run.data.metrics["eval_passage_accuracy"] == run.data.metrics["passage_accuracy"]


def test_training_choices_never_see_the_test_subset(project):
    """Early stopping on val: the same train/val with another test subset trains the same."""
    results = []
    for test_filter in ([], ["+split.test.speed_kmh_range=[150,170]"]):
        cfg = cfg_for(project["root"], "experiment=extended", "features.version=tiny-ext",
                      "tracking.log_model=false", "trainer=smoke", "trainer.epochs=8",
                      "trainer.early_stopping_patience=2", "trainer.restore_best=true",
                      "model.net.hidden=[16]", *test_filter)
        results.append(train_app.train(cfg))
    a, b = results
    assert a["test"].metrics["n_windows"] == 2 * b["test"].metrics["n_windows"]
    assert a["model"].history == b["model"].history
    assert a["model"].best_epoch_ == b["model"].best_epoch_
    assert a["val"].metrics == pytest.approx(b["val"].metrics, nan_ok=True)


def _diagnosis_campaigns(root):
    """Raw runs of a training campaign (seeds 0-2) and a held-out one (seed 100)."""
    for campaign, seeds in (("diag", (0, 1, 2)), ("diag-test", (100,))):
        for scenario, category in (("Sc1", 0), ("Sc4", 2), ("Sc7", 3)):
            for speed in (100.0, 160.0):
                for seed in seeds:
                    run_id = f"{scenario}-v{int(speed)}-s{seed}"
                    arrays, meta = testing.make_synthetic_run(
                        run_id, scenario=scenario, category=category, speed_kmh=speed,
                        seed=seed, campaign=campaign)
                    write_run(root / "data" / "raw" / campaign / f"{run_id}.npz", arrays, meta)


def test_champion_evaluated_on_a_campaign_nobody_trained_on(project, tmp_path):
    """Train on held-out seeds, register the champion, evaluate it on the test campaign."""
    root = project["root"]
    _diagnosis_campaigns(root)
    common = ["features.version=diag-both", "model=knn1", "tracking.experiment_name=diag",
              "tracking.registered_model_name=null"]
    build_features(cfg_for(root, "features.campaign=[diag,diag-test]", *common))
    split = ["split=diagnosis", "split.train.seeds=[0,1]", "split.val.seeds=[2]"]
    trained = train_app.train(cfg_for(root, *common, *split, "trainer=smoke"))
    assert set(trained["test"].passages["run_id"].str.split("/").str[0]) == {"diag-test"}
    champion = tracking.register_champion(["diag"])["champion"]
    assert champion.run_id == trained["run_id"]
    out_dir = tmp_path / "eval"
    cfg = cfg_for(root, "evaluate.model_uri=models:/damperml-diagnosis@champion",
                  "features.campaign=diag-test", "evaluate.subset=all",
                  f"evaluate.output_dir={out_dir}", hydra_cfg=True)
    out = evaluate_app.evaluate(cfg)
    # the model's features (study-like, its own config) built from the held-out runs
    assert out["data"] == "campaign" and out["dataset"].version.startswith("diag-test-eval-")
    trained_on = datasets.load_dataset(root / "data" / "features", "diag-both")
    assert out["dataset"].features_config == trained_on.features_config
    assert set(out["dataset"].table["campaign"]) == {"diag-test"}
    metrics = json.loads((out_dir / "metrics.json").read_text())
    test = trained["test"].metrics
    for key in scoring.HEADLINE_METRICS:  # the test subset of training, scored again
        assert metrics[key] == pytest.approx(test[key], nan_ok=True), key
    assert (out_dir / "evaluation_table.md").is_file()
    assert metrics["n_passages"] == 6 and metrics["n_cells"] == 6
    versions = datasets.available_versions(root / "data" / "features")
    cfg.evaluate.log_to_mlflow = False
    evaluate_app.evaluate(cfg)  # again: the dataset is reused, not rebuilt under a new name
    assert datasets.available_versions(root / "data" / "features") == versions
    # a features config asked for on the command line must be the model's
    with pytest.raises(ValueError, match=r"mismatch \(keys \['bins'\]\).*was trained on .*\"count\":91.*\"count\":45"):
        evaluate_app.evaluate(cfg_for(root, "evaluate.model_uri=models:/damperml-diagnosis@champion",
                                      "features.campaign=diag-test", "features.bins.count=45",
                                      f"evaluate.output_dir={out_dir}", hydra_cfg=True))
    with pytest.raises(ValueError, match=r"'tiny' has \{\"test_fixture\""):
        evaluate_app.evaluate(cfg_for(root, "evaluate.model_uri=models:/damperml-diagnosis/1",
                                      "evaluate.data=dataset", "features.version=tiny"))


def test_extended_smoke_train(project):
    cfg = cfg_for(
        project["root"],
        "experiment=extended",
        "features.version=tiny-ext",
        "tracking.log_model=false",
        *SMALL,
    )
    result = train_app.train(cfg)
    assert set(result["test"].scenarios["scenario"]) == {"Sc1", "Sc3", "Sc4", "Sc7", "Sc8"}
    # test = section 5 of the held-out seed 100 only: 5 categories x 2 speeds
    assert result["test"].metrics["n_windows"] == 10
    assert set(result["test"].passages["run_id"].str.endswith("-s1")) == {True}
    from mlflow.tracking import MlflowClient

    run = MlflowClient(project["uri"]).get_run(result["run_id"])
    assert run.info.status == "FINISHED" and run.data.params["model.name"] == "mlp1_std"


@pytest.mark.parametrize("model", ["mlp1_std", "cnn1d", "logreg_log"])
def test_extended_band_trains_any_model_on_ten_bins(project, model):
    """`experiment=extended_band model=mlp1_std` (or cnn1d) once failed: the experiment set
    an input shape only the scikit-learn models took. The shape now comes from the data."""
    cfg = cfg_for(project["root"], "experiment=extended_band", f"model={model}",
                  "features.version=tiny-band", "tracking.log_model=false", "trainer=smoke")
    result = train_app.train(cfg)
    assert tuple(result["model"].input_shape) == (10, 36)
    assert result["test"].metrics["n_windows"] == 10  # section 5 of held-out seed 100


def test_model_shape_follows_the_dataset(project):
    cfg = cfg_for(project["root"], "experiment=paper", "features.version=tiny-45",
                  "features.bins.count=45", "tracking.log_model=false", *SMALL)
    result = train_app.train(cfg)
    assert result["model"].net.layers[1].in_features == 45 * 36


def test_same_seed_same_metrics(project):
    from mlflow.tracking import MlflowClient

    client = MlflowClient(project["uri"])
    runs = []
    for seed in (7, 7, 8):
        cfg = cfg_for(
            project["root"],
            "experiment=paper",
            "features.version=tiny",
            "tracking.log_model=false",
            f"seed={seed}",
            *SMALL,
        )
        rid = train_app.train(cfg)["run_id"]
        r = client.get_run(rid)
        hist = [
            m.value
            for m in sorted(client.get_metric_history(rid, "train_loss"), key=lambda m: m.step)
        ]
        runs.append((r.data.metrics, hist))
    assert runs[0] == runs[1]
    assert runs[0][1] != runs[2][1]


def test_nan_loss_and_interrupt_mark_run_failed(project, monkeypatch):
    before = {r.info.run_id for r in all_runs(project["uri"])}
    cfg = cfg_for(project["root"], "experiment=paper", "features.version=tiny-nan", *SMALL)
    with pytest.raises(models.TrainingDivergedError):
        train_app.train(cfg)

    def interrupted(self, *a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(models.TorchClassifier, "fit", interrupted)
    with pytest.raises(KeyboardInterrupt):
        train_app.train(
            cfg_for(project["root"], "experiment=paper", "features.version=tiny", *SMALL)
        )
    new = [r for r in all_runs(project["uri"]) if r.info.run_id not in before]
    assert sorted(r.info.status for r in new) == ["FAILED", "FAILED"]
    reasons = sorted(r.data.tags[tracking.FAILURE_TAG] for r in new)
    assert reasons[0].startswith("KeyboardInterrupt")
    assert reasons[1].startswith("TrainingDivergedError") and "nan" in reasons[1]


def test_bad_input_clear_error_nothing_logged(project, monkeypatch):
    root = project["root"]
    before = len(all_runs(project["uri"]))
    with pytest.raises(MissingConfigException, match="model/nosuch"):
        cfg_for(root, "model=nosuch")
    with pytest.raises(HydraException, match="experiment/nosuch"):
        cfg_for(root, "experiment=nosuch")
    with pytest.raises(FileNotFoundError, match=r"'v-missing'.*available.*tiny"):
        train_app.train(cfg_for(root, "experiment=paper", "features.version=v-missing", *SMALL))
    with pytest.raises(ValueError, match=r"'tiny-45'.*\(120, 45, 36\).*features.bins.count = 91"):
        train_app.train(cfg_for(root, "experiment=paper", "features.version=tiny-45", *SMALL))
    with pytest.raises(ValueError, match="model 'mlp1' could not be built.*hidden"):
        train_app.train(
            cfg_for(root, "features.version=tiny", "trainer=smoke", "model.net.hidden=[0]")
        )
    monkeypatch.setenv("MLFLOW_TRACKING_URI", "http://127.0.0.1:9")
    with pytest.raises(tracking.TrackingUnavailableError, match="127.0.0.1:9"):
        train_app.train(cfg_for(root, "experiment=paper", "features.version=tiny", *SMALL))
    monkeypatch.setenv("MLFLOW_TRACKING_URI", project["uri"])
    assert len(all_runs(project["uri"])) == before


@pytest.mark.slow
def test_multirun_joblib_parent_with_child_per_job(project, tmp_path):
    from mlflow.tracking import MlflowClient

    cmd = [
        sys.executable,
        "-m",
        "damperml.apps.train",
        "-m",
        "experiment=paper",
        "model=mlp1,knn1",
        "trainer=smoke",
        "features.version=tiny",
        "tracking.experiment_name=sweep",
        "hydra/launcher=joblib",
        "hydra.launcher.n_jobs=2",
        f"hydra.sweep.dir={tmp_path / 'multirun'}",
        f"paths.root_dir={project['root']}",
    ]
    env = {**os.environ, "MLFLOW_TRACKING_URI": project["uri"]}
    proc = subprocess.run(
        cmd, check=False, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    client = MlflowClient(project["uri"])
    exp = client.get_experiment_by_name("sweep")
    runs = client.search_runs([exp.experiment_id])
    parents = [r for r in runs if r.data.tags.get("damperml.kind") == "multirun"]
    assert len(parents) == 1 and parents[0].info.status == "FINISHED"
    pid = parents[0].info.run_id
    children = [r for r in runs if r.data.tags.get("mlflow.parentRunId") == pid]
    assert sorted(r.info.run_name for r in children) == ["knn1", "mlp1"]
    assert all(r.info.status == "FINISHED" and "test_accuracy" in r.data.metrics for r in children)
    assert sorted(r.data.tags["hydra.job.num"] for r in children) == ["0", "1"]
    assert len(runs) == 3
    assert parents[0].data.metrics["n_children"] == 2
    assert {f.path for f in client.list_artifacts(pid, "multirun")} == set(
        tracking.COMPARISON_ARTIFACTS)  # children.csv, children.md, comparison.png
    assert (tmp_path / "multirun" / tracking.PARENT_RUN_FILE).read_text() == pid


def test_registered_model_alias_moves_to_each_new_version(project):
    """`tracking.registered_model_alias=dvc`: later steps name the version by alias, not latest."""
    from mlflow.tracking import MlflowClient

    common = ["experiment=paper", "features.version=tiny", "trainer=smoke", "model=knn1",
              "tracking.registered_model_name=damperml-alias-probe",
              "tracking.registered_model_alias=dvc"]
    first = train_app.train(cfg_for(project["root"], *common))
    client = MlflowClient(project["uri"])
    v1 = client.get_model_version_by_alias("damperml-alias-probe", "dvc")
    assert v1.run_id == first["run_id"]
    second = train_app.train(cfg_for(project["root"], *common, "seed=1"))
    v2 = client.get_model_version_by_alias("damperml-alias-probe", "dvc")
    assert v2.run_id == second["run_id"] and int(v2.version) == int(v1.version) + 1
