"""MLflow tracking helpers (damperml.tracking) on a temporary SQLite store."""

import json
import os

import pandas as pd
import pytest
from omegaconf import OmegaConf

os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")

from damperml import scoring, testing, tracking


@pytest.fixture
def store(tmp_path, sqlite_store, monkeypatch):
    uri = sqlite_store(tmp_path)
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    monkeypatch.delenv(tracking.ENV_PARENT_RUN, raising=False)
    return uri


def _cfg(tmp_path):
    return OmegaConf.create(
        {
            "paths": {"root_dir": str(tmp_path)},
            "model": {"name": "toy", "lr": 0.1},
            "tracking": {
                "uri": "sqlite:////nonexistent/ignored.db",
                "experiment_name": "unit",
                "artifact_location": str(tmp_path / "artifacts"),
                "metrics_flush_every": 2,
            },
        }
    )


def test_flatten_config_dotted_and_resolved():
    cfg = OmegaConf.create(
        {
            "a": {"b": 1, "c": [1, 2], "d": "${a.b}"},
            "hydra": {"x": 1},
            "e": {},
            "long": "x" * 7000,
            "later": "${hydra:runtime.output_dir}",
        }
    )
    flat = tracking.flatten_config(cfg)
    assert flat["a.b"] == "1" and flat["a.c"] == "[1, 2]" and flat["a.d"] == "1"
    assert "hydra.x" not in flat and flat["e"] == "{}"
    assert len(flat["long"]) == tracking.MAX_PARAM_LENGTH
    # outside a Hydra job the hydra resolver cannot run: the text is kept
    assert flat["later"] == "${hydra:runtime.output_dir}"


def test_tracking_uri_env_overrides_and_absolute(monkeypatch):
    cfg = OmegaConf.create({"tracking": {"uri": "sqlite:////abs/store.db"}})
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    assert tracking.tracking_uri(cfg) == "sqlite:////abs/store.db"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", "http://127.0.0.1:5000")
    assert tracking.tracking_uri(cfg) == "http://127.0.0.1:5000"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", "sqlite:///relative.db")
    assert tracking.tracking_uri(cfg) == f"sqlite:///{os.getcwd()}/relative.db"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", "sqlite://")  # in-memory: not shared by jobs
    with pytest.raises(ValueError, match="absolute"):
        tracking.tracking_uri(cfg)


def test_unreachable_server_is_a_clear_error():
    with pytest.raises(tracking.TrackingUnavailableError, match=r"127\.0\.0\.1:9.*unreachable"):
        tracking.check_tracking_uri("http://127.0.0.1:9", timeout_s=2)
    with pytest.raises(tracking.TrackingUnavailableError, match="/proc/nope"):
        tracking.check_tracking_uri("sqlite:////proc/nope/mlflow.db")


def test_run_logs_params_epochs_and_finishes(store, tmp_path):
    from mlflow.tracking import MlflowClient

    with tracking.MLflowRun(_cfg(tmp_path), run_name="ok") as run:
        for epoch in range(1, 6):  # flush every 2 epochs, the last one on exit
            run.log_epoch(epoch, {"train_loss": 1.0 / epoch})
        run.log_metrics({"test_accuracy": 0.5, "skipped": float("nan")})
    client = MlflowClient(store)
    r = client.get_run(run.run_id)
    assert r.info.status == "FINISHED" and r.info.run_name == "ok"
    assert (
        r.data.params["model.lr"] == "0.1" and r.data.params["tracking.experiment_name"] == "unit"
    )
    hist = client.get_metric_history(run.run_id, "train_loss")
    assert sorted((m.step, m.value) for m in hist) == [(e, 1.0 / e) for e in range(1, 6)]
    assert "skipped" not in r.data.metrics and r.data.metrics["test_accuracy"] == 0.5
    exp = client.get_experiment(r.info.experiment_id)
    assert exp.name == "unit" and exp.artifact_location == (tmp_path / "artifacts").as_uri()
    files = [f.path for f in client.list_artifacts(run.run_id, "config")]
    assert files == ["config/resolved_config.yaml"]


@pytest.mark.parametrize("exc", [ValueError("lr must be > 0"), KeyboardInterrupt()])
def test_failed_run_marked_failed_with_reason(store, tmp_path, exc):
    from mlflow.tracking import MlflowClient

    holder = {}
    with pytest.raises(type(exc)), tracking.MLflowRun(_cfg(tmp_path), run_name="bad") as run:
        holder["id"] = run.run_id
        run.log_epoch(1, {"train_loss": 2.0})
        raise exc
    r = MlflowClient(store).get_run(holder["id"])
    assert r.info.status == "FAILED"
    reason = r.data.tags[tracking.FAILURE_TAG]
    assert reason.startswith(type(exc).__name__)
    assert ("lr must be > 0" in reason) if isinstance(exc, ValueError) else "interrupted" in reason
    assert r.data.metrics["train_loss"] == 2.0  # what was logged before the failure is kept
    import mlflow

    assert mlflow.active_run() is None


def test_job_nests_under_parent_from_env(store, tmp_path, monkeypatch):
    from mlflow.tracking import MlflowClient

    client = MlflowClient(store)
    exp = tracking.get_or_create_experiment(store, "sweep", str(tmp_path / "a"))
    assert tracking.get_or_create_experiment(store, "sweep") == exp  # idempotent
    parent = client.create_run(exp, run_name="parent").info.run_id
    monkeypatch.setenv(tracking.ENV_PARENT_RUN, parent)
    with tracking.MLflowRun(_cfg(tmp_path), run_name="child") as run:
        pass
    child = client.get_run(run.run_id)
    # nested under the parent, in the parent's experiment (not tracking.experiment_name)
    assert child.data.tags["mlflow.parentRunId"] == parent and child.info.experiment_id == exp


def _report():
    """Two assessments: Sc1 (true 0) assessed 1 (Overest.), Sc4 (true 2) assessed 2 (Match)."""
    table = pd.DataFrame({"scenario": ["Sc1", "Sc4"], "category": [0, 2], "run_id": ["a", "b"]})
    return scoring.score(table, [1, 2])


def test_plots_and_report_files(tmp_path):
    report = _report()
    files = tracking.write_report_files(report, tmp_path, stem="t")
    assert sorted(f.name for f in files) == [
        "t_confusion.png",
        "t_levels.csv",
        "t_metrics.json",
        "t_passages.csv",
        "t_sections.csv",
        "t_table.csv",
        "t_table.md",
    ]
    levels = pd.read_csv(tmp_path / "t_levels.csv")
    assert levels["level"].tolist() == ["passage", "section", "window"]
    assert levels["assessments"].tolist() == [2, 0, 2]  # no section column: no section level
    assert pd.read_csv(tmp_path / "t_passages.csv")["run_id"].tolist() == ["a", "b"]
    assert (tmp_path / "t_confusion.png").read_bytes()[:4] == b"\x89PNG"
    assert json.loads((tmp_path / "t_metrics.json").read_text())["accuracy"] == 0.5
    assert pd.read_csv(tmp_path / "t_table.csv")["tag"].tolist() == ["Overest.", "Match"]
    png = tracking.plot_learning_curves(
        [
            {
                "epoch": 1,
                "train_loss": 1.0,
                "val_loss": 1.2,
                "train_accuracy": 0.2,
                "val_accuracy": 0.1,
            }
        ],
        tmp_path / "c.png",
    )
    assert png.stat().st_size > 1000


def test_publish_report_writes_logs_and_prints_one_ending(store, tmp_path, capsys):
    from mlflow.tracking import MlflowClient

    report = _report()
    extra = pd.DataFrame({"run_id": ["a", "b"], "predicted": [1, 2]})
    with tracking.MLflowRun(_cfg(tmp_path), run_name="eval") as run:
        out = tracking.publish_report(report, title="toy on v1 (test, 2 samples)", stem="evaluation",
                                      run=run, prefix="eval_", artifact_dir="evaluation",
                                      output_dir=tmp_path / "out", tables={"assessments": extra})
    assert out.run_id == run.run_id and out.output_dir == tmp_path / "out"
    assert sorted(p.name for p in out.files) == sorted(p.name for p in (tmp_path / "out").iterdir())
    assert (tmp_path / "out" / "evaluation_table.md").read_text() == report.markdown()
    assert pd.read_csv(tmp_path / "out" / "evaluation_assessments.csv").equals(extra)
    assert json.loads((tmp_path / "out" / "evaluation_metrics.json").read_text())["accuracy"] == 0.5
    client = MlflowClient(store)
    r = client.get_run(run.run_id)
    assert r.data.metrics["eval_accuracy"] == 0.5 and r.data.metrics["eval_n_overest"] == 1
    logged = {f.path for f in client.list_artifacts(run.run_id, "evaluation")}
    assert {"evaluation/eval_table.md", "evaluation/assessments.csv"} <= logged
    printed = capsys.readouterr().out
    assert "toy on v1 (test, 2 samples):" in printed and report.markdown() in printed
    assert f"written to {tmp_path / 'out'}; MLflow run {run.run_id}" in printed


def test_publish_report_without_run_or_directory_writes_and_logs_nothing(tmp_path, capsys,
                                                                         monkeypatch):
    monkeypatch.chdir(tmp_path)
    with tracking.optional_mlflow_run(False, _cfg(tmp_path), run_name="off") as run:
        assert run is None
        out = tracking.publish_report(_report(), title="t", stem="test", run=run)
    assert out == tracking.PublishedReport(output_dir=None, files=[], run_id=None)
    assert list(tmp_path.iterdir()) == []  # outside a Hydra job no directory is assumed
    assert "no report files written" in capsys.readouterr().out


# -- the model registry: a model carries its features config; champion and challenger --------

FEATURES = {"bins": {"count": 91, "width_hz": 0.22}, "normalisation": "per_channel_max"}


def _registry_cfg(tmp_path, registered=None):
    cfg = _cfg(tmp_path)
    cfg.tracking.registered_model_name = registered
    return cfg


def _training_run(tmp_path, val: dict, test: dict | None = None, registered=None,
                  features=FEATURES, params: dict | None = None) -> str:
    """A finished training run with a logged 1-NN model and the given final metrics."""
    from sklearn.neighbors import KNeighborsClassifier

    from damperml.ml import models

    ds = testing.make_synthetic_dataset(n_per_class=1, seed=0)
    clf = models.SklearnClassifier(KNeighborsClassifier(n_neighbors=1), name="knn1",
                                   standardise=False, input_shape=ds.X.shape[1:])
    clf.fit(ds, None, settings=models.FitSettings(epochs=1, batch_size=8, seed=0))
    with tracking.MLflowRun(_registry_cfg(tmp_path, registered), run_name="knn1",
                            tags={"damperml.kind": "training"}) as run:
        run.log_metrics({f"val_final_{k}": v for k, v in val.items()})
        run.log_metrics({f"test_{k}": v for k, v in (test or {}).items()})
        if params:
            import mlflow

            mlflow.log_params(params)
        info = clf.log_model("model", registered, input_example=ds.X[:2])
        run.log_model_features(features, info, ds)
    return run.run_id


def test_model_carries_its_features_config_by_every_uri(store, tmp_path):
    from mlflow.tracking import MlflowClient

    rid = _training_run(tmp_path, {"passage_accuracy": 0.5}, registered="damperml-toy")
    client = MlflowClient(store)
    assert client.get_run(rid).data.tags[tracking.FEATURES_CONFIG_HASH_TAG] == \
        tracking.features_config_hash(FEATURES)
    version = client.get_model_version("damperml-toy", "1")
    assert json.loads(version.tags[tracking.FEATURES_CONFIG_TAG]) == FEATURES
    assert version.tags["dataset.version"] == "synthetic"
    client.set_registered_model_alias("damperml-toy", "champion", "1")
    for uri in ("models:/damperml-toy@champion", "models:/damperml-toy/1",
                "models:/damperml-toy/latest", f"runs:/{rid}/model"):
        resolved = tracking.resolve_model(uri, store)
        assert resolved.run_id == rid and resolved.features_config == FEATURES, uri
    champion = tracking.resolve_model("models:/damperml-toy@champion", store)
    assert (champion.name, champion.version, champion.alias) == ("damperml-toy", "1", "champion")
    assert champion.load_uri == "models:/damperml-toy/1"
    assert champion.tags()["model.source_run_id"] == rid
    assert champion.tags()["model.registered_version"] == "1"
    with pytest.raises(ValueError, match=r"'damperml-toy' has no alias 'challenger'"):
        tracking.resolve_model("models:/damperml-toy@challenger", store)
    with pytest.raises(ValueError, match="has no version '7'"):
        tracking.resolve_model("models:/damperml-toy/7", store)
    with pytest.raises(ValueError, match="no run '0+'"):
        tracking.resolve_model(f"runs:/{'0' * 32}/model", store)


def test_a_new_champion_keeps_the_old_one_reachable(store, tmp_path):
    """Registering a better run (a retraining, or the demo on the same store) moves
    @champion; the version it leaves gets @previous_champion instead of losing every alias."""
    from mlflow.tracking import MlflowClient

    first = _training_run(tmp_path, {"passage_accuracy": 0.5})
    tracking.register_champion(["unit"], uri=store)
    better = _training_run(tmp_path, {"passage_accuracy": 0.9})
    tracking.register_champion(["unit"], uri=store)
    client = MlflowClient(store)
    name = tracking.DIAGNOSIS_MODEL_NAME
    assert client.get_model_version_by_alias(name, "champion").run_id == better
    assert client.get_model_version_by_alias(name, tracking.PREVIOUS_CHAMPION).run_id == first


def test_validation_figures_of_different_validation_sets_never_compete(store, tmp_path, capsys):
    """A run validated on 3 easy seeds must not beat one validated on 6 others: ranking runs of
    two datasets (or two validation subsets) is refused, naming both; --dataset chooses."""
    old = {"features.version": "diag-v1", "dataset.content_hash": "a" * 64,
           "split.val.seeds": "[9, 10, 11]"}
    new = {"features.version": "diag-v2", "dataset.content_hash": "b" * 64,
           "split.val.seeds": "[54, 55, 56, 57, 58, 59]"}
    easy = _training_run(tmp_path, {"passage_accuracy": 1.0}, params=old)
    fair = _training_run(tmp_path, {"passage_accuracy": 0.9}, params=new)
    with pytest.raises(ValueError, match=r"validated on 2 different sets \(diag-v1 \(aaaaaaaaaaaa\), "
                                         r"validation seeds \[9, 10, 11\]: 1 run\(s\); diag-v2 "
                                         r".*--dataset"):
        tracking.rank_training_runs(["unit"], uri=store)
    assert [r.info.run_id for r in tracking.rank_training_runs(["unit"], uri=store,
                                                              dataset="diag-v2")] == [fair]
    # the same dataset with another validation subset is another set too
    _training_run(tmp_path, {"passage_accuracy": 0.5}, params={**new, "split.val.seeds": "[1]"})
    with pytest.raises(ValueError, match="validation seeds \\[1\\]: 1 run"):
        tracking.rank_training_runs(["unit"], uri=store, dataset="diag-v2")
    # the command line says why and exits 2 instead of a traceback
    assert tracking.main(["--tracking-uri", store, "register-best", "--experiment", "unit"]) == 2
    assert "do not compare" in capsys.readouterr().err
    assert easy


def test_register_champion_by_validation_only_then_promote(store, tmp_path, capsys):
    from mlflow.tracking import MlflowClient

    worse = _training_run(tmp_path, {"passage_accuracy": 0.5, "window_accuracy": 0.9},
                          test={"passage_accuracy": 1.0})  # best on test: must not matter
    second = _training_run(tmp_path, {"passage_accuracy": 0.75, "window_accuracy": 0.6})
    best = _training_run(tmp_path, {"passage_accuracy": 0.75, "window_accuracy": 0.7})
    assert [r.info.run_id for r in tracking.rank_training_runs(["unit"], uri=store)] == [
        best, second, worse]
    out = tracking.register_champion(["unit"], uri=store)
    assert {a: mv.run_id for a, mv in out.items()} == {"champion": best, "challenger": second}
    client = MlflowClient(store)
    name = tracking.DIAGNOSIS_MODEL_NAME
    champion = client.get_model_version_by_alias(name, "champion")
    assert champion.run_id == best
    assert json.loads(champion.tags[tracking.FEATURES_CONFIG_TAG]) == FEATURES
    # registering again moves nothing and adds no version
    tracking.register_champion(["unit"], uri=store)
    assert len(client.search_model_versions(f"name='{name}'")) == 2
    with pytest.raises(Exception, match="previous_champion"):  # nothing has moved yet
        client.get_model_version_by_alias(name, tracking.PREVIOUS_CHAMPION)
    # one command promotes the challenger; the old champion stays reachable
    assert tracking.main(["--tracking-uri", store, "promote"]) == 0
    assert f"models:/{name}@champion -> version {out['challenger'].version}" in \
        capsys.readouterr().out
    assert client.get_model_version_by_alias(name, "champion").run_id == second
    assert client.get_model_version_by_alias(name, "previous_champion").run_id == best
    with pytest.raises(ValueError, match="no alias 'challenger'"):
        tracking.promote(name, uri=store)
    # undoing the promotion swaps the two back (the README's promote --from previous_champion)
    tracking.promote(name, uri=store, from_alias=tracking.PREVIOUS_CHAMPION)
    assert client.get_model_version_by_alias(name, "champion").run_id == best
    assert client.get_model_version_by_alias(name, "previous_champion").run_id == second
    with pytest.raises(ValueError, match="'nosuch' does not exist"):
        tracking.rank_training_runs(["nosuch"], uri=store)
