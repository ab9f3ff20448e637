"""Feature datasets: immutable versions on disk, splits, numpy and torch views.

One version per directory ``data/features/<version>/`` with ``X.npy`` (N, bins, channels)
float32 (the features of :mod:`damperml.ml.features`), ``table.csv`` (one row per sample) and
``manifest.json`` (content hashes, features config, frequency and channel axes). A new version
never overwrites an existing one (:func:`save_dataset`); :func:`load_dataset` verifies it.

On top of a loaded :class:`FeatureDataset`: splits by track section, seed, speed and campaign
(:func:`split_dataset`: the study's train 1-4 / validation 6 / test 5 of section 7.1, or
validation on held-out seeds over every section), numpy arrays for
scikit-learn (:meth:`FeatureDataset.to_numpy`), a torch ``Dataset`` (:class:`TorchFeatureDataset`)
and a ``DataLoader`` (:func:`make_dataloader`).
"""

from __future__ import annotations

import hashlib
import io
import json
import logging
import os
import shutil
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from damperml.io import (
    canonical_json,
    current_umask,
    jsonable,
    remove_stale_temp_files,
    temp_prefix,
)
from damperml.scenarios import DAMPERS
from damperml.schema import SPLIT_SUBSET, DirectoryName, validate

__all__ = [
    "DATASET_FORMAT_VERSION",
    "MANIFEST_REQUIRED",
    "SPLIT_KEYS",
    "TABLE_REQUIRED",
    "DatasetError",
    "FeatureDataset",
    "TorchFeatureDataset",  # noqa: F822 - built on first access (module __getattr__)
    "available_versions",
    "check_version_name",
    "load_dataset",
    "make_dataloader",
    "manifest_content_hash",
    "save_dataset",
    "split_dataset",
    "table_bytes",
]

log = logging.getLogger(__name__)

DATASET_FORMAT_VERSION = 1
"""Version of the dataset directory layout; stored in ``manifest.json`` as ``format``."""


TABLE_REQUIRED: tuple[str, ...] = (
    "sample",
    "run_id",
    "run_hash",
    "scenario",
    "category",
    "speed_kmh",
    "seed",
    "section",
    "window",
) + tuple(f"fault_{d}" for d in DAMPERS)
"""Columns every dataset table holds (``fault_<damper>`` = damping fraction of c_nom)."""


_TABLE_DTYPES = {"run_id": str, "run_hash": str, "scenario": str}


class DatasetError(ValueError):
    """A dataset directory is missing files, truncated, or inconsistent with its manifest."""


@dataclass
class FeatureDataset:
    """Binned PSD features with one table row per sample.

    Attributes
    ----------
    X : ndarray, shape (N, n_bins, n_channels), float32
        Normalised PSD matrices (91 x 36 for the study: bin x channel).
    table : pandas.DataFrame
        One row per sample, aligned with ``X``; at least :data:`TABLE_REQUIRED`.
    freqs_hz : ndarray, shape (n_bins,)
        Bin centres [Hz].
    channels : tuple of str
        Channel names of the last axis.
    version : str
        Dataset version name.
    content_hash : str
        Hash identifying the content (a subset gets a derived hash). For a dataset read by
        :func:`load_dataset` it is the manifest's ``content_hash``; :func:`save_dataset`
        recomputes it from the written files (:func:`manifest_content_hash`).
    features_config : dict or None
        The features config the matrices were computed with (``manifest.json``
        ``features_config``); None when unknown (test fixtures).
    source_runs : dict of str to str, or None
        ``{run_id: run content hash}`` of the runs behind the samples; None when unknown.
    """

    X: np.ndarray
    table: pd.DataFrame
    freqs_hz: np.ndarray
    channels: tuple[str, ...]
    version: str
    content_hash: str
    features_config: dict | None = None
    source_runs: dict[str, str] | None = None

    def __post_init__(self) -> None:
        if self.X.ndim != 3:
            raise ValueError(f"X has shape {self.X.shape}; expected (N, n_bins, n_channels)")
        if len(self.table) != self.X.shape[0]:
            raise ValueError(f"table has {len(self.table)} rows but X has {self.X.shape[0]}")
        if self.X.shape[1:] != (len(self.freqs_hz), len(self.channels)):
            raise ValueError(
                f"X has shape {self.X.shape}; expected (N, {len(self.freqs_hz)}, "
                f"{len(self.channels)}) from freqs_hz and channels"
            )

    def __len__(self) -> int:
        return int(self.X.shape[0])

    def select(self, mask: np.ndarray | pd.Series | Sequence[bool]) -> FeatureDataset:
        """Return the samples where ``mask`` is true.

        Parameters
        ----------
        mask : array-like of bool, shape (N,)

        Returns
        -------
        FeatureDataset
            Same version; ``content_hash`` derived from the parent hash and the selected
            ``sample`` ids; table index reset (the ``sample`` column keeps the original ids).
        """
        m = np.asarray(mask)
        if m.dtype != bool or m.shape != (len(self),):
            raise ValueError(
                f"mask has dtype {m.dtype} and shape {m.shape}; "
                f"expected bool of shape ({len(self)},)"
            )
        table = self.table.loc[m].reset_index(drop=True)
        ids = table["sample"].to_numpy(np.int64) if "sample" in table else np.flatnonzero(m)
        sub_hash = hashlib.sha256(self.content_hash.encode() + ids.tobytes()).hexdigest()
        sources = self.source_runs
        if sources is not None and "run_id" in table:
            kept = set(table["run_id"].astype(str))
            sources = {k: v for k, v in sources.items() if k in kept}
        return FeatureDataset(
            X=self.X[m], table=table, freqs_hz=self.freqs_hz, channels=self.channels,
            version=self.version, content_hash=sub_hash,
            features_config=self.features_config, source_runs=sources,
        )

    def to_numpy(self) -> tuple[np.ndarray, np.ndarray]:
        """Flat arrays for scikit-learn.

        Returns
        -------
        X_flat : ndarray, shape (N, n_bins * n_channels), float32
            Row-major flattening: column ``bin * n_channels + channel``.
        y : ndarray, shape (N,), int64
            Condition category (Tab. 6).
        """
        X_flat = np.ascontiguousarray(self.X.reshape(len(self), -1), dtype=np.float32)
        y = self.table["category"].to_numpy(dtype=np.int64, copy=True)  # writable (pandas CoW)
        return X_flat, y


# --------------------------------------------------------------------------- on-disk format

MANIFEST_REQUIRED: tuple[str, ...] = (
    "format", "x_sha256", "x_bytes", "table_sha256", "table_bytes", "freqs_hz", "channels",
    "n_samples", "content_hash", "features_config",
)
"""Keys every ``manifest.json`` holds (besides ``version``, ``n_samples``, ``x_shape``...)."""

_CONTENT_KEYS = ("format", "x_sha256", "table_sha256", "freqs_hz", "channels", "features_config")
_DATA_FILES = (("X.npy", "x_bytes", "x_sha256"), ("table.csv", "table_bytes", "table_sha256"))


def manifest_content_hash(manifest: Mapping) -> str:
    """Hash of what a dataset contains (files, axes, features config), not of its name.

    Parameters
    ----------
    manifest : mapping
        A manifest with at least the keys format, x_sha256, table_sha256, freqs_hz, channels
        and features_config.

    Returns
    -------
    str
        sha256 hex digest of their canonical JSON.
    """
    return hashlib.sha256(canonical_json({k: manifest[k] for k in _CONTENT_KEYS}).encode()).hexdigest()


def table_bytes(table: pd.DataFrame) -> bytes:
    """The bytes of ``table.csv`` for ``table``: CSV without index, ``\\n`` line ends."""
    return table.to_csv(index=False, lineterminator="\n").encode()


def check_version_name(version: Any) -> str:
    """Return ``version`` as a str if it is a valid dataset version (directory) name.

    Raises
    ------
    ValueError
        Empty, a leading ``.``, or characters other than letters, digits, ``.``, ``_``, ``-``
        (so a version never escapes ``features_dir``).
    """
    version = str(version) if version is not None else ""
    if not DirectoryName().is_satisfied_by(version):  # the rule of every folder name
        raise ValueError(f"version = {version!r}: use letters, digits, '.', '_' and '-'")
    return version


def _sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _channel_mismatch(channels: Sequence[str]) -> str | None:
    """What is wrong with a dataset's column names, or None.

    The columns are the features config's (:meth:`damperml.ml.features.FeatureConfig.columns`):
    the runs' sensors (their layout's order) for PSD features, named transmissibility columns
    otherwise. They must be unique and non-empty."""
    names = tuple(channels)
    if not names or any(not n for n in names):
        return f"empty column name in {list(names)}"
    if len(set(names)) != len(names):
        return f"repeated names {sorted({n for n in names if names.count(n) > 1})}"
    return None


# --------------------------------------------------------------------------- writing


def _numbered_table(table: pd.DataFrame) -> pd.DataFrame:
    """``table`` with a ``sample`` column 0 .. N-1 (added when missing) and the required columns."""
    table = table.reset_index(drop=True)
    if "sample" not in table:
        table = table.copy()
        table.insert(0, "sample", np.arange(len(table), dtype=np.int64))
    elif not np.array_equal(table["sample"].to_numpy(), np.arange(len(table))):
        raise ValueError(
            f"ds.table['sample'] is not 0..{len(table) - 1} in order (a subset?); "
            "renumber it, e.g. table.assign(sample=range(len(table)))"
        )
    missing = [c for c in TABLE_REQUIRED if c not in table.columns]
    if missing:
        raise ValueError(f"ds.table lacks columns {missing}")
    return table


def _npy_bytes(X: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, X, allow_pickle=False)
    return buf.getvalue()


def _manifest(ds: FeatureDataset, version: str, x_shape: tuple[int, ...], x_bytes: bytes,
              t_bytes: bytes) -> dict[str, Any]:
    """The manifest of a dataset whose files hold ``x_bytes`` and ``t_bytes``."""
    manifest: dict[str, Any] = {
        "format": DATASET_FORMAT_VERSION,
        "version": version,
        "n_samples": int(x_shape[0]),
        "x_shape": list(x_shape),
        "x_dtype": "float32",
        "x_sha256": hashlib.sha256(x_bytes).hexdigest(),
        "x_bytes": len(x_bytes),
        "table_sha256": hashlib.sha256(t_bytes).hexdigest(),
        "table_bytes": len(t_bytes),
        "freqs_hz": [float(f) for f in np.asarray(ds.freqs_hz, dtype=np.float64)],
        "channels": [str(c) for c in ds.channels],
        "features_config": jsonable(ds.features_config, "ds.features_config"),
    }
    if ds.source_runs is not None:
        manifest["source_runs"] = dict(sorted((str(k), str(v))
                                              for k, v in ds.source_runs.items()))
    manifest["content_hash"] = manifest_content_hash(manifest)
    return manifest


def _existing_version(target: Path, version: str, content_hash: str) -> Path:
    """Return ``target`` if it holds ``content_hash``, else raise FileExistsError."""
    try:
        existing = _read_manifest(target).get("content_hash")
    except DatasetError:
        existing = None
    if existing == content_hash:
        log.info("dataset %s exists with identical content %s: skipped", target,
                 content_hash[:12])
        return target
    raise FileExistsError(
        f"dataset version {version!r} already exists at {target} with different content "
        f"(hash {str(existing)[:12]} vs new {content_hash[:12]}); "
        "new data needs a new version name"
    )


def _write_version(target: Path, files: Mapping[str, bytes], content_hash: str) -> Path:
    """Write ``files`` into a temporary directory beside ``target`` and rename it into place.

    A version that exists (before, or created by another writer during the write) is kept:
    :func:`_existing_version` decides between skipping and FileExistsError.
    """
    version = target.name
    if target.exists():
        return _existing_version(target, version, content_hash)
    target.parent.mkdir(parents=True, exist_ok=True)
    # left by writers of this version killed before their rename; other versions' are left
    # to their writers (a parallel job, perhaps on another host whose PIDs we cannot see)
    remove_stale_temp_files(target.parent, [version])
    tmp = Path(tempfile.mkdtemp(dir=target.parent, prefix=temp_prefix(version, kind="dir")))
    try:
        # mkdtemp makes the directory 0700; a dataset is readable like every other file
        os.chmod(tmp, 0o777 & ~current_umask())
        for name, data in files.items():
            (tmp / name).write_bytes(data)
        try:
            os.rename(tmp, target)  # atomic; fails if another process created target meanwhile
        except OSError:
            if not target.exists():
                raise
            shutil.rmtree(tmp, ignore_errors=True)
            return _existing_version(target, version, content_hash)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    log.info("wrote dataset %s, content hash %s", target, content_hash[:12])
    return target


def save_dataset(
    ds: FeatureDataset, features_dir: str | os.PathLike, version: str | None = None
) -> Path:
    """Write a dataset as version ``features_dir/version`` in the format of :func:`load_dataset`.

    The one writer of dataset directories (:func:`damperml.ml.features.build_dataset` uses
    it): ``X.npy`` (float32), ``table.csv`` and ``manifest.json`` (sizes and sha256 of both
    files, axes, ``features_config``, ``source_runs``, ``content_hash``) are written to a
    temporary directory next to the target and renamed into place, so a reader never sees a
    partial version. Equal content gives bit-identical files.

    Parameters
    ----------
    ds : FeatureDataset
        ``X`` (N, n_bins, n_columns) (cast to float32; NaN is stored as it is), ``table``
        with :data:`TABLE_REQUIRED` columns and ``sample`` = 0 .. N-1 (a missing ``sample``
        column is added), ``freqs_hz`` (n_bins,) [Hz], ``channels`` the n_columns unique
        column names (the runs' sensors, or the feature columns); ``features_config`` and ``source_runs`` go to the
        manifest (None: ``features_config`` null, no ``source_runs``).
    features_dir : path-like
        The features directory (``data/features``), created if missing.
    version : str, optional
        Version name (letters, digits, ``.``, ``_``, ``-``); default ``ds.version``.

    Returns
    -------
    Path
        The dataset directory ``features_dir/version``.

    Raises
    ------
    ValueError
        Bad version name; empty or repeated column names; missing table columns; a
        ``sample`` column that is not 0 .. N-1 (e.g. a :meth:`FeatureDataset.select` subset:
        renumber it first).
    FileExistsError
        ``features_dir/version`` exists with a different content hash (new data needs a new
        version name). If it exists with the same content hash, nothing is written.
    """
    version = check_version_name(ds.version if version is None else version)
    mismatch = _channel_mismatch(tuple(str(c) for c in ds.channels))
    if mismatch:
        raise ValueError(f"ds.channels are not valid feature columns: channels differ ({mismatch})")
    X = np.ascontiguousarray(ds.X, dtype=np.float32)
    x_bytes, t_bytes = _npy_bytes(X), table_bytes(_numbered_table(ds.table))
    manifest = _manifest(ds, version, X.shape, x_bytes, t_bytes)
    files = {"X.npy": x_bytes, "table.csv": t_bytes,
             "manifest.json": (json.dumps(manifest, indent=2, sort_keys=True) + "\n").encode()}
    return _write_version(Path(features_dir) / version, files, manifest["content_hash"])


# --------------------------------------------------------------------------- reading


def available_versions(features_dir: str | os.PathLike) -> list[str]:
    """Names of the dataset versions (directories with a manifest) under ``features_dir``."""
    d = Path(features_dir)
    if not d.is_dir():
        return []
    return sorted(p.name for p in d.iterdir() if (p / "manifest.json").is_file())


def _read_manifest(ds_dir: Path) -> dict:
    path = ds_dir / "manifest.json"
    if not path.is_file():
        raise DatasetError(f"dataset {ds_dir} has no manifest.json")
    try:
        manifest = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise DatasetError(f"{path} is not valid JSON (truncated?): {err}") from None
    if not isinstance(manifest, dict):
        raise DatasetError(f"{path} is not a JSON object")
    return manifest


def _check_manifest(m: Mapping, where: str) -> None:
    """The manifest has every required key and the format this code reads."""
    missing = [k for k in MANIFEST_REQUIRED if k not in m]
    if missing:
        raise DatasetError(f"{where}: manifest lacks {missing}")
    if m["format"] != DATASET_FORMAT_VERSION:
        raise DatasetError(
            f"{where}: format = {m['format']!r}; this code reads {DATASET_FORMAT_VERSION}"
        )


def _check_data_files(ds_dir: Path, m: Mapping, where: str) -> None:
    """Each data file exists with its recorded size (truncation) and sha256 (modification)."""
    for name, size_key, hash_key in _DATA_FILES:
        p = ds_dir / name
        if not p.is_file():
            raise DatasetError(f"{where}: {name} is missing")
        size = p.stat().st_size
        if size != m[size_key]:
            raise DatasetError(
                f"{where}: {name} has {size} bytes but the manifest records {m[size_key]} "
                f"({'truncated' if size < m[size_key] else 'modified'})"
            )
        if _sha256_file(p) != m[hash_key]:
            raise DatasetError(f"{where}: {name} content differs from its manifest hash (modified)")


def _load_features(ds_dir: Path, freqs: np.ndarray, channels: tuple[str, ...],
                   where: str) -> np.ndarray:
    """``X.npy``, checked against the manifest's bin and channel axes."""
    try:
        X = np.load(ds_dir / "X.npy", allow_pickle=False)
    except (ValueError, EOFError, OSError) as err:
        raise DatasetError(f"{where}: X.npy is unreadable ({err})") from None
    if X.dtype != np.float32 or X.ndim != 3:
        raise DatasetError(
            f"{where}: X has dtype {X.dtype} and shape {X.shape}; "
            "expected float32 (N, bins, channels)"
        )
    if X.shape[1] != freqs.size:
        raise DatasetError(
            f"{where}: X has {X.shape[1]} bins but the manifest lists {freqs.size} bin centres"
        )
    mismatch = _channel_mismatch(channels)
    if mismatch:
        raise DatasetError(f"{where}: channels differ ({mismatch})")
    if X.shape[2] != len(channels):
        raise DatasetError(
            f"{where}: X has {X.shape[2]} channels but the manifest lists {len(channels)}"
        )
    return X


def _load_table(ds_dir: Path, n_rows: int, n_samples: int, where: str) -> pd.DataFrame:
    """``table.csv``, checked for the required columns and one row per sample, in order."""
    table = pd.read_csv(ds_dir / "table.csv", dtype=_TABLE_DTYPES, keep_default_na=False,
                        na_values=[""])
    missing = [c for c in TABLE_REQUIRED if c not in table.columns]
    if missing:
        raise DatasetError(f"{where}: table.csv lacks columns {missing}")
    if not (len(table) == n_rows == n_samples):
        raise DatasetError(
            f"{where}: rows mismatch: X has {n_rows} rows, table.csv {len(table)}, "
            f"manifest n_samples {n_samples}"
        )
    if not np.array_equal(table["sample"].to_numpy(), np.arange(len(table))):
        raise DatasetError(f"{where}: table column 'sample' is not 0..N-1 in order")
    return table


def load_dataset(features_dir: str | os.PathLike, version: str) -> FeatureDataset:
    """Load and verify dataset ``features_dir/version``.

    Checks, in order: the version exists; the manifest parses and has the known format; the
    files exist with the recorded sizes (truncation) and sha256 hashes (modification); ``X``
    is float32 with as many bins as ``freqs_hz`` and columns as ``channels`` (unique names);
    the table has the required columns and one row per
    ``X`` row; the content hash matches; the manifest's ``version`` is the directory's name.

    Parameters
    ----------
    features_dir : path-like
        The features directory (``data/features``).
    version : str
        Dataset version name.

    Returns
    -------
    FeatureDataset

    Raises
    ------
    FileNotFoundError
        No such version (the message lists the available ones).
    ValueError
        (:class:`DatasetError`) Truncated, modified or inconsistent files.
    """
    ds_dir = Path(features_dir) / str(version)
    if not (ds_dir / "manifest.json").is_file():
        raise FileNotFoundError(
            f"dataset version {version!r} not found under {features_dir}; "
            f"available: {available_versions(features_dir) or 'none'}"
        )
    m = _read_manifest(ds_dir)
    where = f"dataset {version!r} ({ds_dir})"
    _check_manifest(m, where)
    _check_data_files(ds_dir, m, where)
    freqs = np.asarray(m["freqs_hz"], dtype=np.float64)
    channels = tuple(str(c) for c in m["channels"])
    X = _load_features(ds_dir, freqs, channels, where)
    table = _load_table(ds_dir, X.shape[0], m["n_samples"], where)
    if manifest_content_hash(m) != m["content_hash"]:
        raise DatasetError(f"{where}: manifest content_hash does not match its fields (edited?)")
    if m.get("version", ds_dir.name) != ds_dir.name:
        # an edited manifest or a directory copied under another name: either way the data
        # would be logged under a name that is not its own
        raise DatasetError(
            f"{where}: manifest version = {m['version']!r} but the directory is named "
            f"{ds_dir.name!r}; a dataset is renamed only by damperml-features (a new version)"
        )
    return FeatureDataset(X=X, table=table, freqs_hz=freqs, channels=channels,
                          version=ds_dir.name, content_hash=m["content_hash"],
                          features_config=m["features_config"], source_runs=m.get("source_runs"))


# --------------------------------------------------------------------------- splits and views


SPLIT_KEYS: tuple[str, ...] = tuple(SPLIT_SUBSET)
"""Filters of a split subset (:data:`damperml.schema.SPLIT_SUBSET`); each one left out (or
null) selects everything."""


def _subset_mask(t: pd.DataFrame, name: str, spec: Mapping, version: str) -> np.ndarray:
    """Rows of table ``t`` that subset ``name`` of a split config selects."""
    validate(spec, SPLIT_SUBSET, f"split.{name}")  # known filters, non-empty lists
    mask = np.ones(len(t), dtype=bool)
    for key, column in (("sections", "section"), ("seeds", "seed"), ("campaigns", "campaign")):
        values = spec.get(key)
        if values is None:
            continue
        if column not in t:
            raise ValueError(f"split_cfg[{name!r}] filters {key} but dataset {version!r} has no "
                             f"{column!r} column")
        cast = str if key == "campaigns" else int
        mask &= t[column].isin([cast(v) for v in values]).to_numpy()
    if spec.get("speed_kmh_range") is not None:
        lo, hi = (float(v) for v in spec["speed_kmh_range"])
        if lo > hi:
            raise ValueError(f"split_cfg[{name!r}]: speed_kmh_range = {[lo, hi]} has lo > hi")
        v = t["speed_kmh"].to_numpy(dtype=float)
        mask &= (v >= lo) & (v <= hi)
    if not mask.any():
        present = {c: sorted(t[c].unique().tolist())
                   for c in ("campaign", "section", "seed") if c in t}
        raise ValueError(f"split_cfg[{name!r}] = {dict(spec)!r} selects no sample of dataset "
                         f"{version!r} (present: {present})")
    return mask


# What makes one stretch of track: the irregularity seed on one track and spectrum is the same
# rail geometry in every campaign (a held-out campaign that reused a training seed would test
# on trained track), so the campaign is part of the key only for runs that do not record these.
_REALISATION_KEY = ("track", "irregularity", "seed", "section")
_CAMPAIGN_KEY = ("campaign", "seed", "section")


def _stretches(t: pd.DataFrame, mask: np.ndarray) -> pd.DataFrame:
    """The distinct track stretches of the selected rows (see ``_REALISATION_KEY``)."""
    key = _REALISATION_KEY if all(c in t for c in _REALISATION_KEY) else _CAMPAIGN_KEY
    cols = [c for c in key if c in t]
    return t.loc[mask, cols].drop_duplicates()


def _check_disjoint(t: pd.DataFrame, masks: Mapping[str, np.ndarray]) -> None:
    """No sample, and no track section of one irregularity realisation, in two subsets."""
    names = list(masks)
    for a_i, a in enumerate(names):
        for b in names[a_i + 1:]:
            both = masks[a] & masks[b]
            if both.any():
                rows = t.loc[both]
                raise ValueError(
                    f"split_cfg: {int(both.sum())} sample(s) are in both {a!r} and {b!r} "
                    f"(sections {sorted(rows['section'].unique().tolist())}, seeds "
                    f"{sorted(rows['seed'].unique().tolist())}); a sample must belong to one "
                    "subset only"
                )
            shared = _stretches(t, masks[a]).merge(_stretches(t, masks[b]))
            if len(shared):
                first = shared.iloc[0].to_dict()
                where = ", ".join(f"{k} {v!r}" for k, v in first.items())
                raise ValueError(
                    f"split_cfg: track section {first['section']} of the same irregularity "
                    f"realisation ({where}) is in both {a!r} and {b!r} ({len(shared)} such "
                    "stretch(es)); subsets may share a section only with disjoint seeds (a "
                    "seed is the same rail geometry in every campaign of that track and "
                    "spectrum)"
                )


def split_dataset(ds: FeatureDataset, split_cfg: Mapping) -> dict[str, FeatureDataset]:
    """Split a dataset into subsets by track section, seed, speed and campaign.

    Parameters
    ----------
    ds : FeatureDataset
    split_cfg : mapping
        ``{subset: {sections: [...], seeds: [...], speed_kmh_range: [lo, hi] (inclusive),
        campaigns: [...]}}``; every filter is optional (left out or null: all). E.g. the
        study's split by section (section 7.1) ``{train: {sections: [1, 2, 3, 4]}, val:
        {sections: [6]}, test: {sections: [5]}}``, or validation on held-out seeds over
        every section ``{train: {seeds: [0, ..., 8]}, val: {seeds: [9, 10, 11]}, test:
        {seeds: [100, 101]}}``. Entries whose value is not a mapping (e.g. a
        ``description`` string) are ignored.

    Returns
    -------
    dict of str to FeatureDataset
        In the order of ``split_cfg``.

    Raises
    ------
    ValueError
        No subset; unknown keys; an empty filter list; a filter on a column the dataset
        lacks (``campaigns`` needs ``campaign``); an empty subset; a sample in two subsets;
        or one track section of one irregularity realisation in two subsets: the same
        track, spectrum, seed and section at any speed, in any campaign (for rows without
        ``track``/``irregularity``: the same campaign, seed and section). Subsets may share
        sections when their seeds differ.
    """
    specs = {str(k): dict(v) for k, v in split_cfg.items()
             if isinstance(v, Mapping) or hasattr(v, "keys")}
    if not specs:
        raise ValueError(f"split_cfg = {dict(split_cfg)!r}: no subset mapping")
    masks = {name: _subset_mask(ds.table, name, spec, ds.version) for name, spec in specs.items()}
    _check_disjoint(ds.table, masks)
    return {name: ds.select(mask) for name, mask in masks.items()}


_TORCH_CLASSES: dict[str, type] = {}


def _torch_feature_dataset_class() -> type:
    """Build TorchFeatureDataset on first use, so importing this module does not load torch."""
    if "TorchFeatureDataset" in _TORCH_CLASSES:
        return _TORCH_CLASSES["TorchFeatureDataset"]
    import torch
    from torch.utils.data import Dataset

    class TorchFeatureDataset(Dataset):
        """A torch map-style Dataset over a :class:`FeatureDataset`.

        Parameters
        ----------
        ds : FeatureDataset

        Items are ``(x, y)``: ``x`` float32 tensor (n_bins, n_channels) = (91, 36),
        ``y`` int64 scalar tensor (condition category).
        """

        def __init__(self, ds: FeatureDataset) -> None:
            self.ds = ds
            self._X = torch.from_numpy(np.ascontiguousarray(ds.X, dtype=np.float32))
            self._y = torch.from_numpy(ds.table["category"].to_numpy(dtype=np.int64, copy=True))

        def __len__(self) -> int:
            return len(self.ds)

        def __getitem__(self, i: int):
            return self._X[i], self._y[i]

    TorchFeatureDataset.__module__ = __name__
    _TORCH_CLASSES["TorchFeatureDataset"] = TorchFeatureDataset
    return TorchFeatureDataset


def __getattr__(name: str) -> Any:
    if name == "TorchFeatureDataset":
        return _torch_feature_dataset_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def make_dataloader(ds: Any, batch_size: int, shuffle: bool, seed: int):
    """A ``torch.utils.data.DataLoader`` over a dataset, reproducible for a given seed.

    Parameters
    ----------
    ds : FeatureDataset or TorchFeatureDataset
    batch_size : int
        Samples per batch (>= 1).
    shuffle : bool
        Reshuffle every epoch (order drawn from a generator seeded with ``seed``).
    seed : int

    Returns
    -------
    torch.utils.data.DataLoader
        Yields ``(x, y)`` with ``x`` (B, 91, 36) float32 and ``y`` (B,) int64.
    """
    import torch
    from torch.utils.data import DataLoader

    if int(batch_size) < 1:
        raise ValueError(f"batch_size = {batch_size!r}; expected >= 1")
    tds = _torch_feature_dataset_class()(ds) if isinstance(ds, FeatureDataset) else ds
    gen = torch.Generator().manual_seed(int(seed))
    return DataLoader(tds, batch_size=int(batch_size), shuffle=bool(shuffle), generator=gen,
                      num_workers=0)
