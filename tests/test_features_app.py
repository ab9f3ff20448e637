"""The damperml-features Hydra app, its configs and the DVC pipeline definition."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import compose_config
from omegaconf import OmegaConf

from damperml.apps.features import (
    build_features,
    campaign_names,
    manifest_features_config,
)
from damperml.io import PROJECT_ROOT
from damperml.ml.datasets import load_dataset, split_dataset
from damperml.ml.features import FeatureConfig
from damperml.runs import write_run
from damperml.testing import make_synthetic_run

REPO = PROJECT_ROOT


def _cfg(root: Path, *overrides: str):
    return compose_config(*overrides, root=root)


def _raw_runs(root: Path, campaign: str, seeds=(0,)) -> None:
    for scenario, category in (("Sc1", 0), ("Sc4", 2)):
        for speed in (100.0, 160.0):
            for seed in seeds:
                run_id = f"{scenario}-v{int(speed)}-s{seed}"
                arrays, meta = make_synthetic_run(run_id, scenario=scenario, category=category,
                                                  speed_kmh=speed, seed=seed, campaign=campaign)
                write_run(root / "data" / "raw" / campaign / f"{run_id}.npz", arrays, meta)


def test_study_and_extended_configs_compose(tmp_path):
    study = _cfg(tmp_path)
    fc = FeatureConfig.from_mapping(OmegaConf.to_container(study.features))
    assert (study.features.version, study.features.campaign) == ("study-v2", "study")
    assert fc.n_bins == 91 and fc.bin_width_hz == 0.22 and fc.normalisation == "per_channel_max"
    assert fc.windows.length_m is None
    assert dict(OmegaConf.to_container(study.split)) == {
        "train": {"sections": [1, 2, 3, 4]}, "val": {"sections": [6]}, "test": {"sections": [5]}}
    ext = _cfg(tmp_path, "features=extended", "split=extended")
    fe = FeatureConfig.from_mapping(OmegaConf.to_container(ext.features))
    assert (ext.features.version, ext.features.campaign) == ("extended-v2", "extended")
    assert fe.windows.length_m == 500.0 and fe.welch == fc.welch
    assert set(ext.split.test.seeds).isdisjoint(ext.split.train.seeds)


def test_app_builds_skips_and_refuses(tmp_path):
    _raw_runs(tmp_path, "study")
    out = build_features(_cfg(tmp_path))
    assert out == tmp_path / "data" / "features" / "study-v2"
    ds = load_dataset(tmp_path / "data" / "features", "study-v2")
    assert ds.X.shape == (4 * 6, 91, 36)
    parts = split_dataset(ds, _cfg(tmp_path).split)  # the composed DictConfig works directly
    assert {k: sorted(set(v.table["section"])) for k, v in parts.items()} == {
        "train": [1, 2, 3, 4], "val": [6], "test": [5]}
    before = (out / "manifest.json").read_bytes()
    assert build_features(_cfg(tmp_path)) == out and (out / "manifest.json").read_bytes() == before
    with pytest.raises(FileExistsError, match="new version"):
        build_features(_cfg(tmp_path, "features.normalisation=log10_standardised"))
    alt = build_features(_cfg(tmp_path, "features.normalisation=log10_standardised",
                   "features.version=study-log-v1"))
    assert not np.allclose(load_dataset(alt.parent, "study-log-v1").X, ds.X)
    with pytest.raises(FileNotFoundError, match="damperml-simulate"):
        build_features(_cfg(tmp_path, "features=extended"))


def test_one_campaign_as_a_list_is_the_same_dataset_and_the_manifest_config_is_known(tmp_path):
    """`features.campaign=[study]` changes nothing: bit-identical to `features.campaign=study`."""
    _raw_runs(tmp_path, "study")
    one = build_features(_cfg(tmp_path))
    listed = build_features(_cfg(tmp_path, "features.campaign=[study]", "features.version=l-v1"))
    assert (one / "X.npy").read_bytes() == (listed / "X.npy").read_bytes()
    assert (one / "table.csv").read_bytes() == (listed / "table.csv").read_bytes()
    ds = load_dataset(one.parent, "study-v2")
    assert ds.content_hash == load_dataset(one.parent, "l-v1").content_hash
    # what a model trained on it carries, and what damperml-evaluate compares requests with
    assert ds.features_config == manifest_features_config(_cfg(tmp_path).features)
    assert manifest_features_config(_cfg(tmp_path, "features.campaign=x").features) == \
        ds.features_config
    assert manifest_features_config(_cfg(tmp_path, "features.bins.count=45").features) != \
        ds.features_config
    with pytest.raises(ValueError, match="twice"):
        campaign_names(["a", "a"])
    with pytest.raises(ValueError, match="features.campaign"):
        campaign_names([])


def test_several_campaigns_one_dataset_with_campaign_qualified_runs(tmp_path):
    """Two campaigns with equal run names (scenario, speed, seed) become one dataset."""
    single = {}
    for campaign in ("diag-a", "diag-b"):
        _raw_runs(tmp_path, campaign)
        path = build_features(_cfg(tmp_path, f"features.campaign={campaign}",
                                   f"features.version={campaign}"))
        single[campaign] = load_dataset(path.parent, campaign)
    out = build_features(_cfg(tmp_path, "features.campaign=[diag-a,diag-b]",
                              "features.version=diag-v1"))
    ds = load_dataset(out.parent, "diag-v1")
    assert len(ds) == len(single["diag-a"]) + len(single["diag-b"]) == 48
    assert ds.table["run_id"].nunique() == 8  # 4 run names in each campaign, kept apart
    assert set(ds.table["run_id"]) == {f"{c}/{r}" for c in ("diag-a", "diag-b")
                                       for r in single[c].table["run_id"]}
    assert set(ds.source_runs) == set(ds.table["run_id"])
    for campaign, part in single.items():
        rows = ds.table["campaign"] == campaign
        np.testing.assert_array_equal(ds.X[rows.to_numpy()], part.X)  # the same features
        assert ds.table.loc[rows, "run_hash"].tolist() == part.table["run_hash"].tolist()
    assert ds.features_config == single["diag-a"].features_config
    # a campaign split shares sections and seeds, never a sample
    parts = split_dataset(ds, {"train": {"campaigns": ["diag-a"]},
                               "test": {"campaigns": ["diag-b"], "sections": [5]}})
    assert set(parts["train"].table["campaign"]) == {"diag-a"}
    assert set(parts["test"].table["campaign"]) == {"diag-b"} and len(parts["test"]) == 4
    assert build_features(_cfg(tmp_path, "features.campaign=[diag-a,diag-b]",
                               "features.version=diag-v1")) == out  # identical: skipped
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".")]  # no temp left
    with pytest.raises(FileNotFoundError, match="'diag-c'"):
        build_features(_cfg(tmp_path, "features.campaign=[diag-a,diag-c]",
                            "features.version=diag-v2"))


def test_extended_windows_from_app(tmp_path):
    _raw_runs(tmp_path, "extended", seeds=(0, 100))
    out = build_features(_cfg(tmp_path, "features=extended", "features.windows.length_m=100"))
    ds = load_dataset(out.parent, "extended-v2")
    per_run = ds.table[ds.table["run_id"] == "Sc1-v100-s0"]
    # sections of 300, 120, 140, 140, 150, 150 m in 100 m windows with 50 m hop
    assert per_run.groupby("section").size().tolist() == [5, 1, 1, 1, 2, 2]
    parts = split_dataset(ds, _cfg(tmp_path, "split=extended").split)
    assert set(parts["test"].table["seed"]) == {100} and set(parts["train"].table["seed"]) == {0}


def test_cli_runs_on_a_composed_params_file_as_dvc_does(tmp_path):
    """`damperml-features --config-dir=. --config-name=params`, the dvc.yaml command."""
    _raw_runs(tmp_path, "study")
    cfg = _cfg(tmp_path, "features.version=cli-v1")
    OmegaConf.resolve(cfg)
    (tmp_path / "params.yaml").write_text(OmegaConf.to_yaml(cfg))
    exe = Path(sys.executable).with_name("damperml-features")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "damperml.apps.features"]
    proc = subprocess.run(
        [*cmd, "--config-dir=.", "--config-name=params", f"hydra.run.dir={tmp_path / 'hydra'}"],
        check=False, cwd=tmp_path, capture_output=True, text=True, timeout=120,
        env={**os.environ, "MLFLOW_DISABLE_TELEMETRY": "true"},
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert len(load_dataset(tmp_path / "data" / "features", "cli-v1")) == 24


def test_dvc_pipeline_refers_to_real_config_and_code(tmp_path):
    dvc = yaml.safe_load((REPO / "dvc.yaml").read_text())
    cfg = OmegaConf.to_container(_cfg(tmp_path), resolve=True)

    def lookup(dotted):
        node = cfg
        for part in dotted.split("."):
            node = node[part]
        return node

    stage = dvc["stages"]["features"]
    assert stage["cmd"].split()[0] == "damperml-features"
    assert "damperml-features" in (REPO / "pyproject.toml").read_text()
    for dep in stage["deps"]:
        path = re.sub(r"\$\{([^}]+)\}", lambda m: str(lookup(m.group(1))), dep)
        assert path.startswith("data/") or (REPO / path).is_file(), path
    for s in (dvc["stages"]["simulate"], dvc["stages"]["features"]):  # the rest: test_dvc.py
        for key in s["params"]:
            lookup(key)  # every tracked parameter exists in the composed config
        for out in s["outs"]:
            (name,) = out if isinstance(out, dict) else [out]
            assert re.sub(r"\$\{([^}]+)\}", lambda m: str(lookup(m.group(1))), name) in (
                "data/raw/study", "data/features/study-v2")
    assert dvc["stages"]["features"]["deps"][-1] == "data/raw"  # all campaigns: may be a list
    dvc_config = (REPO / ".dvc" / "config").read_text()
    assert re.search(r"analytics\s*=\s*false", dvc_config)
    assert re.search(r"\[hydra\][^\[]*enabled\s*=\s*true", dvc_config)
