"""Run files and feature datasets: what the simulate and features stages write and read.

Two on-disk formats live here because every stage reads one and writes the other:

* **Run files** (:func:`write_run`, :func:`read_run`): one simulated run per file,
  ``data/raw/<campaign>/<run_id>.npz``, holding ``time_s`` (n,), ``distance_m`` (n,),
  ``acc`` (n, 36) float64 [m/s^2] in :data:`damperml.channels.CHANNELS` order, ``channels``
  (36,), optional extra arrays (``wheel_force_y_N`` ...) and ``meta_json``, a JSON string
  with at least :data:`RUN_META_REQUIRED`. Files are written atomically and byte-for-byte
  reproducibly (fixed zip timestamps), so the same run gives the same file.
* **Feature datasets** (:func:`build_dataset`, :func:`save_dataset`, :func:`load_dataset`): one
  immutable version per directory ``data/features/<version>/`` with ``X.npy`` (N, 91, 36)
  float32 (the binned, normalised PSDs of section 7.1 of the damper study, see
  :mod:`damperml.features`),
  ``table.csv`` (one row per sample) and ``manifest.json`` (content hashes, features config,
  frequency and channel axes). A new version never overwrites an existing one.

On top of a loaded :class:`FeatureDataset`: the study's split by track section
(:func:`split_dataset`, train 1-4 / validation 6 / test 5, section 7.1), numpy arrays for
scikit-learn (:meth:`FeatureDataset.to_numpy`), a torch ``Dataset`` (:class:`TorchFeatureDataset`)
and a ``DataLoader`` (:func:`make_dataloader`); :func:`make_synthetic_dataset` makes small
fake datasets for other modules' tests.
"""

from __future__ import annotations

import hashlib
import io
import json
import logging
import os
import shutil
import tempfile
import zipfile
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from damperml.channels import CHANNELS
from damperml.scenarios import DAMPERS

log = logging.getLogger(__name__)

# --------------------------------------------------------------------------------------------
# Run files
# --------------------------------------------------------------------------------------------

RUN_FORMAT_VERSION = 1
"""Version of the run file layout; stored in ``meta_json`` as ``run_format``."""

RUN_ARRAYS_REQUIRED: tuple[str, ...] = ("time_s", "distance_m", "acc")
"""Arrays every run file holds (plus ``channels`` and ``meta_json``, added by :func:`write_run`)."""

RUN_META_REQUIRED: tuple[str, ...] = (
    "run_id",
    "campaign",
    "scenario",
    "category",
    "damper_fractions",
    "speed_kmh",
    "seed",
    "fs_hz",
    "sections",
)
"""Keys ``meta`` must hold. ``track``, ``input_hash`` and any other JSON value are optional."""

_ZIP_DATE = (1980, 1, 1, 0, 0, 0)
"""Fixed member timestamp: ``np.savez`` stamps the wall clock, which makes files differ."""

_SAMPLING_RTOL = 1e-6
"""Allowed relative deviation of a time step from ``1 / fs_hz``."""


class RunFileError(ValueError):
    """A run file is truncated, corrupt or does not match the run file format."""


@dataclass(frozen=True)
class RunRecord:
    """One simulated run as read from a run file.

    Attributes
    ----------
    time_s : ndarray, shape (n,)
        Sample times [s], uniformly spaced at ``meta["fs_hz"]``.
    distance_m : ndarray, shape (n,)
        Distance of the vehicle along the track [m], non-decreasing.
    acc : ndarray, shape (n, 36), float64
        Accelerations [m/s^2] in :data:`damperml.channels.CHANNELS` order.
    channels : tuple of str
        The 36 channel names (equal to ``CHANNELS``).
    extra : dict of str to ndarray
        Any further arrays of the file (e.g. ``wheel_force_y_N``).
    meta : dict
        The parsed ``meta_json`` (see :data:`RUN_META_REQUIRED`).
    content_hash : str
        sha256 (hex) of the arrays and the canonical meta JSON; independent of the zip
        container, so equal runs have equal hashes.
    path : Path or None
        The file it was read from.
    """

    time_s: np.ndarray
    distance_m: np.ndarray
    acc: np.ndarray
    channels: tuple[str, ...]
    extra: dict[str, np.ndarray]
    meta: dict[str, Any]
    content_hash: str
    path: Path | None = None

    @property
    def run_id(self) -> str:
        """The run's id (``meta["run_id"]``)."""
        return str(self.meta["run_id"])

    @property
    def fs_hz(self) -> float:
        """Sampling rate [Hz] (``meta["fs_hz"]``)."""
        return float(self.meta["fs_hz"])

    @property
    def sections(self) -> list[tuple[int, float, float]]:
        """Analysis sections ``(number, start_m, end_m)``, half-open ``[start_m, end_m)``."""
        return [(int(n), float(a), float(b)) for n, a, b in self.meta["sections"]]


def _canonical_json(obj: Any) -> str:
    """JSON text that is identical for equal content (sorted keys, no whitespace)."""
    return json.dumps(_jsonable(obj), sort_keys=True, separators=(",", ":"), allow_nan=False)


def _jsonable(obj: Any, where: str = "obj") -> Any:
    """Convert mappings, sequences, numpy values and paths to plain JSON types."""
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v, f"{where}[{k!r}]") for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist(), where)
    if isinstance(obj, list | tuple):
        return [_jsonable(v, f"{where}[{i}]") for i, v in enumerate(obj)]
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    if obj is None or isinstance(obj, bool | int | float | str):
        return obj
    # OmegaConf containers and other sequences
    if hasattr(obj, "items"):
        return {str(k): _jsonable(v, f"{where}[{k!r}]") for k, v in obj.items()}
    if isinstance(obj, Iterable):
        return [_jsonable(v, f"{where}[{i}]") for i, v in enumerate(obj)]
    raise ValueError(f"{where} = {obj!r} ({type(obj).__name__}) is not JSON-serialisable")


def run_input_hash(obj: Mapping) -> str:
    """Stable sha256 of a JSON-able mapping (e.g. everything a run is simulated from).

    Parameters
    ----------
    obj : mapping
        Nested mappings/sequences of str, int, float, bool, None (numpy scalars, arrays,
        tuples, paths and OmegaConf containers are converted). Key order does not matter.

    Returns
    -------
    str
        64 hex digits.

    Raises
    ------
    ValueError
        A value is not JSON-serialisable or is NaN/inf.

    Examples
    --------
    >>> run_input_hash({"a": 1, "b": [1.0, 2]}) == run_input_hash({"b": [1.0, 2], "a": 1})
    True
    """
    if not isinstance(obj, Mapping) and not hasattr(obj, "items"):
        raise ValueError(f"obj = {obj!r}: expected a mapping")
    try:
        text = _canonical_json(obj)
    except ValueError as err:
        raise ValueError(f"run_input_hash: {err}") from None
    return hashlib.sha256(text.encode()).hexdigest()


def _arrays_hash(arrays: Mapping[str, np.ndarray], meta: Mapping) -> str:
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    h.update(_canonical_json(meta).encode())
    return h.hexdigest()


def _check_sections(sections: Any, where: str) -> None:
    try:
        rows = [(int(n), float(a), float(b)) for n, a, b in sections]
    except (TypeError, ValueError):
        raise RunFileError(
            f"{where}: sections = {sections!r}; expected [[number, start_m, end_m], ...]"
        ) from None
    if not rows:
        raise RunFileError(f"{where}: sections is empty")
    for n, a, b in rows:
        if not b > a:
            raise RunFileError(f"{where}: section {n} has end_m = {b} <= start_m = {a}")
    numbers = [r[0] for r in rows]
    if len(set(numbers)) != len(numbers):
        raise RunFileError(f"{where}: section numbers = {numbers} are not unique")


def _validate_run(arrays: Mapping[str, np.ndarray], meta: Mapping, where: str) -> None:
    """Raise RunFileError unless arrays and meta follow the run file format."""
    missing = [k for k in RUN_ARRAYS_REQUIRED if k not in arrays]
    if missing:
        raise RunFileError(f"{where}: missing arrays {missing}")
    missing = [k for k in RUN_META_REQUIRED if k not in meta]
    if missing:
        raise RunFileError(f"{where}: meta lacks {missing}")
    t, d, acc = arrays["time_s"], arrays["distance_m"], arrays["acc"]
    n = t.shape[0] if t.ndim == 1 else -1
    if t.ndim != 1 or n < 2:
        raise RunFileError(f"{where}: time_s has shape {t.shape}; expected (n,) with n >= 2")
    if d.shape != (n,):
        raise RunFileError(f"{where}: distance_m has shape {d.shape}; expected ({n},)")
    if acc.shape != (n, len(CHANNELS)):
        raise RunFileError(f"{where}: acc has shape {acc.shape}; expected ({n}, {len(CHANNELS)})")
    if acc.dtype != np.float64:
        raise RunFileError(f"{where}: acc has dtype {acc.dtype}; expected float64")
    channels = tuple(str(c) for c in arrays.get("channels", CHANNELS))
    if channels != CHANNELS:
        wrong = sorted(set(channels) ^ set(CHANNELS))
        raise RunFileError(
            f"{where}: channels differ from damperml.channels.CHANNELS "
            f"({'order differs' if not wrong else f'differing names {wrong}'})"
        )
    for name in ("time_s", "distance_m", "acc"):
        if not np.all(np.isfinite(arrays[name])):
            raise RunFileError(f"{where}: {name} holds NaN or inf")
    fs = float(meta["fs_hz"])
    if not fs > 0:
        raise RunFileError(f"{where}: fs_hz = {meta['fs_hz']!r}; expected > 0")
    dt = np.diff(t)
    if np.max(np.abs(dt * fs - 1.0)) > _SAMPLING_RTOL:
        raise RunFileError(f"{where}: time_s is not uniformly sampled at fs_hz = {fs}")
    if np.any(np.diff(d) < 0):
        raise RunFileError(f"{where}: distance_m decreases; expected a forward run")
    _check_sections(meta["sections"], where)


def atomic_write(path: str | os.PathLike, write: Callable[[str], Any]) -> Path:
    """Write a file atomically: ``write(tmp)`` on a temporary file beside ``path``, then rename.

    A reader (or an interrupted writer) never sees a partial file: the rename is atomic on
    POSIX. The temporary name starts with a dot and ends in ``.tmp``, so globs such as
    ``*.npz`` never pick it up.

    Parameters
    ----------
    path : path-like
        Destination; its directory is created if missing.
    write : callable
        Called with the temporary path (str); writes the whole file there.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """:func:`atomic_write` of a text file (UTF-8)."""
    return atomic_write(path, lambda tmp: Path(tmp).write_text(text, encoding="utf-8"))


def atomic_savefig(fig: Any, path: str | os.PathLike, **kwargs: Any) -> Path:
    """:func:`atomic_write` of a matplotlib figure; the format follows ``path``'s suffix."""
    fmt = Path(path).suffix.lstrip(".") or "png"
    return atomic_write(path, lambda tmp: fig.savefig(tmp, format=fmt, **kwargs))


def write_run(path: str | os.PathLike, arrays: Mapping[str, np.ndarray], meta: Mapping) -> Path:
    """Write one simulated run to ``path`` (``.npz``), atomically and reproducibly.

    Parameters
    ----------
    path : path-like
        Target file, conventionally ``data/raw/<campaign>/<run_id>.npz``; parent directories
        are created.
    arrays : mapping of str to ndarray
        ``time_s`` (n,) [s], ``distance_m`` (n,) [m], ``acc`` (n, 36) [m/s^2] (cast to
        float64), optionally ``channels`` (36,) (must equal ``CHANNELS``) and extra numeric
        arrays of any shape (names must not be ``meta_json``).
    meta : mapping
        JSON-able run description with at least :data:`RUN_META_REQUIRED`: ``run_id``,
        ``campaign``, ``scenario``, ``category``, ``damper_fractions`` {damper: fraction},
        ``speed_kmh``, ``seed``, ``fs_hz``, ``sections`` [[number, start_m, end_m], ...];
        conventionally also ``track`` and ``input_hash`` (see :func:`run_input_hash`).

    Returns
    -------
    Path
        The written file.

    Raises
    ------
    ValueError
        (:class:`RunFileError`) Missing arrays or meta keys, wrong shapes, channel names or
        dtype, non-uniform time, decreasing distance, bad sections; or meta not JSON-able.
    """
    path = Path(path)
    if path.suffix != ".npz":
        raise ValueError(f"path = {str(path)!r}: expected a .npz file")
    if "meta_json" in arrays:
        raise ValueError("arrays: 'meta_json' is reserved; pass the meta mapping instead")
    out: dict[str, np.ndarray] = {}
    for name, value in arrays.items():
        a = np.asarray(value)
        if a.dtype == object:
            raise ValueError(f"arrays[{name!r}] has dtype object; only plain arrays are stored")
        out[str(name)] = a
    for name in RUN_ARRAYS_REQUIRED:
        if name in out:
            out[name] = np.ascontiguousarray(out[name], dtype=np.float64)
    out["channels"] = np.asarray([str(c) for c in out.get("channels", CHANNELS)])
    meta = dict(_jsonable(meta, "meta"))
    meta.setdefault("run_format", RUN_FORMAT_VERSION)
    _validate_run(out, meta, f"write_run({path.name})")
    out["meta_json"] = np.asarray(_canonical_json(meta))

    def write(tmp: str) -> None:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_STORED) as zf:
            for name in sorted(out):
                info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_DATE)
                with zf.open(info, "w", force_zip64=True) as member:
                    np.lib.format.write_array(member, out[name], allow_pickle=False)

    return atomic_write(path, write)


def read_run(path: str | os.PathLike) -> RunRecord:
    """Read and validate a run file written by :func:`write_run`.

    Parameters
    ----------
    path : path-like
        A ``.npz`` run file.

    Returns
    -------
    RunRecord

    Raises
    ------
    FileNotFoundError
        No such file.
    ValueError
        (:class:`RunFileError`) The file is truncated or not a zip/npz, lacks arrays or meta
        keys, or its shapes, dtype, channels, sampling or sections do not match the format.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"run file {str(path)!r} does not exist")
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {name: npz[name] for name in npz.files}
    except (zipfile.BadZipFile, EOFError, OSError, ValueError) as err:
        raise RunFileError(
            f"run file {str(path)!r} is truncated or not a valid .npz ({type(err).__name__}: {err})"
        ) from None
    if "meta_json" not in arrays:
        raise RunFileError(f"run file {str(path)!r} has no meta_json")
    try:
        meta = json.loads(str(arrays.pop("meta_json")))
    except json.JSONDecodeError as err:
        raise RunFileError(f"run file {str(path)!r}: meta_json is not valid JSON ({err})") from None
    if not isinstance(meta, dict):
        raise RunFileError(f"run file {str(path)!r}: meta_json is not a JSON object")
    if "channels" not in arrays:
        raise RunFileError(f"run file {str(path)!r} has no channels array")
    _validate_run(arrays, meta, f"run file {str(path)!r}")
    content_hash = _arrays_hash(arrays, meta)
    core = {"time_s", "distance_m", "acc", "channels"}
    return RunRecord(
        time_s=arrays["time_s"],
        distance_m=arrays["distance_m"],
        acc=arrays["acc"],
        channels=tuple(str(c) for c in arrays["channels"]),
        extra={k: v for k, v in arrays.items() if k not in core},
        meta=meta,
        content_hash=content_hash,
        path=path,
    )


def read_run_meta(path: str | os.PathLike) -> dict:
    """Read only the metadata of a run file (no arrays loaded, nothing hashed).

    What a resume check needs (``meta["input_hash"]``): a campaign of hundreds of runs is
    checked without reading gigabytes of signals.

    Raises
    ------
    FileNotFoundError, RunFileError
        As :func:`read_run` for a missing, truncated or meta-less file.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"run file {str(path)!r} does not exist")
    try:
        with np.load(path, allow_pickle=False) as npz:
            text = str(npz["meta_json"]) if "meta_json" in npz.files else None
    except (zipfile.BadZipFile, EOFError, OSError, ValueError) as err:
        raise RunFileError(
            f"run file {str(path)!r} is truncated or not a valid .npz ({type(err).__name__}: {err})"
        ) from None
    if text is None:
        raise RunFileError(f"run file {str(path)!r} has no meta_json")
    try:
        meta = json.loads(text)
    except json.JSONDecodeError as err:
        raise RunFileError(f"run file {str(path)!r}: meta_json is not valid JSON ({err})") from None
    if not isinstance(meta, dict):
        raise RunFileError(f"run file {str(path)!r}: meta_json is not a JSON object")
    return meta


# --------------------------------------------------------------------------------------------
# Feature datasets
# --------------------------------------------------------------------------------------------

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
        recomputes it from the written files.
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


def _sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _content_hash(manifest: Mapping) -> str:
    """Hash of what a dataset contains (files, axes, features config), not of its name."""
    keys = ("format", "x_sha256", "table_sha256", "freqs_hz", "channels", "features_config")
    return hashlib.sha256(_canonical_json({k: manifest[k] for k in keys}).encode()).hexdigest()


def _table_bytes(table: pd.DataFrame) -> bytes:
    return table.to_csv(index=False, lineterminator="\n").encode()


def build_dataset(
    run_paths: Iterable[str | os.PathLike],
    features_cfg: Mapping,
    version: str,
    out_dir: str | os.PathLike,
    progress: Callable[[Iterable], Iterable] | None = None,
) -> Path:
    """Compute features for a set of runs and write dataset version ``out_dir/version``.

    Parameters
    ----------
    run_paths : iterable of path-like
        Run files (:func:`write_run`); processed in sorted path order, so the row order does
        not depend on the order given.
    features_cfg : mapping
        A ``features`` config (see :class:`damperml.features.FeatureConfig`).
    version : str
        Dataset version name, e.g. ``"study-v1"`` (letters, digits, ``.``, ``_``, ``-``).
    out_dir : path-like
        The features directory (``data/features``); the dataset goes to ``out_dir/version``.
    progress : callable, optional
        Wraps the iterable of run paths, e.g. ``tqdm.tqdm``.

    Returns
    -------
    Path
        The dataset directory.

    Raises
    ------
    ValueError
        Bad version name, no run paths, duplicate run ids, bad features config or run file.
    FileExistsError
        ``out_dir/version`` exists with different content (a new dataset needs a new
        version name). If it exists with identical content, nothing is written.
    """
    from damperml.features import FeatureConfig, bin_centres_hz, run_features

    version = _check_version_name(version)
    cfg = FeatureConfig.from_mapping(features_cfg)
    paths = sorted(Path(p) for p in run_paths)
    if not paths:
        raise ValueError("run_paths is empty: no run files to build a dataset from")
    blocks: list[np.ndarray] = []
    rows: list[dict] = []
    sources: dict[str, str] = {}
    for p in progress(paths) if progress else paths:
        record = read_run(p)
        if record.run_id in sources:
            raise ValueError(f"run_paths: run_id {record.run_id!r} appears twice (at {p})")
        sources[record.run_id] = record.content_hash
        X_run, rows_run = run_features(record, cfg)
        blocks.append(X_run)
        rows.extend(rows_run)
    if not rows:
        raise ValueError("no sample: every window of every run was skipped (see the log)")
    X = np.ascontiguousarray(np.concatenate(blocks, axis=0), dtype=np.float32)
    table = pd.DataFrame(rows)
    table.insert(0, "sample", np.arange(len(table), dtype=np.int64))

    ds = FeatureDataset(
        X=X, table=table, freqs_hz=bin_centres_hz(cfg.bin_width_hz, cfg.n_bins),
        channels=CHANNELS, version=version, content_hash="", features_config=cfg.to_dict(),
        source_runs=dict(sorted(sources.items())),
    )
    return save_dataset(ds, out_dir, version)


def _check_version_name(version: Any) -> str:
    version = str(version) if version is not None else ""
    if not version or any(not (c.isalnum() or c in "._-") for c in version) or version[0] == ".":
        raise ValueError(f"version = {version!r}: use letters, digits, '.', '_' and '-'")
    return version


def save_dataset(
    ds: FeatureDataset, features_dir: str | os.PathLike, version: str | None = None
) -> Path:
    """Write a dataset as version ``features_dir/version`` in the format of :func:`load_dataset`.

    The one writer of dataset directories (:func:`build_dataset` uses it): ``X.npy``
    (float32), ``table.csv`` and ``manifest.json`` (sizes and sha256 of both files, axes,
    ``features_config``, ``source_runs``, ``content_hash``) are written to a temporary
    directory next to the target and renamed into place, so a reader never sees a partial
    version. Equal content gives bit-identical files.

    Parameters
    ----------
    ds : FeatureDataset
        ``X`` (N, n_bins, 36) (cast to float32; NaN is stored as it is), ``table`` with
        :data:`TABLE_REQUIRED` columns and ``sample`` = 0 .. N-1 (a missing ``sample``
        column is added), ``freqs_hz`` (n_bins,) [Hz], ``channels`` equal to
        :data:`damperml.channels.CHANNELS`; ``features_config`` and ``source_runs`` go to the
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
        Bad version name; channels other than ``CHANNELS``; missing table columns; a
        ``sample`` column that is not 0 .. N-1 (e.g. a :meth:`FeatureDataset.select` subset:
        renumber it first).
    FileExistsError
        ``features_dir/version`` exists with a different content hash (new data needs a new
        version name). If it exists with the same content hash, nothing is written.
    """
    version = _check_version_name(ds.version if version is None else version)
    channels = tuple(str(c) for c in ds.channels)
    if channels != CHANNELS:
        wrong = sorted(set(channels) ^ set(CHANNELS))
        raise ValueError(
            f"ds.channels differ from damperml.channels.CHANNELS "
            f"({'order differs' if not wrong else f'differing names {wrong}'})"
        )
    X = np.ascontiguousarray(ds.X, dtype=np.float32)
    table = ds.table.reset_index(drop=True)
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

    buf = io.BytesIO()
    np.save(buf, X, allow_pickle=False)
    x_bytes, t_bytes = buf.getvalue(), _table_bytes(table)
    manifest: dict[str, Any] = {
        "format": DATASET_FORMAT_VERSION,
        "version": version,
        "n_samples": int(X.shape[0]),
        "x_shape": list(X.shape),
        "x_dtype": "float32",
        "x_sha256": hashlib.sha256(x_bytes).hexdigest(),
        "x_bytes": len(x_bytes),
        "table_sha256": hashlib.sha256(t_bytes).hexdigest(),
        "table_bytes": len(t_bytes),
        "freqs_hz": [float(f) for f in np.asarray(ds.freqs_hz, dtype=np.float64)],
        "channels": list(CHANNELS),
        "features_config": _jsonable(ds.features_config, "ds.features_config"),
    }
    if ds.source_runs is not None:
        manifest["source_runs"] = dict(sorted((str(k), str(v))
                                              for k, v in ds.source_runs.items()))
    manifest["content_hash"] = _content_hash(manifest)

    features_dir = Path(features_dir)
    target = features_dir / version
    if target.exists():
        return _existing_version(target, version, manifest["content_hash"])
    features_dir.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=features_dir, prefix=f".{version}.tmp-"))
    try:
        (tmp / "X.npy").write_bytes(x_bytes)
        (tmp / "table.csv").write_bytes(t_bytes)
        (tmp / "manifest.json").write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
        try:
            os.rename(tmp, target)  # atomic; fails if another process created target meanwhile
        except OSError:
            if not target.exists():
                raise
            shutil.rmtree(tmp, ignore_errors=True)
            return _existing_version(target, version, manifest["content_hash"])
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    log.info("wrote dataset %s: %d samples, hash %s", target, X.shape[0],
             manifest["content_hash"][:12])
    return target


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


def load_dataset(features_dir: str | os.PathLike, version: str) -> FeatureDataset:
    """Load and verify dataset ``features_dir/version``.

    Checks, in order: the version exists; the manifest parses and has the known format; the
    files exist with the recorded sizes (truncation) and sha256 hashes (modification); ``X``
    is float32 with as many bins as ``freqs_hz`` and the channels of
    :data:`damperml.channels.CHANNELS`; the table has the required columns and one row per
    ``X`` row; the content hash matches.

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
    keys = ("format", "x_sha256", "x_bytes", "table_sha256", "table_bytes", "freqs_hz",
            "channels", "n_samples", "content_hash", "features_config")
    missing = [k for k in keys if k not in m]
    if missing:
        raise DatasetError(f"{where}: manifest lacks {missing}")
    if m["format"] != DATASET_FORMAT_VERSION:
        raise DatasetError(
            f"{where}: format = {m['format']!r}; this code reads {DATASET_FORMAT_VERSION}"
        )
    for name, size_key, hash_key in (("X.npy", "x_bytes", "x_sha256"),
                                     ("table.csv", "table_bytes", "table_sha256")):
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
    try:
        X = np.load(ds_dir / "X.npy", allow_pickle=False)
    except (ValueError, EOFError, OSError) as err:
        raise DatasetError(f"{where}: X.npy is unreadable ({err})") from None
    freqs = np.asarray(m["freqs_hz"], dtype=np.float64)
    channels = tuple(str(c) for c in m["channels"])
    if X.dtype != np.float32 or X.ndim != 3:
        raise DatasetError(
            f"{where}: X has dtype {X.dtype} and shape {X.shape}; "
            "expected float32 (N, bins, channels)"
        )
    if X.shape[1] != freqs.size:
        raise DatasetError(
            f"{where}: X has {X.shape[1]} bins but the manifest lists {freqs.size} bin centres"
        )
    if channels != CHANNELS:
        wrong = sorted(set(channels) ^ set(CHANNELS))
        raise DatasetError(
            f"{where}: channels differ from damperml.channels.CHANNELS "
            f"({'order differs' if not wrong else f'differing names {wrong}'})"
        )
    if X.shape[2] != len(channels):
        raise DatasetError(
            f"{where}: X has {X.shape[2]} channels but the manifest lists {len(channels)}"
        )
    table = pd.read_csv(ds_dir / "table.csv", dtype=_TABLE_DTYPES, keep_default_na=False,
                        na_values=[""])
    missing = [c for c in TABLE_REQUIRED if c not in table.columns]
    if missing:
        raise DatasetError(f"{where}: table.csv lacks columns {missing}")
    if not (len(table) == X.shape[0] == m["n_samples"]):
        raise DatasetError(
            f"{where}: rows mismatch: X has {X.shape[0]} rows, table.csv {len(table)}, "
            f"manifest n_samples {m['n_samples']}"
        )
    if not np.array_equal(table["sample"].to_numpy(), np.arange(len(table))):
        raise DatasetError(f"{where}: table column 'sample' is not 0..N-1 in order")
    if _content_hash(m) != m["content_hash"]:
        raise DatasetError(f"{where}: manifest content_hash does not match its fields (edited?)")
    return FeatureDataset(X=X, table=table, freqs_hz=freqs, channels=channels,
                          version=str(m.get("version", version)), content_hash=m["content_hash"],
                          features_config=m["features_config"], source_runs=m.get("source_runs"))


def split_dataset(ds: FeatureDataset, split_cfg: Mapping) -> dict[str, FeatureDataset]:
    """Split a dataset into subsets by track section (and optional seed/speed filters).

    Parameters
    ----------
    ds : FeatureDataset
    split_cfg : mapping
        ``{subset: {sections: [...], seeds: [...] (optional), speed_kmh_range: [lo, hi]
        (optional, inclusive)}}``, e.g. the study's (section 7.1) ``{train: {sections:
        [1, 2, 3, 4]}, val: {sections: [6]}, test: {sections: [5]}}``. Entries whose value
        is not a mapping (e.g. a ``description`` string) are ignored.

    Returns
    -------
    dict of str to FeatureDataset
        In the order of ``split_cfg``.

    Raises
    ------
    ValueError
        No subset, a subset without ``sections`` or with unknown keys, a section in two
        subsets (track sections must not leak between subsets), or an empty subset.
    """
    specs = {str(k): v for k, v in split_cfg.items()
             if isinstance(v, Mapping) or hasattr(v, "keys")}
    if not specs:
        raise ValueError(f"split_cfg = {dict(split_cfg)!r}: no subset mapping")
    owner: dict[int, str] = {}
    out: dict[str, FeatureDataset] = {}
    t = ds.table
    for name, spec in specs.items():
        spec = dict(spec)
        unknown = set(spec) - {"sections", "seeds", "speed_kmh_range"}
        if unknown:
            raise ValueError(f"split_cfg[{name!r}]: unknown keys {sorted(unknown)}")
        if not spec.get("sections"):
            raise ValueError(
                f"split_cfg[{name!r}]: sections = {spec.get('sections')!r}; "
                "expected a non-empty list"
            )
        sections = [int(s) for s in spec["sections"]]
        for s in sections:
            if s in owner:
                raise ValueError(
                    f"split_cfg: section {s} is in both {owner[s]!r} and {name!r}; "
                    "a track section must belong to one subset only"
                )
            owner[s] = name
        mask = t["section"].isin(sections).to_numpy(copy=True)
        if spec.get("seeds") is not None:
            mask &= t["seed"].isin([int(s) for s in spec["seeds"]]).to_numpy()
        if spec.get("speed_kmh_range") is not None:
            lo, hi = (float(v) for v in spec["speed_kmh_range"])
            if lo > hi:
                raise ValueError(f"split_cfg[{name!r}]: speed_kmh_range = {[lo, hi]} has lo > hi")
            v = t["speed_kmh"].to_numpy(dtype=float)
            mask &= (v >= lo) & (v <= hi)
        if not mask.any():
            raise ValueError(
                f"split_cfg[{name!r}] = {spec!r} selects no sample of dataset {ds.version!r} "
                f"(sections present: {sorted(t['section'].unique().tolist())}, "
                f"seeds: {sorted(t['seed'].unique().tolist())})"
            )
        out[name] = ds.select(mask)
    return out


# --------------------------------------------------------------------------------------------
# torch
# --------------------------------------------------------------------------------------------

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


# --------------------------------------------------------------------------------------------
# Test fixture
# --------------------------------------------------------------------------------------------

_SYNTHETIC_SCENARIOS = {  # one representative of each category of Tab. 6 (faults of Tab. 5)
    0: ("Sc1", {}),
    1: ("Sc3", {"1L": 0.5}),
    2: ("Sc4", {"1L": 0.1}),
    3: ("Sc7", {"1L": 0.1, "1R": 0.1}),
    4: ("Sc8", {"1L": 0.5, "1R": 0.75, "2L": 0.5, "2R": 0.1, "3L": 0.75, "3R": 0.5,
                "4L": 0.1, "4R": 0.1}),
}


def make_synthetic_dataset(n_per_class: int = 4, seed: int = 0) -> FeatureDataset:
    """TEST FIXTURE: a small fake dataset with class-dependent PSD shapes (no simulation).

    For tests of code downstream of the features (models, training, scoring). The values are
    NOT physical: each sample is a per-channel-max-normalised sum of a low-pass background
    and resonance peaks whose frequency and height depend on the condition category, times
    gamma noise (like a Welch estimate). Classes are separable but not trivially (noise,
    speed- and section-dependent background), so a classifier should beat chance clearly.

    Parameters
    ----------
    n_per_class : int
        Samples per category (0-4) per track section (1-6) per speed (100, 160 km/h); the
        dataset has ``5 * 6 * 2 * n_per_class`` samples.
    seed : int
        Random seed; equal seeds give identical datasets. The ``seed`` column cycles through
        ``0 .. n_per_class-1`` like irregularity seeds.

    Returns
    -------
    FeatureDataset
        Version ``"synthetic"``, 91 bins x 36 channels, table with the dataset columns.
    """
    from damperml.features import BIN_WIDTH_HZ, N_BINS, bin_centres_hz

    if int(n_per_class) < 1:
        raise ValueError(f"n_per_class = {n_per_class!r}; expected >= 1")
    rng = np.random.default_rng(seed)
    f = bin_centres_hz(BIN_WIDTH_HZ, N_BINS)
    n_ch = len(CHANNELS)
    ch_kind = np.array([0 if c.startswith("axlebox") else 1 if c.startswith("frame") else 2
                        for c in CHANNELS])
    Xs, rows = [], []
    for category, (scenario, faults) in _SYNTHETIC_SCENARIOS.items():
        for section in range(1, 7):
            for speed in (100.0, 160.0):
                for k in range(int(n_per_class)):
                    background = 1.0 / (1.0 + (f[:, None] / (2.0 + 0.01 * speed)) ** 2)
                    background = background * rng.uniform(0.5, 2.0, n_ch)[None, :]
                    f_peak = 4.0 + 2.5 * category + rng.normal(0.0, 0.3)
                    height = (1.0 + 0.5 * category) * np.where(ch_kind < 2, 1.0, 0.2)
                    peak = height[None, :] / (1.0 + ((f[:, None] - f_peak) / 0.6) ** 2)
                    body = 0.8 / (1.0 + ((f[:, None] - 1.1) / 0.3) ** 2)
                    psd = (background + peak + body) * rng.gamma(8.0, 1.0 / 8.0, (f.size, n_ch))
                    Xs.append(psd / psd.max(axis=0, keepdims=True))
                    row = {"run_id": f"synthetic-{scenario}-v{int(speed)}-s{k}",
                           "run_hash": "synthetic", "scenario": scenario,
                           "category": category, "speed_kmh": speed, "seed": k,
                           "section": section, "window": 0}
                    row.update({f"fault_{d}": float(faults.get(d, 1.0)) for d in DAMPERS})
                    rows.append(row)
    X = np.stack(Xs).astype(np.float32)
    table = pd.DataFrame(rows)
    table.insert(0, "sample", np.arange(len(table), dtype=np.int64))
    h = hashlib.sha256(X.tobytes() + _table_bytes(table)).hexdigest()
    return FeatureDataset(X=X, table=table, freqs_hz=f, channels=CHANNELS, version="synthetic",
                          content_hash=h)


SYNTHETIC_SECTIONS: tuple[tuple[int, float, float], ...] = (
    (1, 0.0, 300.0), (2, 300.0, 420.0), (3, 420.0, 560.0), (4, 560.0, 700.0),
    (5, 700.0, 850.0), (6, 850.0, 1000.0),
)
"""Six short sections (1000 m in all) for :func:`make_synthetic_run`."""


def make_synthetic_run(
    run_id: str = "synthetic-0",
    *,
    scenario: str = "Sc1",
    category: int = 0,
    damper_fractions: Mapping[str, float] | None = None,
    speed_kmh: float = 100.0,
    seed: int = 0,
    fs_hz: float = 200.0,
    sections: Sequence[tuple[int, float, float]] = SYNTHETIC_SECTIONS,
    campaign: str = "synthetic",
    noise_std_m_s2: float = 0.05,
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """TEST FIXTURE: arrays and meta of a fake run (sines plus white noise, no simulation).

    Each channel ``j`` is ``sin`` at ``1 + 0.05 j`` Hz plus a category-dependent sine at
    ``5 + 2.5 * category`` Hz and Gaussian white noise; the vehicle runs at constant speed
    over ``sections``. Pass the result to :func:`write_run`.

    Parameters
    ----------
    run_id, scenario, category, damper_fractions, speed_kmh, seed, fs_hz, sections, campaign
        As in the run meta (:data:`RUN_META_REQUIRED`); ``seed`` also seeds the noise.
    noise_std_m_s2 : float
        Standard deviation of the white noise [m/s^2].

    Returns
    -------
    arrays : dict
        ``time_s``, ``distance_m``, ``acc`` (n, 36).
    meta : dict
    """
    v = float(speed_kmh) / 3.6
    length = max(float(b) for _, _, b in sections)
    n = int(np.floor(length / v * fs_hz))
    t = np.arange(n) / fs_hz
    run_key = int(hashlib.sha256(run_id.encode()).hexdigest()[:8], 16)
    rng = np.random.default_rng([int(seed), run_key])
    j = np.arange(len(CHANNELS))
    acc = np.sin(2 * np.pi * (1.0 + 0.05 * j)[None, :] * t[:, None])
    acc += 0.5 * np.sin(2 * np.pi * (5.0 + 2.5 * category) * t[:, None] + j[None, :])
    acc += noise_std_m_s2 * rng.standard_normal(acc.shape)
    arrays = {"time_s": t, "distance_m": v * t, "acc": acc}
    meta = {
        "run_id": run_id, "campaign": campaign, "scenario": scenario, "category": int(category),
        "damper_fractions": dict(damper_fractions or {}), "speed_kmh": float(speed_kmh),
        "seed": int(seed), "fs_hz": float(fs_hz), "track": "synthetic",
        "sections": [[int(k), float(a), float(b)] for k, a, b in sections],
        "noise_std_m_s2": float(noise_std_m_s2),
    }
    meta["input_hash"] = run_input_hash(meta)
    return arrays, meta
