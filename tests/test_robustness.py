"""damperml-robustness (issue 9 section 7): variants planned, simulated, scored, tabulated."""

import json
import os

import pandas as pd
import pytest
from conftest import compose_config

os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")

from damperml import tracking
from damperml.apps import robustness
from damperml.apps.evaluate import evaluate
from damperml.apps.features import build_features
from damperml.apps.simulate import simulate_campaign
from damperml.apps.train import train
from damperml.runs import read_run


def test_identical_variants_share_a_campaign_and_bad_plans_are_named():
    settings = compose_config("+robustness=default").robustness
    variants = robustness.plan_variants(settings)
    # the reference condition appears on six axes and is one campaign
    reference = {v.campaign for v in variants if len(v.overrides) == len(settings.base)}
    assert len(reference) == 1
    assert len({v.campaign for v in variants}) == len(variants) - 5
    with pytest.raises(ValueError, match="robustness.axes is empty"):
        robustness.plan_variants({"axes": {}})
    with pytest.raises(ValueError, match="axes.speed has no variants"):
        robustness.plan_variants({"axes": {"speed": []}})
    with pytest.raises(ValueError, match=r"axes.speed: variant .* has no `value`"):
        robustness.plan_variants({"axes": {"speed": [{"overrides": []}]}})
    with pytest.raises(ValueError, match=r"select = \['speed', 'sped'\]: unknown axis \['sped'\]"):
        robustness.plan_variants({"axes": {"speed": [{"value": 1}]}, "select": ["speed", "sped"]})
    with pytest.raises(ValueError, match=r"override 'fast' of value 80 is not a Hydra override"):
        robustness.plan_variants({"axes": {"speed": [{"value": 80, "overrides": ["fast"]}]}})


SHORT = ["experiment=diagnosis", "simulate.s_end_m=1000.0", "simulate.scenarios=[Sc1,Sc4]",
         "simulate.n_jobs=1"]


@pytest.fixture(scope="module")
def champion(tmp_path_factory, sqlite_store):
    """A 1-NN on transmissibility windows of a short real campaign, registered as champion."""
    root = tmp_path_factory.mktemp("robust")
    uri = sqlite_store(root)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MLFLOW_TRACKING_URI", uri)
        mp.setenv("DAMPERML_ROOT", str(root))
        mp.delenv(tracking.ENV_PARENT_RUN, raising=False)
        common = [*SHORT, "features.campaign=[train]", "features.version=train-v1",
                  "model=knn1", "tracking.experiment_name=robust"]
        simulate_campaign(compose_config(*common, "simulate.campaign=train",
                                         "simulate.seeds=[0,1,2]", root=root))
        build_features(compose_config(*common, root=root))
        train(compose_config(*common, "trainer=smoke", "split.train.seeds=[0]",
                             "split.val.seeds=[1]", "split.test.seeds=[2]", root=root))
        tracking.register_champion(["robust"], uri=uri)
        yield root


def test_every_variant_simulated_as_asked_and_scored_like_evaluate(champion, tmp_path):
    root = champion
    out = tmp_path / "robust"
    base = ["simulate=diagnosis_test", "simulate.seeds=[100]", "simulate.speeds_kmh=[100.0]"]
    axes = ["+robustness.axes.speed_short=[{value: 100, overrides: []}, "
            "{value: 130, overrides: ['simulate.speeds_kmh=[130.0]']}]",
            "+robustness.axes.noise_short=[{value: 0.0, overrides: ['simulate.sensor_noise=null']}, "
            "{value: 0.05, overrides: []}]"]
    table = robustness.run_robustness([
        f"robustness.base=[{','.join(repr(b) for b in base)}]", *axes,
        "robustness.select=[speed_short,noise_short]", "robustness.detector_sections=[1]", f"robustness.output_dir={out}",
        f"paths.root_dir={root}", *SHORT])
    assert list(table.columns) == list(robustness.RESULT_COLUMNS)
    assert len(table) == 4 * 2  # 4 variants x (classifier, bank)
    assert set(table["method"]) == {"classifier", "kalman_bank"}
    assert (table["n_runs"] == 2).all()  # Sc1, Sc4 at one speed, one seed
    # the variants' runs were simulated with the variant's conditions
    for _, row in table[table["method"] == "classifier"].iterrows():
        metas = [read_run(p).meta for p in (root / "data" / "raw" / row["campaign"]).glob("*.npz")]
        assert len(metas) == 2
        speed = 130.0 if row["value"] == 130 else 100.0
        assert all(m["speed_kmh"] == pytest.approx(speed) for m in metas)
        noisy = not (row["axis"] == "noise_short" and row["value"] == 0.0)
        assert all((m.get("sensor_noise") is not None) == noisy for m in metas)
    # the shared reference condition is scored once: the same campaign and numbers on both axes
    ref = table[(table["value"].isin([100, 0.05])) & (table["method"] == "classifier")]
    assert ref["campaign"].nunique() == 1
    assert ref["passage_accuracy"].nunique() == 1
    # the classifier's row is what damperml-evaluate reports on that campaign
    campaign = ref["campaign"].iloc[0]
    direct = evaluate(compose_config(
        *SHORT, "evaluate.model_uri=models:/damperml-diagnosis@champion",
        f"features.campaign=[{campaign}]", "evaluate.subset=all", "evaluate.data=campaign",
        "evaluate.log_to_mlflow=false", f"evaluate.output_dir={tmp_path / 'direct'}",
        root=root))["report"].headline_metrics()
    assert direct["passage_accuracy"] == pytest.approx(ref["passage_accuracy"].iloc[0])
    assert direct["window_accuracy"] == pytest.approx(ref["window_accuracy"].iloc[0])
    written = pd.read_csv(out / "robustness.csv")
    assert len(written) == len(table)
    assert (out / "robustness.png").stat().st_size > 0 and (out / "robustness.md").is_file()
    metrics = json.loads((out / "variants" / campaign / "classifier" / "metrics.json").read_text())
    assert metrics["n_passages"] == 2
