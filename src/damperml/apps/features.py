"""``damperml-features``: turn the run files of one or more campaigns into a feature dataset version.

Reads ``${paths.raw_dir}/<campaign>/*.npz`` (written by ``damperml-simulate``) for the
campaign ``features.campaign`` (a name, or a list of names), computes the features of every
track section (or window) of every run and writes ``${paths.features_dir}/${features.version}/``
(see :func:`damperml.ml.features.build_dataset`). If that version exists with the same content
the run is a no-op; with different content it is an error (new data needs a new version).

One campaign gives exactly the dataset :func:`~damperml.ml.features.build_dataset` writes for
its runs. Several campaigns give one dataset whose ``campaign`` column is the campaign (the
directory) each run came from and whose run ids are campaign-qualified, ``<campaign>/<run id>``,
so runs of equal name in two campaigns (the same scenario, speed and seed) stay apart; a split
selects them with ``campaigns: [...]`` (:func:`damperml.ml.datasets.split_dataset`).

Examples::

    damperml-features                                   # study-v2 from data/raw/study
    damperml-features features=extended                 # extended-v2 from data/raw/extended
    damperml-features features.normalisation=log10_standardised features.version=study-log-v1
    damperml-features features.campaign=[diagnosis,diagnosis-test] features.version=diag-v1
"""

from __future__ import annotations

import contextlib
import logging
import tempfile
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path

import hydra
import numpy as np
import pandas as pd
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from damperml.apps import CONF_DIR
from damperml.apps.interrupts import handle_interrupts
from damperml.apps.usage import APP_GROUPS, register_usage_resolver
from damperml.config_keys import check_groups
from damperml.ml.datasets import FeatureDataset, load_dataset, save_dataset
from damperml.ml.features import FeatureConfig, build_dataset
from damperml.runs import RunFileError

register_usage_resolver()  # for --help (conf/hydra/default.yaml)

__all__ = [
    "build_campaign_dataset",
    "build_features",
    "campaign_names",
    "campaign_run_paths",
    "main",
    "manifest_features_config",
]

log = logging.getLogger(__name__)


def campaign_names(campaign) -> list[str]:
    """``features.campaign`` as a list of names: one name, or a list of distinct names.

    Raises
    ------
    ValueError
        Empty, repeated or non-string names.

    Examples
    --------
    >>> campaign_names("study"), campaign_names(["diag-a", "diag-b"])
    (['study'], ['diag-a', 'diag-b'])
    """
    names = [campaign] if isinstance(campaign, str) else list(campaign or [])
    if not names or any(not isinstance(n, str) or not n or "/" in n for n in names):
        raise ValueError(f"features.campaign = {campaign!r}: expected a campaign name or a "
                         "list of names (directories under paths.raw_dir)")
    if len(set(names)) != len(names):
        raise ValueError(f"features.campaign = {names!r} names a campaign twice")
    return names


def campaign_run_paths(raw_dir: str | Path, campaigns: Sequence[str]) -> dict[str, list[Path]]:
    """The run files ``raw_dir/<campaign>/*.npz`` of each campaign, sorted by name.

    Raises
    ------
    FileNotFoundError
        A campaign without run files (naming it and its directory).
    """
    out = {}
    for campaign in campaigns:
        folder = Path(raw_dir) / campaign
        paths = sorted(folder.glob("*.npz"))
        if not paths:
            raise FileNotFoundError(f"no run files (*.npz) in {folder}: run `damperml-simulate` "
                                    f"for campaign {campaign!r} first")
        out[campaign] = paths
    return out


def manifest_features_config(features_cfg: Mapping) -> dict:
    """The ``features_config`` a dataset built with ``features_cfg`` records in its manifest.

    The ``features`` group without ``version``, ``campaign`` and ``description`` (which name
    the data, not the features), in the form :func:`~damperml.ml.features.build_dataset`
    writes; what a model trained on that dataset carries, so two configs compare equal
    exactly when they give the same features.
    """
    return FeatureConfig.from_mapping(features_cfg).to_dict()


def _merge_campaigns(parts: Sequence[tuple[str, FeatureDataset]], version: str) -> FeatureDataset:
    """One dataset from per-campaign datasets: campaign column, campaign-qualified run ids."""
    tables, sources = [], {}
    for campaign, ds in parts:
        table = ds.table.drop(columns="sample")
        meta_campaigns = sorted(set(table["campaign"].astype(str))) if "campaign" in table else []
        if meta_campaigns and meta_campaigns != [campaign]:
            log.warning("campaign %s: its run files name campaign(s) %s; the dataset's campaign "
                        "column holds the directory name %r", campaign, meta_campaigns, campaign)
        table["campaign"] = campaign
        table["run_id"] = campaign + "/" + table["run_id"].astype(str)
        tables.append(table)
        sources.update({f"{campaign}/{k}": v for k, v in (ds.source_runs or {}).items()})
    configs = {str(ds.features_config) for _, ds in parts}
    if len(configs) != 1:
        raise ValueError(f"campaigns {[c for c, _ in parts]} gave differing features configs")
    table = pd.concat(tables, ignore_index=True)
    table.insert(0, "sample", np.arange(len(table), dtype=np.int64))
    first = parts[0][1]
    return FeatureDataset(
        X=np.concatenate([ds.X for _, ds in parts], axis=0), table=table,
        freqs_hz=first.freqs_hz, channels=first.channels, version=version, content_hash="",
        features_config=first.features_config, source_runs=dict(sorted(sources.items())),
    )


def build_campaign_dataset(
    campaigns: Sequence[str],
    features_cfg: Mapping,
    version: str,
    raw_dir: str | Path,
    features_dir: str | Path,
    progress: Callable[[Iterable, str], Iterable] | None = None,
) -> Path:
    """Build dataset version ``features_dir/version`` from the runs of ``campaigns``.

    Parameters
    ----------
    campaigns : sequence of str
        Campaign names (directories under ``raw_dir``). One campaign: exactly
        :func:`~damperml.ml.features.build_dataset` of its runs. Several: each campaign's
        features as ``build_dataset`` computes them, concatenated in the given order, with
        ``campaign`` = the campaign's name and ``run_id`` = ``<campaign>/<run id>``.
    features_cfg : mapping
        The ``features`` group.
    version : str
        Dataset version name.
    raw_dir, features_dir : path-like
        ``paths.raw_dir`` and ``paths.features_dir``.
    progress : callable, optional
        ``progress(iterable, description)`` wraps each campaign's run paths (e.g. tqdm).

    Returns
    -------
    Path
        The dataset directory.

    Raises
    ------
    FileNotFoundError
        A campaign without run files.
    FileExistsError
        The version exists with different content.
    """
    campaigns = campaign_names(list(campaigns))
    paths = campaign_run_paths(raw_dir, campaigns)
    features_dir = Path(features_dir)

    def wrap(desc: str):
        return None if progress is None else (lambda it: progress(it, desc))

    if len(campaigns) == 1:
        with _resimulate_hint(campaigns[0]):
            return build_dataset(paths[campaigns[0]], features_cfg, version, features_dir,
                                 progress=wrap(f"features {version}"))
    features_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=features_dir, prefix=f".{version}.campaigns-") as tmp:
        parts = []
        for campaign in campaigns:
            with _resimulate_hint(campaign):
                build_dataset(paths[campaign], features_cfg, "part", Path(tmp) / campaign,
                              progress=wrap(f"features {version} ({campaign})"))
            parts.append((campaign, load_dataset(Path(tmp) / campaign, "part")))
        return save_dataset(_merge_campaigns(parts, version), features_dir, version)


@contextlib.contextmanager
def _resimulate_hint(campaign: str) -> Iterator[None]:
    """Add what to do to a :class:`~damperml.runs.RunFileError` (the message names the file).

    damperml-simulate checks only the metadata of the files it finds (a campaign is resumed
    without reading its signals), so a file damaged later (flipped bytes, NaN in ``acc``)
    is first noticed here.
    """
    try:
        yield
    except RunFileError as err:
        raise RunFileError(
            f"{err}. Re-simulate it: delete the file and rerun damperml-simulate "
            f"simulate.campaign={campaign} with the campaign's overrides (only missing runs are "
            "simulated), or rerun it with simulate.overwrite=true (re-simulates every run)"
        ) from None


def build_features(cfg: DictConfig) -> Path:
    """Build the dataset version ``cfg.features.version`` from ``cfg.features.campaign``.

    Parameters
    ----------
    cfg : DictConfig
        The composed root config (uses ``paths.raw_dir``, ``paths.features_dir`` and the
        ``features`` group; ``features.campaign`` is a name or a list of names).

    Returns
    -------
    Path
        The dataset directory.

    Raises
    ------
    FileNotFoundError
        No run file in a campaign directory.
    FileExistsError
        The version exists with different content.
    """
    check_groups(cfg, APP_GROUPS["features"])  # unknown keys
    features = OmegaConf.to_container(cfg.features, resolve=True)
    campaigns = campaign_names(features["campaign"])
    features_dir = Path(cfg.paths.features_dir)
    version = str(features["version"])
    log.info("features %s: campaign(s) %s from %s -> %s", version, campaigns, cfg.paths.raw_dir,
             features_dir / version)
    out = build_campaign_dataset(campaigns, features, version, cfg.paths.raw_dir, features_dir,
                                 progress=lambda it, desc: tqdm(it, desc=desc, unit="run"))
    ds = load_dataset(features_dir, version)
    counts = ds.table.groupby("section").size().to_dict()
    log.info("dataset %s: %d samples (per section %s), X %s, content hash %s", version, len(ds),
             counts, ds.X.shape, ds.content_hash[:12])
    return out


@hydra.main(config_path=CONF_DIR, config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    """Hydra entry point of ``damperml-features`` (SIGINT/SIGTERM end it with one line)."""
    with handle_interrupts("damperml-features"):
        build_features(cfg)


if __name__ == "__main__":
    main()
