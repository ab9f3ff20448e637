"""The DVC pipeline (dvc.yaml, params.yaml, .dvc/config) against the Hydra config tree.

What would break if the pipeline were wrong: a params.yaml that no longer is the composition of
conf/ (the stages would run on stale values), a stage depending on a file that does not exist,
a DAG that does not resolve, a train/evaluate stage whose composed config differs from the
app's own composition for the same model, an experiment override DVC cannot compose.
"""

from __future__ import annotations

import os
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from conftest import compose_config
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

REPO = Path(__file__).resolve().parents[1]
CONF = REPO / "conf"
DVC = Path(sys.executable).parent / "dvc"
REGENERATE = (
    "env -u DAMPERML_ROOT .venv/bin/python -c \"import os; from dvc.utils.hydra import "
    "compose_and_dump as c; c('params.yaml', os.path.abspath('conf'), None, 'config', '.', [])\""
)
"""The command that writes params.yaml (the call `dvc exp run` makes), see docs/features.md."""


def _compose_like_dvc(out: Path, overrides: list[str]) -> str:
    from dvc.utils.hydra import compose_and_dump

    compose_and_dump(str(out), str(CONF), None, "config", str(REPO), overrides)
    return out.read_text()


def _pipeline_clone(root: Path) -> Path:
    """The pipeline files in a fresh git repository at ``root`` (no data, no DVC cache), like
    a clone."""
    for name in ("dvc.yaml", "params.yaml"):
        shutil.copy(REPO / name, root / name)
    (root / ".dvc").mkdir()
    shutil.copy(REPO / ".dvc" / "config", root / ".dvc" / "config")
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    shutil.copytree(REPO / "conf", root / "conf", ignore=ignore)
    shutil.copytree(REPO / "src", root / "src", ignore=ignore)
    subprocess.run(["git", "init", "-q"], cwd=root, check=True)
    return root


@pytest.fixture(scope="module")
def dvc_copy(tmp_path_factory):
    """The pipeline files in a fresh git repository (no data, no DVC cache), like a clone."""
    return _pipeline_clone(tmp_path_factory.mktemp("clone"))


@pytest.fixture(scope="module")
def stages(dvc_copy):
    """DVC's own reading of dvc.yaml: {name: stage} with foreach items and ${...} resolved."""
    from dvc.repo import Repo

    with Repo(str(dvc_copy)) as repo:
        return {s.addressing.split(":")[-1]: s for s in repo.index.stages}


def _dvc(root: Path, *args: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "DAMPERML_ROOT"}
    return subprocess.run([str(DVC), *args], check=False, cwd=root, env=env, capture_output=True, text=True,
                          timeout=120)


def test_params_yaml_is_the_composition_of_conf(tmp_path, monkeypatch):
    monkeypatch.delenv("DAMPERML_ROOT", raising=False)  # else root_dir would be this machine's
    fresh = _compose_like_dvc(tmp_path / "params.yaml", [])
    committed = (REPO / "params.yaml").read_text()
    assert committed == fresh, (
        "params.yaml differs from a fresh composition of conf/config.yaml (conf/ changed?). "
        f"Regenerate it in the repository root with:\n  {REGENERATE}\nand commit it."
    )
    params = yaml.safe_load(committed)
    # machine-independent: committed paths are relative, nothing is left to interpolate
    assert params["paths"]["root_dir"] == "."
    assert "${" not in committed and "hydra" not in params


def test_dvc_config_enables_hydra_and_disables_analytics():
    text = (REPO / ".dvc" / "config").read_text()
    cfg = {}
    section = None
    for line in text.splitlines():
        line = line.strip()
        if line.startswith("["):
            section = line.strip("[]")
        elif "=" in line:
            key, value = (p.strip() for p in line.split("=", 1))
            cfg[f"{section}.{key}"] = value
    assert cfg["core.analytics"] == "false"
    assert cfg["hydra.enabled"] == "true"
    assert (REPO / cfg["hydra.config_dir"] / f"{cfg['hydra.config_name']}.yaml").is_file()


def test_stages_parse_and_every_dependency_exists(stages):
    expected = {"simulate", "features", *(f"{s}@{m}" for s in ("train", "evaluate")
                                          for m in ("mlp1", "mlp2", "mlp3"))}
    assert set(stages) == expected
    outs = {str(o.def_path) for s in stages.values() for o in s.outs}
    for name, stage in stages.items():
        for dep in stage.deps:
            path = str(dep.def_path)
            # the output itself, a path inside it, or a directory holding it (data/raw)
            produced = any(path == o or path.startswith(o.rstrip("/") + "/")
                           or o.startswith(path.rstrip("/") + "/") for o in outs)
            assert produced or (REPO / path).exists(), (
                f"stage {name!r} depends on {path!r}, which is neither in the repository "
                "nor an output of another stage"
            )
        # each stage runs its app on params.yaml, so -S overrides reach it
        assert "--config-dir=. --config-name=params" in stage.cmd, name
    versioned = {str(o.def_path): o.persist for n in ("simulate", "features")
                 for o in stages[n].outs}
    assert versioned == {"data/raw/study": True, "data/features/study-v2": True}
    for m in ("mlp1", "mlp2", "mlp3"):
        metrics = [str(o.def_path) for o in stages[f"train@{m}"].outs if o.metric]
        assert metrics == [f"reports/train/{m}/test_metrics.json"]
        dep_paths = [str(d.def_path) for d in stages[f"evaluate@{m}"].deps]
        assert metrics[0] in dep_paths  # evaluate runs after (and again when) its model trains


def _app_overrides(cmd: str) -> list[str]:
    """The Hydra overrides of a stage command (program and --config-* options dropped)."""
    args = shlex.split(cmd)[1:]
    return [a for a in args if not a.startswith("--config-")]


@pytest.mark.parametrize("model", ["mlp1", "mlp2", "mlp3"])
def test_train_and_evaluate_stages_compose_the_apps_config(stages, model, monkeypatch):
    """On params.yaml, a stage's overrides give exactly the config the app composes from conf/
    for the same model (`damperml-train model=<model>`): architecture, names, everything."""
    monkeypatch.delenv("DAMPERML_ROOT", raising=False)
    monkeypatch.chdir(REPO)  # the stages run in the repository root (file://conf is relative)

    def on_params(cmd):
        with initialize_config_dir(config_dir=str(REPO), version_base="1.3"):
            cfg = compose("params", overrides=_app_overrides(cmd))
        return OmegaConf.to_container(cfg, resolve=True)

    def on_conf(overrides):
        return OmegaConf.to_container(compose_config(*overrides), resolve=True)

    train = on_params(stages[f"train@{model}"].cmd)
    alias = "tracking.registered_model_alias=dvc"  # the stage names its version for evaluate
    reference = on_conf([f"model={model}", alias])
    assert train == reference
    hidden = {"mlp1": [1638], "mlp2": [1638, 410], "mlp3": [1638, 410, 68]}[model]
    assert train["model"]["net"]["hidden"] == hidden  # formula 16 of the study
    assert train["tracking"]["registered_model_name"] == f"damperml-{model}"

    evaluate = on_params(stages[f"evaluate@{model}"].cmd)
    uri = f"models:/damperml-{model}@dvc"  # the version its train stage registered, no `latest`
    assert evaluate["evaluate"]["model_uri"] == uri
    assert evaluate == on_conf([f"evaluate.model_uri={uri}",
                                f"evaluate.output_dir=reports/evaluate/{model}"])


@pytest.mark.parametrize(
    ("override", "expected"),
    [
        ("experiment=extended", {"features.version": "extended-v2", "model.name": "mlp1_std",
                                 "split.test.seeds": [100, 101],
                                 "tracking.experiment_name": "damperml-extended"}),
        ("experiment=paper", {"features.version": "study-v2",
                              "tracking.experiment_name": "damperml-paper"}),
        ("features=extended", {"features.version": "extended-v2", "split.test.seeds": None}),
        ("trainer.epochs=7", {"trainer.epochs": 7}),
    ],
)
def test_set_param_overrides_compose(override, expected, tmp_path, monkeypatch):
    """`dvc exp run -S <override>`: DVC's parser sends it to params.yaml, and its Hydra
    composition accepts group overrides (experiment=..., features=...) and values."""
    from dvc.utils.cli_parse import to_path_overrides

    monkeypatch.delenv("DAMPERML_ROOT", raising=False)
    assert to_path_overrides([override]) == {"params.yaml": [override]}
    cfg = OmegaConf.create(_compose_like_dvc(tmp_path / "params.yaml", [override]))
    for key, value in expected.items():
        got = OmegaConf.select(cfg, key)
        got = OmegaConf.to_container(got) if OmegaConf.is_config(got) else got
        assert got == value, (override, key)


def test_experiment_override_renames_the_stage_inputs_and_outputs(tmp_path, monkeypatch):
    """After `-S experiment=extended` DVC reads the new params.yaml: the stages then use the
    extended campaign and dataset version (and keep the three training stages)."""
    from dvc.repo import Repo

    monkeypatch.delenv("DAMPERML_ROOT", raising=False)
    shutil.copy(REPO / "dvc.yaml", tmp_path / "dvc.yaml")
    (tmp_path / ".dvc").mkdir()
    shutil.copy(REPO / ".dvc" / "config", tmp_path / ".dvc" / "config")
    _compose_like_dvc(tmp_path / "params.yaml", ["experiment=extended"])
    with Repo(str(tmp_path), uninitialized=True) as repo:
        got = {s.addressing.split(":")[-1]: s for s in repo.index.stages}
    outs = {n: sorted(str(o.def_path) for o in s.outs) for n, s in got.items()}
    assert outs["simulate"] == ["data/raw/extended"]
    assert outs["features"] == ["data/features/extended-v2"]
    for m in ("mlp1", "mlp2", "mlp3"):
        assert "data/features/extended-v2" in [str(d.def_path) for d in got[f"train@{m}"].deps]


def test_fresh_clone_resolves_the_dag_and_dry_runs_every_stage(dvc_copy):
    dag = _dvc(dvc_copy, "dag", "--dot")
    assert dag.returncode == 0, dag.stderr
    edges = {tuple(p.strip().strip('";').split('" -> "')) for p in dag.stdout.splitlines()
             if "->" in p}
    assert ("simulate", "features") in edges
    for m in ("mlp1", "mlp2", "mlp3"):
        assert {("features", f"train@{m}"), (f"train@{m}", f"evaluate@{m}")} <= edges

    # `repro --dry` runs nothing, so each stage's inputs must already exist: stand-ins for
    # the outputs of the stages before it (empty data directories, empty metrics files).
    for d in ("data/raw/study", "data/features/study-v2"):
        (dvc_copy / d).mkdir(parents=True)
    for m in ("mlp1", "mlp2", "mlp3"):
        (dvc_copy / "reports" / "train" / m).mkdir(parents=True)
        (dvc_copy / "reports" / "train" / m / "test_metrics.json").write_text("{}\n")
    dry = _dvc(dvc_copy, "repro", "--dry")
    assert dry.returncode == 0, dry.stdout + dry.stderr
    order = [line.split("'")[1] for line in dry.stdout.splitlines()
             if line.startswith("Running stage")]
    assert sorted(order) == sorted(["simulate", "features"] + [
        f"{s}@{m}" for s in ("train", "evaluate") for m in ("mlp1", "mlp2", "mlp3")])
    for m in ("mlp1", "mlp2", "mlp3"):
        assert order.index("features") < order.index(f"train@{m}") < order.index(f"evaluate@{m}")
        assert f"+model={m} " in dry.stdout
    assert order.index("simulate") < order.index("features")


RETRAIN = ["experiment=retrain_new_faults", "simulate.seeds=[200,201]",
           "simulate.speeds_kmh=[140]"]
"""`dvc exp run -S ...` of the README's retraining (conf/experiment/retrain_new_faults.yaml)."""


def test_retraining_overrides_compose_into_the_stages(tmp_path, monkeypatch):
    """The retraining experiment through DVC: a new campaign directory and dataset version,
    the diagnosis campaign kept as an input (features.campaign is a list, which the features
    stage's dependency on data/raw admits)."""
    from dvc.repo import Repo

    monkeypatch.delenv("DAMPERML_ROOT", raising=False)
    shutil.copy(REPO / "dvc.yaml", tmp_path / "dvc.yaml")
    (tmp_path / ".dvc").mkdir()
    shutil.copy(REPO / ".dvc" / "config", tmp_path / ".dvc" / "config")
    params = yaml.safe_load(_compose_like_dvc(tmp_path / "params.yaml", RETRAIN))
    assert params["simulate"]["seeds"] == [200, 201] and params["simulate"]["speeds_kmh"] == [140]
    assert params["features"]["campaign"] == ["diagnosis", "retrain-new-faults"]
    assert {"Sc9", "Sc10"} <= set(params["scenarios"])
    with Repo(str(tmp_path), uninitialized=True) as repo:
        got = {s.addressing.split(":")[-1]: s for s in repo.index.stages}
    version = "data/features/retrain-new-faults-transmissibility-v1"
    assert [str(o.def_path) for o in got["simulate"].outs] == ["data/raw/retrain-new-faults"]
    assert [str(o.def_path) for o in got["features"].outs] == [version]
    assert "data/raw" in [str(d.def_path) for d in got["features"].deps]
    for m in ("mlp1", "mlp2", "mlp3"):
        assert version in [str(d.def_path) for d in got[f"train@{m}"].deps]


def test_exp_run_dry_accepts_the_retraining_overrides(tmp_path):
    """`dvc exp run --dry -S ...` (what the README gives) in a committed clone: DVC composes
    params.yaml with the overrides and would run every stage; a misspelt key is refused."""
    root = tmp_path / "clone"
    root.mkdir()
    _pipeline_clone(root)
    git = ["git", "-c", "user.email=test@example.invalid", "-c", "user.name=test"]
    subprocess.run(["git", "add", "-A"], cwd=root, check=True)
    subprocess.run([*git, "commit", "-qm", "pipeline"], cwd=root, check=True)
    # --dry runs nothing, so the inputs of the later stages are stand-ins (copied with -C
    # into DVC's temporary workspace): the diagnosis campaign, the dataset, the metrics
    (root / "data/raw/diagnosis").mkdir(parents=True)
    (root / "data/features/retrain-new-faults-transmissibility-v1").mkdir(parents=True)
    for m in ("mlp1", "mlp2", "mlp3"):
        (root / "reports/train" / m).mkdir(parents=True)
        (root / "reports/train" / m / "test_metrics.json").write_text("{}\n")
    sets = [a for o in RETRAIN for a in ("-S", o)]
    dry = _dvc(root, "exp", "run", "--dry", "-C", "data", "-C", "reports", *sets)
    assert dry.returncode == 0, dry.stdout + dry.stderr
    order = [line.split("'")[1] for line in dry.stdout.splitlines()
             if line.startswith("Running stage")]
    assert order[:2] == ["simulate", "features"] and len(order) == 8
    bad = _dvc(root, "exp", "run", "--dry", "-C", "data", "-C", "reports", *sets,
               "-S", "simulate.sede=[1]")
    assert bad.returncode != 0 and "sede" in bad.stdout + bad.stderr
